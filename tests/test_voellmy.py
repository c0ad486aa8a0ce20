"""The Voellmy bed (``basal.law = "voellmy"``, docs/theory-bed.md, "Voellmy drag"): bed shear
stress tan δ N⁺ + g u_b²/ξ against the slip, the stick state of the stick Coulomb model, the
drag as the Robin term ∫_bed k_D u_x v_x ds with k_D = g |u_b*|/ξ.

Exact check: in a steady uniform layer the bed carries the whole weight, g sin ζ h =
tan δ g cos ζ h + g u_b²/ξ, so u_b = sqrt(ξ h (sin ζ − tan δ cos ζ)) whatever the rheology.
Discretely this balance is the sum of the x-momentum rows (the test function v = (1, 0) is in
the velocity space), with the hydrostatic bed normal stress N = g cos ζ h that the Q1
pressure holds exactly and k_D u_b = g u_b²/ξ once the lagged speed equals the speed: the
terminal velocity is reached to the Picard tolerance (round-off), on any mesh.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import simulation_loop
from femchute.basal import CoulombStick, Voellmy, make_bed_law
from femchute.cases import Basal, CaseError, load_case
from femchute.cutcell import FluidRegion
from femchute.discretisation import TaylorHoodQ2Q1
from femchute.rheology import effective_viscosity
from femchute.simulation import build
from test_rheology_family import MU_I, ZETA, layer

CASES = Path(__file__).resolve().parents[1] / "cases"
DELTA, XI = 15.0, 10.0
VOELLMY = {"law": "voellmy", "friction_angle_deg": DELTA, "turbulence_coefficient": XI}
RHEOLOGIES = {
    "bingham": {"viscosity": 0.1, "yield_stress": 0.1, "regularisation": 100.0},
    "mu-i": MU_I,
    "pressure-yield": {"rheology": "pressure-yield", "viscosity": 0.1,
                       "regularisation": 100.0, "internal_friction_angle_deg": 20.0},
}
ROUNDOFF = 1e-9


def terminal_velocity(zeta=ZETA, delta=DELTA, xi=XI, g=1.0, h=1.0):
    """u_b = sqrt(ξ h (sin ζ − tan δ cos ζ)) (m/s); g cancels (kinematic drag g u²/ξ)."""
    return math.sqrt(xi * h * (math.sin(zeta) - math.tan(math.radians(delta)) * math.cos(zeta)))


def bed_velocity(sim):
    return sim.x[sim.disc.bed_dofs(component=0)]


def mean_velocity(sim):
    h = sim.case.geometry.height
    return float(sim.diagnostics.profiles(sim.x, np.array([0.1 * h]), np.array([h]))
                 ["u_mean"][0])


@pytest.mark.parametrize("rheology", sorted(RHEOLOGIES))
def test_steady_layer_reaches_the_terminal_bed_velocity(rheology):
    """ζ = 0.43 rad, δ = 15°, ξ = 10 m/s², h = g = 1: u_b = 1.3165 m/s for every rheology,
    from a moving start (u = 0.5 m/s; from rest the steady problem has no drag in its first
    sliding solve and is singular), steady Picard to 1e-12 (the drag's lagged speed is
    averaged with the iterate's: Heron's iteration for the square root)."""
    sim = build(layer(RHEOLOGIES[rheology], basal=VOELLMY, initial={"velocity": 0.5}))
    iterations = sim.steady_state(max_iterations=1000, tolerance=1e-12)
    u_b = bed_velocity(sim)
    exact = terminal_velocity()
    print(f"{rheology}: u_b = {u_b.mean():.12f} (exact {exact:.12f}), {iterations} solves")
    assert exact == pytest.approx(1.3165, abs=1e-4)
    assert np.all(sim.bed.node_state == 1)
    np.testing.assert_allclose(u_b, exact, rtol=ROUNDOFF)


def test_each_step_gains_the_exact_momentum_of_the_linearised_drag():
    """Backward Euler from rest, Bingham.  The bed is stuck until its reaction reaches
    tan δ N (the stick state); in every step that ends with the whole bed sliding the layer's
    momentum balance h (ū − ūⁿ)/Δt = g h (sin ζ − tan δ cos ζ) − (g/ξ) |u_bⁿ| u_b holds to
    round-off (the Robin term with the lagged speed), and the bed velocity tends to the
    terminal one.  A rigid plug would obey u_b ↦ (u_b + aΔt)/(1 + κΔt u_b), κ = g/(ξ h), a
    contraction with the factor (1 − κ u∞ Δt)/(1 + κ u∞ Δt) = 0.88 (Δt = 0.5 s, rate
    2κu∞ = 0.26 1/s); with the sheared Bingham layer the error decays at 0.13 1/s (measured,
    a factor 13 every 20 s: 2.9e-6 at 100 s, 7.5e-12 at 200 s), so 400 steps reach the
    round-off tolerance with a factor 100 to spare."""
    sim = build(layer(RHEOLOGIES["bingham"], basal=VOELLMY))
    zeta, dt = ZETA, 0.5
    a = math.sin(zeta) - math.tan(math.radians(DELTA)) * math.cos(zeta)
    prev_mean, prev_ub = mean_velocity(sim), bed_velocity(sim)[0]
    sliding = 0
    for step in range(400):
        sim.advance(dt)
        mean, ub = mean_velocity(sim), bed_velocity(sim)[0]
        if np.all(sim.bed.node_state == 1):
            sliding += 1
            gained = (mean - prev_mean) / dt
            expected = a - abs(prev_ub) * ub / XI
            assert abs(gained - expected) < ROUNDOFF, step
        prev_mean, prev_ub = mean, ub
    print(f"{sliding} of 400 steps sliding; u_b = {ub:.12f}, terminal "
          f"{terminal_velocity():.12f}")
    assert sliding > 350
    np.testing.assert_allclose(bed_velocity(sim), terminal_velocity(), rtol=ROUNDOFF)


def test_voellmy_bed_below_the_friction_angle_stays_stuck():
    """ζ = 10° < δ = 15° from rest: the stick state holds (u_b = 0 exactly, the drag vanishes
    at rest) and the layer above follows the no-slip solution to round-off, as for the stick
    Coulomb model."""
    common = dict(material=RHEOLOGIES["bingham"], zeta=math.radians(10.0))
    voellmy = build(layer(basal=VOELLMY, **common))
    noslip = build(layer(basal={"law": "no-slip"}, **common))
    for _ in range(10):
        voellmy.advance(0.05)
        noslip.advance(0.05)
        assert np.all(bed_velocity(voellmy) == 0.0)
        nv = noslip.disc.n_velocity
        np.testing.assert_allclose(voellmy.x[:nv], noslip.x[:nv], rtol=0,
                                   atol=ROUNDOFF * np.abs(noslip.x[:nv]).max())


def test_marker_tracked_layer_with_the_voellmy_drag_on_cut_cells():
    """The sliding release of cases/release/coulomb-slide.toml (depth/dz = 4.37, cut cells)
    on a Voellmy bed (ξ = 5 m/s²): each step's mean momentum gain is exact, the drag
    integrated over the wet part of the cut bed edges."""
    case = load_case(CASES / "release" / "coulomb-slide.toml",
                     ["basal.law=voellmy", "basal.turbulence_coefficient=5.0",
                      "time.end=0.01"])
    sim = build(case)
    loop = simulation_loop(sim)
    zeta, delta, h, g = math.radians(45.0), math.radians(25.0), 0.00874, 9.81
    a = g * (math.sin(zeta) - math.tan(delta) * math.cos(zeta))
    xm, hm = np.array([0.02]), np.array([h])

    def state():
        return (sim.diagnostics.profiles(sim.x, xm, hm)["u_mean"][0],
                sim.disc.velocity_at(sim.x, np.array([[0.02, 0.0]]))[0, 0])
    mean0, ub0 = state()
    for _ in range(10):
        dt = loop.aligned_dt(sim.stable_dt())
        loop.time_step(dt)
        mean, ub = state()
        expected = a - g / 5.0 * abs(ub0) * ub / h
        assert (mean - mean0) / dt == pytest.approx(expected, rel=1e-6, abs=1e-6 * a)
        mean0, ub0 = mean, ub


# ------------------------------------------------------------------------- the law itself
@pytest.fixture(scope="module")
def disc():
    return TaylorHoodQ2Q1(0.05, 0.05, 3, 4, periodic_x=True)


def test_the_law_is_registered_and_checked(disc):
    basal = Basal(law="voellmy", friction_angle_deg=20.0, turbulence_coefficient=400.0,
                  active_set_iterations=5)
    bed = make_bed_law(disc, basal, gravity=9.81)
    assert type(bed) is Voellmy and isinstance(bed, CoulombStick)
    assert bed.drag_factor == pytest.approx(9.81 / 400.0, rel=1e-15)
    assert bed.max_iterations == 5
    with pytest.raises(ValueError, match="needs the gravity"):
        make_bed_law(disc, basal)
    paper = CASES / "paper" / "coulomb-d25-coarse.toml"
    with pytest.raises(CaseError, match=r"^missing required key basal.turbulence_coefficient "
                                        r"\(basal.law = 'voellmy'\)$"):
        load_case(paper, ["basal.law=voellmy"])
    with pytest.raises(CaseError, match=r"basal.turbulence_coefficient = 0.0: must be > 0"):
        load_case(paper, ["basal.law=voellmy", "basal.turbulence_coefficient=0"])


def test_friction_gives_the_coulomb_factor_and_the_lagged_drag(disc):
    """First solve of a step: k_D = (g/ξ)|u_b| from the slip velocity the assembly passes;
    after an update: (g/ξ)(|u_b*| + |u_b|)/2 at the nodes; c_F as the stick model's."""
    basal = Basal(law="voellmy", friction_angle_deg=20.0, turbulence_coefficient=400.0)
    bed = make_bed_law(disc, basal, gravity=9.81)
    stick = make_bed_law(disc, Basal(law="coulomb", friction_angle_deg=20.0))
    x = np.zeros(disc.n_dofs)
    x[bed.bed_u] = 2.0
    for law in (bed, stick):
        law.start_step(x)
    xq = np.linspace(0.0, 0.05, 7).reshape(1, -1)
    c, k = bed.friction()(xq, np.full_like(xq, -3.0))
    np.testing.assert_array_equal(c, stick.friction()(xq, None))
    np.testing.assert_allclose(k, 9.81 / 400.0 * 3.0, rtol=1e-15)
    x_new = x.copy()
    x_new[bed.bed_u] = 4.0
    n = disc.n_dofs
    bed.update(x_new, np.zeros(n), np.ones(n), np.arange(n))
    _, k = bed.friction()(xq, np.zeros_like(xq))
    np.testing.assert_allclose(k, 9.81 / 400.0 * 3.0, rtol=1e-13)     # (2 + 4)/2


def test_fast_assembly_matches_generic_with_the_drag():
    """The drag term ∫_bed k_D u_x v_x ds of both assemblies agrees to round-off."""
    disc = TaylorHoodQ2Q1(1.0, 0.25, 7, 5)
    rng = np.random.default_rng(4)
    x_adv, x_old = rng.normal(size=disc.n_dofs), rng.normal(size=disc.n_dofs)
    active = np.union1d(np.sort(rng.choice(disc.ncells, 20, replace=False)), [0, 5, 10])

    def nu(s):
        return effective_viscosity(s, 0.01, 0.04, 100.0)

    def friction(xq, ub):
        return 0.4 * np.sign(ub), 0.3 * np.abs(ub) * (1 + xq)
    a = disc.assemble(active, x_adv, x_old, 1e-3, (6.0, -7.0), nu, friction)
    b = disc.assemble_generic(FluidRegion.whole(active), x_adv, x_old, 1e-3, (6.0, -7.0), nu,
                              friction)
    A, B = a.friction, b.friction
    assert abs(A - B).max() <= 1e-12 * abs(B).max()
    no_drag = disc.assemble(active, x_adv, x_old, 1e-3, (6.0, -7.0), nu,
                            lambda xq, ub: 0.4 * np.sign(ub))
    assert abs(A - no_drag.friction).max() > 1e-3 * abs(A).max()


def test_checkpoint_state_is_the_stick_models(disc):
    basal = Basal(law="voellmy", friction_angle_deg=20.0, turbulence_coefficient=400.0)
    bed = make_bed_law(disc, basal, gravity=9.81)
    assert set(bed.state()) == {"state", "tensile", "unconverged_steps"}
    fresh = make_bed_law(disc, basal, gravity=9.81)
    fresh.load_state(bed.state())
