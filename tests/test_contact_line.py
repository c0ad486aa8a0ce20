"""The declared contact line of a no-slip bed (``basal.contact_line``, docs/theory-surface.md,
"A declared contact line"): the Navier slip u_b = ℓ_s ∂u/∂z, the Robin term
+∫ (ν_eff/ℓ_s) u_x v_x ds of the weak form, on the wet bed within ``contact_width`` slip
lengths of each contact line (``navier-slip``) or on the whole wet bed
(``navier-slip-everywhere``).

Exact check.  A steady x-periodic Newtonian film of depth h on the slope ζ with the Navier
bed: τ(z) = g sin ζ (h − z), so ν u'(z) = g sin ζ (h − z) and u(0) = ℓ_s u'(0):

    u(z) = (g sin ζ/ν)(h z − z²/2) + ℓ_s g sin ζ h/ν,

quadratic in z, which the Q2 velocity holds exactly, with the linear hydrostatic pressure the
Q1 pressure holds exactly; the problem is linear (Bingham with yield_stress = 0 is ν_eff = ν
exactly; u·∇u = 0 for a velocity u(z) along x), so the discrete solution is the exact one up
to the round-off of the linear solve.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.basal import CONTACT_LINES, NavierContactLine, NoSlip, make_bed_law
from femchute.cases import Basal, CaseError, load_case
from femchute.cutcell import FluidRegion, fluid_region
from femchute.discretisation import TaylorHoodQ2Q1
from femchute.discretisation.assembly import bed_coefficients, friction_parts
from femchute.simulation import build
from test_rheology_family import ZETA, layer

CASES = Path(__file__).resolve().parents[1] / "cases"
GRAVITY_CURRENT = CASES / "verification" / "gravity-current.toml"
NEWTONIAN = {"rheology": "bingham", "viscosity": 0.1, "yield_stress": 0.0,
             "regularisation": 100.0}
#: the film's tolerance, relative to the surface velocity: the discrete solution is the exact
#: one (module docstring), so only the round-off of the sparse LU solve and of the steady
#: Picard test (1e-12) is left; measured 3e-15 to 2e-14 on these films (8 cells in the depth,
#: ℓ_s from 1e-3 to 0.05 m), the bound keeps a factor 1e5 over it (as tests/test_voellmy.py)
ROUNDOFF = 1e-9


def navier_layer(slip_length, contact_line="navier-slip-everywhere", nz=8):
    basal = {"law": "no-slip"}
    if slip_length is not None:
        basal.update(contact_line=contact_line, slip_length=slip_length)
    return build(layer(NEWTONIAN, nz=nz, basal=basal))


def film(z, slip_length, nu=0.1, g=1.0, h=1.0, zeta=ZETA):
    """u(z) (m/s) of the steady Newtonian film on the Navier bed (module docstring)."""
    a = g * math.sin(zeta) / nu
    return a * (h * z - 0.5 * z * z) + slip_length * a * h


def velocity_dofs(sim):
    """(x, z, u) at the x-velocity dofs."""
    loc = sim.disc.velocity_dof_locations()
    u_dofs = np.arange(0, sim.disc.n_velocity, 2)
    return loc[0, u_dofs], loc[1, u_dofs], sim.x[u_dofs]


# ------------------------------------------------------------------- the exact film
SCHEMES = {"q2q1": {}, "p2p1": {"discretisation": {"scheme": "taylor-hood-p2p1"}},
           "q2p1disc": {"discretisation": {"scheme": "q2-p1disc"}},
           "q2q1-graded": {"mesh": {"nz": 8, "z_breaks": [0.3], "z_cells": [4, 4],
                                    "z_ratios": [0.5, 1.0]}}}


@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_navier_film_is_exact_for_every_pair(scheme):
    """The film of :func:`test_navier_film_is_exact` (ℓ_s = 0.05 m) with each element pair
    and a graded Q2–Q1 grid: every bed assembly passes ν_eff to the Navier drag (P2 and Q2
    hold the quadratic, P1/Q1 the linear pressure: exact, measured ≤ 2.4e-14)."""
    basal = {"law": "no-slip", "contact_line": "navier-slip-everywhere",
             "slip_length": 0.05}
    sim = build(layer(NEWTONIAN, basal=basal, **SCHEMES[scheme]))
    sim.steady_state(max_iterations=50, tolerance=1e-12)
    _, z, u = velocity_dofs(sim)
    np.testing.assert_allclose(u, film(z, 0.05), rtol=0, atol=ROUNDOFF * film(1.0, 0.05))


def test_fast_and_generic_assemblies_agree_on_the_navier_drag():
    """∫ s_N ν_eff u_x v_x ds over the wet parts of cut bed edges (a rough cut region, a
    non-Newtonian ν_eff): the fast Q2–Q1 and the generic assembly agree to round-off
    (tests/test_cut_pairs.py's bound), and the term is there."""
    from test_cut_pairs import ROUND_OFF, _rough_region, assert_assemblies_agree
    rng = np.random.default_rng(1)
    d = TaylorHoodQ2Q1(0.6, 0.2, 6, 4)
    region = _rough_region(d, rng)
    assert len(region.cut.bed_cells) > 0
    x_adv, x_old = rng.normal(size=d.n_dofs), rng.normal(size=d.n_dofs)

    def navier(xq, ub):
        return np.zeros_like(xq), None, 1.0 / (0.01 + xq)
    args = (x_adv, x_old, 0.01, (3.0, -9.0), lambda D: 0.01 + 0.02 / (D + 0.1), navier)
    fast = d.assemble(region, *args)
    assert_assemblies_agree(fast, d.assemble_generic(region, *args), ROUND_OFF)
    assert abs(fast.friction).max() > 0.0


@pytest.mark.parametrize("slip_length", [0.05, 0.01, 1e-3])
def test_navier_film_is_exact(slip_length):
    """ζ = 0.43 rad, ν = 0.1 m²/s, h = g = 1: u(z) at every x-velocity dof to round-off, the
    bed velocity u_b = ℓ_s g sin ζ h/ν = ℓ_s ∂u/∂z(0) (the Navier condition itself), w = 0."""
    sim = navier_layer(slip_length)
    assert type(sim.bed) is NavierContactLine and sim.bed.everywhere
    sim.steady_state(max_iterations=50, tolerance=1e-12)
    _, z, u = velocity_dofs(sim)
    scale = film(1.0, slip_length)
    np.testing.assert_allclose(u, film(z, slip_length), rtol=0, atol=ROUNDOFF * scale)
    np.testing.assert_allclose(sim.x[1:sim.disc.n_velocity:2], 0.0, atol=ROUNDOFF * scale)
    u_b = sim.x[sim.bed.bed_u]
    shear_at_bed = math.sin(ZETA) / 0.1                    # ∂u/∂z(0) = g sin ζ h/ν
    np.testing.assert_allclose(u_b, slip_length * shear_at_bed, rtol=ROUNDOFF)
    assert np.all(sim.bed.released) and np.all(sim.bed.zone)


def test_fully_wet_periodic_film_has_no_contact_line():
    """``navier-slip`` (not everywhere) on a film that wets the whole periodic bed: no
    contact line, nothing released, the no-slip film (ℓ_s = 0) to round-off."""
    sim = navier_layer(0.05, contact_line="navier-slip")
    sim.steady_state(max_iterations=50, tolerance=1e-12)
    assert len(sim.bed.contacts) == 0 and not sim.bed.released.any()
    _, z, u = velocity_dofs(sim)
    np.testing.assert_allclose(u, film(z, 0.0), rtol=0, atol=ROUNDOFF * film(1.0, 0.0))


def test_film_tends_to_no_slip_linearly_in_the_slip_length():
    """ℓ_s → 0: the film differs from the no-slip film by the uniform shift ℓ_s g sin ζ h/ν
    (exactly, the two exact profiles differ by it), so the bed velocity over ℓ_s is the same
    for every ℓ_s and the no-slip film is the limit."""
    noslip = navier_layer(None)
    noslip.steady_state(max_iterations=50, tolerance=1e-12)
    assert type(noslip.bed) is NoSlip
    _, _, u0 = velocity_dofs(noslip)
    for slip_length in (1e-2, 1e-4, 1e-6):
        sim = navier_layer(slip_length)
        sim.steady_state(max_iterations=50, tolerance=1e-12)
        _, _, u = velocity_dofs(sim)
        shift = slip_length * math.sin(ZETA) / 0.1
        np.testing.assert_allclose(u - u0, shift, rtol=0, atol=ROUNDOFF * film(1.0, 0.0))


def test_gravity_current_tends_to_no_slip_linearly_in_the_slip_length():
    """One step (Δt = 5 ms from the released column, the same fluid region) of
    cases/verification/gravity-current.toml with ``navier-slip`` against ``none``: outside
    the zone u_b = 0 exactly, and the velocity differs from the no-slip one by at most
    d(ℓ_s) → C ℓ_s.  C is the shear rate at the bed of the front cell (measured 49.9 1/s).
    The discrete Robin problem gives d = C ℓ_s/(1 + ℓ_s/ℓ*) with ℓ* the local length of the
    front cell's wet wedge (measured from d at 1e-6 and 1e-7 m: ℓ* ≈ 18 µm), so d/ℓ_s at
    ℓ_s = 1e-8 and 1e-7 m differ by ~(1e-7 − 1e-8)/ℓ* = 0.5 %: bounded by 2 %.  Both are
    far below the ℓ_s = 1 mm of a real case, where d/ℓ_s is 7 1/s (the slip is then not
    small against the wedge)."""
    def one_step(extra):
        sim = build(load_case(GRAVITY_CURRENT, extra))
        sim.advance(0.005)
        return sim
    ref = one_step([])
    nv = ref.disc.n_velocity
    rates = []
    for slip_length in (1e-7, 1e-8):
        sim = one_step(["basal.contact_line=navier-slip", f"basal.slip_length={slip_length}"])
        assert np.array_equal(sim.region.cells, ref.region.cells)
        bed = sim.bed
        assert len(bed.contacts) == 1 and bed.sides[0] == 1
        assert np.all(sim.x[bed.bed_u[~bed.released]] == 0.0)
        assert bed.released.sum() >= 2
        rates.append(np.abs(sim.x[:nv] - ref.x[:nv]).max() / slip_length)
    print(f"d/l_s = {rates[0]:.4f}, {rates[1]:.4f} 1/s")
    assert 10.0 < rates[1] < 1e3                      # the front's bed shear rate, 1/s
    assert rates[0] == pytest.approx(rates[1], rel=0.02)


# --------------------------------------------------------------------------- the zone
NX, LENGTH = 10, 1.0          # dx = 0.1 m: bed nodes at multiples of 0.05 m


def bed_law(slip_length=0.01, width=5.0, periodic=False, everywhere=False):
    disc = TaylorHoodQ2Q1(LENGTH, 0.5, NX, 2, periodic_x=periodic)
    return NavierContactLine(disc, slip_length, width, everywhere=everywhere)


def wet(bed, columns):
    """The region whose bed row is full in ``columns`` (and one full cell above each)."""
    nz = bed.disc.nz
    columns = np.asarray(columns, dtype=np.int64)
    bed.start_region(FluidRegion.whole(np.concatenate([columns * nz, columns * nz + 1])))
    xs = bed.disc.velocity_dof_locations()[0, bed.bed_u]
    return np.unique(np.round(xs[bed.released], 12))


def test_zone_of_a_front_mid_domain():
    """Wet columns 0-4 of 10 (x < 0.5 m), ℓ_s = 0.01 m: one contact point x_c = 0.5 m
    facing +x.  Width 5 ℓ_s = 0.05 m: the zone is the last wet cell [0.4, 0.5]; its node at
    0.4 touches the held column 3, so its mid node and the contact node slip.  Width
    15 ℓ_s = 0.15 m: cell [0.3, 0.4] starts 0.1 m < 0.15 m from x_c and joins."""
    bed = bed_law()
    np.testing.assert_allclose(wet(bed, range(5)), [0.45, 0.5])
    np.testing.assert_allclose(bed.contacts, [0.5])
    np.testing.assert_array_equal(bed.sides, [1])
    np.testing.assert_array_equal(np.flatnonzero(bed.zone), [4])
    wide = bed_law(width=15.0)
    np.testing.assert_allclose(wet(wide, range(5)), [0.35, 0.4, 0.45, 0.5])
    np.testing.assert_array_equal(np.flatnonzero(wide.zone), [3, 4])
    # the held dofs are all the tangential bed dofs but those (wet or dry): u_b = 0 there
    assert len(bed.stick_dofs()) == len(bed.bed_u) - 2
    np.testing.assert_array_equal(np.sort(bed.held_dofs()), np.sort(bed.stick_dofs()))
    # the end x = 0 of a bounded domain is no contact line: a current from x = 0
    assert bed.contacts.min() > 0.0


def test_zone_of_two_fronts():
    """Wet columns 3-6 (0.3 < x < 0.7 m): contacts at 0.3 (facing −x) and 0.7 (+x), each
    with its own last cell; the same in an x-periodic domain."""
    for periodic in (False, True):
        bed = bed_law(periodic=periodic)
        np.testing.assert_allclose(wet(bed, [3, 4, 5, 6]), [0.3, 0.35, 0.65, 0.7])
        np.testing.assert_allclose(np.sort(bed.contacts), [0.3, 0.7])
        np.testing.assert_array_equal(bed.sides[np.argsort(bed.contacts)], [-1, 1])
        np.testing.assert_array_equal(np.flatnonzero(bed.zone), [3, 6])


def test_zone_across_the_periodic_seam():
    """x-periodic, wet columns 8, 9, 0, 1: one run across x = 0 = L, contacts at 0.2 (+x)
    and 0.8 (−x); the seam node x = 0 (= L) lies between wet held cells and stays held.  In
    a bounded domain the same columns are two runs ending at the walls: contacts at 0.2 and
    0.8 as well, but x = 0 and x = L are no contact lines."""
    for periodic in (True, False):
        bed = bed_law(periodic=periodic)
        np.testing.assert_allclose(wet(bed, [8, 9, 0, 1]), [0.15, 0.2, 0.8, 0.85])
        np.testing.assert_allclose(np.sort(bed.contacts), [0.2, 0.8])


def test_fully_wet_and_fully_dry_beds_have_no_contact_line():
    """All columns wet (periodic or bounded) or none: no contact point, no zone, every
    tangential bed dof held (the no-slip bed)."""
    for periodic in (False, True):
        for columns in (range(NX), []):
            bed = bed_law(periodic=periodic)
            assert len(wet(bed, columns)) == 0
            assert len(bed.contacts) == 0 and not bed.zone.any()
            assert len(bed.stick_dofs()) == len(bed.bed_u)


def test_zone_everywhere_is_the_wet_bed():
    """``navier-slip-everywhere``: every node of a wet bed cell slips, contact or not."""
    bed = bed_law(everywhere=True)
    np.testing.assert_allclose(wet(bed, [3, 4, 5]), np.arange(0.3, 0.6 + 1e-9, 0.05))
    np.testing.assert_array_equal(np.flatnonzero(bed.zone), [3, 4, 5])
    assert len(wet(bed, range(NX))) == 2 * NX + 1


def test_contact_point_of_a_cut_front():
    """Column depths 0.2 m in columns 0-4, 0.1 m in column 5, 0 beyond: η at the edge
    x = 0.6 is the mean 0.05 m and 0 at the centre 0.65 (femchute.cutcell.surface_heights),
    so the bed is wet up to x_c = 0.65 m exactly, the middle of the cut cell 6, whose wet
    length is its bed rule's weight.  Width 5 ℓ_s = 0.05 m: the zone is cell 6 alone (its
    wet part, 0.05 m, reaches x_c); its nodes 0.65 and 0.7 slip, 0.6 (shared with the held
    cell 5) does not."""
    bed = bed_law()
    h = np.array([0.2] * 5 + [0.1] + [0.0] * 4)
    region = fluid_region(h, NX, 2, 0.1, 0.25, min_fraction=0.0)
    bed.start_region(region)
    np.testing.assert_allclose(bed.contacts, [0.65], rtol=1e-12)
    np.testing.assert_allclose(bed.wet_length[6], 0.05, rtol=1e-12)
    np.testing.assert_array_equal(np.flatnonzero(bed.zone), [6])
    xs = bed.disc.velocity_dof_locations()[0, bed.bed_u]
    np.testing.assert_allclose(np.sort(xs[bed.released]), [0.65, 0.7])


def test_friction_is_the_viscous_drag_in_the_zone():
    """(c_F, k_D, s_N) = (0, None, 1/ℓ_s in the zone's columns, 0 elsewhere); the assembly
    turns s_N into the drag k_D = s_N ν_eff and refuses s_N without ν_eff."""
    bed = bed_law(slip_length=0.02)
    wet(bed, range(5))
    xq = np.array([[0.05, 0.41, 0.49, 0.55]])
    c, k, s = friction_parts(bed.friction()(xq, None))
    assert k is None and np.all(c == 0.0)
    np.testing.assert_array_equal(s, [[0.0, 50.0, 50.0, 0.0]])
    nu = np.full_like(xq, 0.3)
    c, k = bed_coefficients(bed.friction(), xq, None, nu)
    np.testing.assert_allclose(k, [[0.0, 15.0, 15.0, 0.0]], rtol=1e-15)
    with pytest.raises(ValueError, match="passes no nu_eff"):
        bed_coefficients(bed.friction(), xq, None)


# ------------------------------------------------------------------------- the case
def test_case_builds_the_law():
    """The case's choices are :data:`femchute.basal.CONTACT_LINES`; 'none' is the no-slip
    law itself, the others its subclass with the case's ℓ_s and width (m)."""
    from femchute.cases import reference_rows
    rows = {(r[0], r[1]): r for r in reference_rows()}
    assert rows[("basal", "contact_line")][6] == CONTACT_LINES
    assert CONTACT_LINES == ("none", "navier-slip", "navier-slip-everywhere")
    disc = TaylorHoodQ2Q1(LENGTH, 0.5, NX, 2)
    assert type(make_bed_law(disc, Basal(law="no-slip"))) is NoSlip
    law = make_bed_law(disc, Basal(law="no-slip", contact_line="navier-slip",
                                   slip_length=0.002, contact_width=3.0))
    assert type(law) is NavierContactLine and not law.everywhere
    assert law.slip_length == 0.002 and law.width == pytest.approx(0.006, rel=1e-15)
    case = load_case(GRAVITY_CURRENT)
    assert case.basal.contact_line == "none" and case.basal.slip_length is None


@pytest.mark.parametrize("overrides, message", [
    (["basal.contact_line=navier"], r"^basal\.contact_line = 'navier': must be one of"),
    (["basal.contact_line=navier-slip"],
     r"^missing required key basal\.slip_length \(basal\.contact_line = 'navier-slip'\)$"),
    (["basal.contact_line=navier-slip", "basal.slip_length=-0.001"],
     r"^basal\.slip_length = -0\.001: must be > 0$"),
    (["basal.contact_line=navier-slip", "basal.slip_length=0"],
     r"^basal\.slip_length = 0\.0: must be > 0$"),
    (["basal.contact_line=navier-slip", "basal.slip_length=0.001",
      "basal.contact_width=-1"], r"^basal\.contact_width = -1\.0: must be >= 0$"),
    (["basal.law=free-slip", "basal.contact_line=navier-slip", "basal.slip_length=0.001"],
     r"^basal\.contact_line = 'navier-slip' is for basal\.law = 'no-slip', not "
     r"basal\.law = 'free-slip'"),
    (["basal.law=coulomb", "basal.friction_angle_deg=20",
      "basal.contact_line=navier-slip-everywhere", "basal.slip_length=0.001"],
     r"^basal\.contact_line = 'navier-slip-everywhere' is for basal\.law = 'no-slip', "
     r"not basal\.law = 'coulomb'"),
])
def test_case_errors_name_the_key(overrides, message):
    with pytest.raises(CaseError, match=message):
        load_case(GRAVITY_CURRENT, overrides)


def test_case_errors_for_a_curved_bed_and_walls():
    navier = ["basal.law=no-slip", "basal.contact_line=navier-slip",
              "basal.slip_length=0.001"]
    with pytest.raises(CaseError, match=r"^basal\.contact_line = 'navier-slip': a curved "
                                        r"bed \(geometry\.bend_starts\) is not supported"):
        load_case(CASES / "curved" / "release-runout.toml", navier)
    with pytest.raises(CaseError, match=r"^basal\.contact_line = 'navier-slip': walls "
                                        r"across the flow \(walls\.positions\) are not "
                                        r"supported"):
        load_case(CASES / "release" / "dam-break-wall.toml", navier)
