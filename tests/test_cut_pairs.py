"""Cut cells for every element pair of the registry (femchute/discretisation/cut_generic.py;
docs/theory-surface.md, "Cut cells").

The generic cut-cell assembly evaluates each pair's own scikit-fem elements at the sub-cell
quadrature points; for Q2–Q1 it must reproduce the fast structured assembly term by term, and
for every pair the exact marker-tracked solutions of tests/test_release.py (a still pool, a
Nusselt film, a sliding Coulomb layer, depth/Δz = 4.37) are polynomials the pair's spaces hold
and that the cut rule integrates exactly, so they come out to round-off.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import load_case
from femchute.cutcell import _cut_rule, fluid_region, multivalued_columns, triangle_rules
from femchute.discretisation import TaylorHoodQ2Q1, get_scheme, schemes
from femchute.simulation import build

CASES = Path(__file__).resolve().parents[1] / "cases" / "release"
G = 9.81
#: a sum of the ~10² products of one matrix entry carries a relative round-off of at most
#: ~10² ε ≈ 2e-14 of the largest entry; the two assemblies order their sums differently
ROUND_OFF = 1e-13


def _rough_region(disc, rng):
    """A rough surface over a 6 × 4 grid: full, cut (flat, sloped, peaked) and thin cells,
    one column below the 1 % floor."""
    h = rng.uniform(0.02, 0.17, disc.nx)
    h[-1] = 0.004
    return fluid_region(h, disc.nx, disc.nz, disc.dx, disc.dz, 0.01)


def test_generic_cut_assembly_equals_the_fast_q2q1_assembly():
    """Matrix, friction and normal-force operators and right-hand side of a cut region with a
    non-Newtonian viscosity, random advection and a position-dependent friction: the generic
    path (scikit-fem's elements at the points, face jumps by differences) and the structured
    one (tensor-product Lagrange polynomials, reference face matrices) agree to round-off."""
    rng = np.random.default_rng(1)
    d = TaylorHoodQ2Q1(0.6, 0.2, 6, 4)
    region = _rough_region(d, rng)
    assert 0 < len(region.cut.cells) < len(region.cells)
    x_adv, x_old = rng.normal(size=d.n_dofs), rng.normal(size=d.n_dofs)
    args = (x_adv, x_old, 0.01, (3.0, -9.0), lambda D: 0.01 + 0.02 / (D + 0.1),
            lambda xq, ub: 0.4 * np.tanh(ub) + xq)
    assert_assemblies_agree(d.assemble(region, *args), d.assemble_generic(region, *args),
                            ROUND_OFF)


def assert_assemblies_agree(fast, generic, tolerance):
    """The fast and the generic assembly of one step system agree: matrix, friction and
    normal-force operators and right-hand side within ``tolerance`` × their largest entry,
    and the same active dofs."""
    for name in ("base", "friction", "normal_force"):
        a, b = getattr(fast, name), getattr(generic, name)
        assert abs(a - b).max() <= tolerance * abs(b).max(), name
    assert np.abs(fast.rhs - generic.rhs).max() <= tolerance * np.abs(generic.rhs).max()
    np.testing.assert_array_equal(fast.active, generic.active)


def test_triangle_rules_split_the_cut_rule_along_the_diagonal():
    """For random local surfaces (crossing the bottom, the top and the diagonal): the two
    triangles' weights sum to the cell rule's, their points with weight lie in their triangle,
    and a polynomial is integrated as by the cell rule; for a flat surface τ = 0.37 the lower
    triangle holds ∫ min(s, τ) ds = τ − τ²/2 and its first moment ∫ min(s, τ)²/2 ds."""
    rng = np.random.default_rng(2)
    tau = rng.uniform(-0.5, 1.5, (200, 3))
    s, t, w, _, _ = _cut_rule(tau, 1.0, 1.0)
    (ls, lt, lw), (us, ut, uw) = triangle_rules(tau, 1.0, 1.0)
    np.testing.assert_allclose(lw.sum(1) + uw.sum(1), w.sum(1), rtol=1e-13, atol=1e-15)
    assert np.all(lt[lw > 0] <= ls[lw > 0] + 1e-14)
    assert np.all(ut[uw > 0] >= us[uw > 0] - 1e-14)

    def f(s_, t_):
        return s_**3 * t_**2 + s_ * t_ - 0.3 * t_**2
    np.testing.assert_allclose((lw * f(ls, lt)).sum(1) + (uw * f(us, ut)).sum(1),
                               (w * f(s, t)).sum(1), rtol=1e-12, atol=1e-15)
    tf = 0.37
    (ls, lt, lw), _ = triangle_rules(np.full((1, 3), tf), 1.0, 1.0)
    assert lw.sum() == pytest.approx(tf - tf**2 / 2, rel=1e-14)
    assert (lw * lt).sum() == pytest.approx(tf**3 / 6 + (1 - tf) * tf**2 / 2, rel=1e-14)


def _run(name, scheme, *overrides):
    sim = build(load_case(CASES / f"{name}.toml",
                          [f"discretisation.scheme='{scheme}'", *overrides]))
    run_simulation(sim)
    return sim


@pytest.mark.parametrize("scheme", schemes())
def test_every_pair_holds_the_still_pool_at_rest_with_its_true_bed_pressure(scheme):
    """depth/Δz = 4.37: after 100 steps |u| < 1e-8 m/s and p_bed = g depth to round-off
    (the acceptance bound is 0.5 %; whole cells are 14 % off)."""
    sim = _run("still-pool", scheme)
    assert sim.steps >= 100
    assert np.max(np.abs(sim.x[:sim.disc.n_velocity])) < 1e-8
    xs = sim.grid.column_centres()
    p = sim.disc.pressure_at(sim.x, np.column_stack([xs, np.zeros_like(xs)]))
    assert np.max(np.abs(p / (G * 0.0437) - 1)) < 1e-10


@pytest.mark.parametrize("scheme", schemes())
def test_every_pair_gives_the_nusselt_film_its_true_surface_velocity(scheme):
    """u_surf = g sin ζ h²/(2ν) with about four cells through the depth: within 1 % (the
    acceptance bound; the staircase gives +31 %), in fact within the e^-32 transient left."""
    sim = _run("nusselt-film", scheme)
    h = 0.00874
    exact = G * math.sin(math.radians(10.0)) * h**2 / (2 * 0.01)
    xs = sim.grid.column_centres()
    u = sim.disc.velocity_at(sim.x, np.column_stack([xs, sim.column_depth()]))[:, 0]
    assert np.max(np.abs(u / exact - 1)) < 1e-6


@pytest.mark.parametrize("scheme", schemes())
def test_every_pair_slides_the_coulomb_layer_with_the_exact_acceleration(scheme):
    """Mean acceleration g (sin ζ − tan δ cos ζ) and p_bed = g cos ζ h within 0.5 %
    (measured: 1e-6 or better for every pair)."""
    sim = build(load_case(CASES / "coulomb-slide.toml", [f"discretisation.scheme='{scheme}'"]))
    loop = simulation_loop(sim)
    zeta, delta, h = math.radians(45.0), math.radians(25.0), 0.00874
    ts, um = [0.0], [1.0]
    while sim.t < 0.05 - 1e-12:
        loop.time_step(loop.aligned_dt(sim.stable_dt()))
        ts.append(sim.t)
        um.append(sim.diagnostics.profiles(sim.x, np.array([0.02]),
                                           np.array([h]))["u_mean"][0])
    a = np.polyfit(ts[1:], um[1:], 1)[0]
    assert a == pytest.approx(G * (math.sin(zeta) - math.tan(delta) * math.cos(zeta)),
                              rel=5e-3)
    xs = sim.grid.column_centres()
    p = sim.disc.pressure_at(sim.x, np.column_stack([xs, np.zeros_like(xs)]))
    np.testing.assert_allclose(p, G * math.cos(zeta) * h, rtol=5e-3)


def test_a_dry_triangle_of_a_cut_cell_keeps_no_pressure_dof_of_its_own():
    """A P2–P1 cut cell whose surface meets the bed at its left edge (τ = 0, 0.3, 0.6): the
    upper-left triangle holds no fluid, so its top-left pressure vertex (held by no other wet
    triangle) is left out, while the velocity dofs (controlled by the ghost penalty across the
    diagonal) stay."""
    d = get_scheme("taylor-hood-p2p1")(0.3, 0.1, 3, 1)
    # column depths 0, 0.03, 0.06 m: η = 0 over the left half of cell 0, 0.015 m at its
    # right edge (τ = 0, 0, 0.15: fraction 0.0375, above the floor), so η < z there
    # everywhere on the upper-left triangle {t > s}
    region = fluid_region(np.array([0.0, 0.03, 0.06]), 3, 1, d.dx, d.dz, 0.01)
    assert region.cut.cells[0] == 0
    np.testing.assert_allclose(region.cut.tau[0], [0.0, 0.0, 0.15])
    x = np.zeros(d.n_dofs)
    system = d.assemble(region, x, x, 1e-3, (0.0, -G), lambda D: 0.01 + 0 * D)
    corner = d.n_velocity + d.pressure_nodes[0, 1]     # top-left vertex of the first cell: dry
    assert corner not in system.active
    A = system.matrix.tocsr()[system.active][:, system.active]
    assert np.all(np.abs(A).sum(axis=1) > 0)   # no empty row among the kept dofs


# ------------------------------------------------------------- multi-valued columns
def test_multivalued_columns_are_those_with_markers_above_an_empty_cell():
    """Columns: a layer from the bed, a nose lifted off the bed, an empty column, a layer with
    an empty cell inside it, and a full column."""
    phi = np.array([[1.0, 0.4, 0.0], [0.0, 0.6, 0.3], [0.0, 0.0, 0.0], [1.0, 0.0, 0.2],
                    [1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(multivalued_columns(phi), [False, True, False, True, False])


def test_marker_fraction_replaces_the_height_function_in_multivalued_columns_only():
    """With marker fractions, a multi-valued column's cells are whole cells weighted by φ (area
    φ Δx Δz each, bed edge φ Δx; φ ≥ 1 full; below the floor left out), and every other
    column's cells and rules are those of the height function, bit for bit."""
    nx, nz, dx, dz = 4, 3, 0.1, 0.05
    h = np.array([0.07, 0.06, 0.02, 0.0])
    phi = np.zeros((nx, nz))
    phi[0] = [1.0, 0.4, 0.0]                      # single-valued: keeps the height function
    phi[2] = [0.0, 0.6, 1.0]                      # a nose above an empty bed cell
    phi[3] = [0.005, 0.0, 0.3]                    # below the floor at the bed, a jet above
    ref = fluid_region(h, nx, nz, dx, dz, 0.01)
    mf = fluid_region(h, nx, nz, dx, dz, 0.01, marker_fraction=phi)
    col = mf.cut.cells // nz
    rcol = ref.cut.cells // nz
    for c in (0, 1):
        sel, rsel = col == c, rcol == c
        np.testing.assert_array_equal(mf.cut.cells[sel], ref.cut.cells[rsel])
        np.testing.assert_array_equal(mf.cut.w[sel], ref.cut.w[rsel])
    np.testing.assert_array_equal(mf.cells[mf.cells // nz < 2], ref.cells[ref.cells // nz < 2])
    cells2 = mf.cells[mf.cells // nz >= 2]
    np.testing.assert_array_equal(cells2, [2 * nz + 1, 2 * nz + 2, 3 * nz + 2])
    assert 2 * nz + 2 not in mf.cut.cells                          # φ = 1: a full cell
    area = dict(zip(mf.cut.cells.tolist(), mf.cut.w.sum(axis=1) / (dx * dz)))
    assert area[2 * nz + 1] == pytest.approx(0.6, rel=1e-14)
    assert area[3 * nz + 2] == pytest.approx(0.3, rel=1e-14)
    assert 3 * nz not in mf.cut.bed_cells and 2 * nz not in mf.cells


def test_a_collapse_with_marker_fractions_runs_stops_and_keeps_its_mass(tmp_path):
    """The coarse a = 2 collapse, whose foot overhangs the no-slip bed (multi-valued columns at
    the column's side in most steps): it runs to its stop and keeps the released area
    exactly (the fractions only change where the markers' area is integrated)."""
    case = load_case(CASES / "column-collapse.toml",
                     ["discretisation.overhang='marker-fraction'"])
    sim = build(case)
    summary = run_simulation(sim, tmp_path / "run")
    assert summary["status"] == "finished"
    assert sim.mass_balance()["error"] == pytest.approx(0.0, abs=1e-15)
    assert summary["x_front"] > 3 * 0.05


def test_marker_fraction_needs_cut_cells():
    from femchute.cases import CaseError
    with pytest.raises(CaseError, match="discretisation.overhang"):
        load_case(CASES / "column-collapse.toml", ["discretisation.overhang='marker-fraction'",
                                                   "discretisation.surface='whole-cell'"])
