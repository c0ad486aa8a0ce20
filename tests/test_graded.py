"""Tensor-product graded meshes (docs/theory-fem.md, "Graded meshes"): the [mesh] grading keys
and their one-line errors, the grid lines they make, and (below) the exact checks of the
discretisation, the free surface and the outputs on graded meshes."""
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import CaseError, load_case
from femchute.cutcell import FluidRegion
from femchute.grading import grid_lines, mesh_lines, refine_cells, segment_lines
from test_cut_pairs import assert_assemblies_agree

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "nusselt-film.toml"


# ------------------------------------------------------------------------- grid lines
def test_a_segment_samples_one_geometric_map():
    # cell k of n is ratio^(1/n) times cell k - 1, whatever n: refining by 2 keeps every edge
    x4 = segment_lines(0.2, 1.0, 4, 5.0)
    x8 = segment_lines(0.2, 1.0, 8, 5.0)
    h = np.diff(x4)
    assert np.allclose(h[1:] / h[:-1], 5.0 ** 0.25, rtol=1e-12)
    assert np.allclose(x8[::2], x4, rtol=0, atol=1e-15)
    assert x4[0] == 0.2 and x4[-1] == 1.0


def test_grid_lines_join_the_segments_and_uniform_is_none():
    assert grid_lines(1.0, 10) is None
    assert grid_lines(1.0, 10, None, None, [1.0]) is None
    xs = grid_lines(1.0, 10, [0.3], [4, 6], [0.5, 1.0])
    assert len(xs) == 11 and xs[0] == 0.0 and xs[-1] == 1.0 and xs[4] == 0.3
    assert np.allclose(np.diff(xs)[4:], 0.7 / 6)          # the uniform second segment


def test_refining_the_counts_keeps_their_shares():
    assert refine_cells([4, 6], 10, 20) == [8, 12]
    assert refine_cells(None, 10, 20) is None
    assert sum(refine_cells([3, 7], 10, 15)) == 15


# ---------------------------------------------------------------------- case keys
GRADED = ["mesh.nz=10", "mesh.z_breaks=[0.01]", "mesh.z_cells=[4,6]",
          "mesh.z_ratios=[1.0,3.0]"]


def test_a_graded_case_loads_and_makes_its_lines():
    case = load_case(LAYER, GRADED)
    xs, zs = mesh_lines(case)
    assert xs is None and len(zs) == 11 and zs[4] == pytest.approx(0.01)


BAD = [
    (["mesh.z_cells=[4,5]"], "mesh.z_cells = [4, 5]: must sum to mesh.nz = 10"),
    (["mesh.z_cells=[10]"], "mesh.z_cells = [10]: must have 2 entries, one per segment"),
    (["mesh.z_cells=[4.0,6]"], "mesh.z_cells = [4.0, 6]: must be a list of integers"),
    (["mesh.z_cells=[0,10]"], "mesh.z_cells = [0, 10]: must be a list of integers > 0"),
    (["mesh.z_breaks=[0.5]"], "mesh.z_breaks = [0.5]: must be increasing and inside (0, "
                              "geometry.height"),
    (["mesh.z_breaks=[0.03,0.02]", "mesh.z_cells=[2,4,4]", "mesh.z_ratios=[1,1,1]"],
     "mesh.z_breaks = [0.03, 0.02]: must be increasing"),
    (["mesh.z_ratios=[1.0]"], "mesh.z_ratios = [1.0]: must have 2 entries, one per segment"),
    (["mesh.z_ratios=[0,1]"], "mesh.z_ratios = [0.0, 1.0]: must be a list of numbers in"),
    (["mesh.z_ratios=['a',1]"], "must be a list of numbers"),
    (["mesh.nz=12"], "mesh.z_cells = [4, 6]: must sum to mesh.nz = 12"),
]


@pytest.mark.parametrize("extra,message", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_grading_keys_name_the_key(extra, message):
    with pytest.raises(CaseError) as err:
        load_case(LAYER, GRADED + extra)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_breaks_need_cells():
    with pytest.raises(CaseError, match="missing required key mesh.x_cells"):
        load_case(LAYER, ["mesh.x_breaks=[0.02]"])


def test_a_single_ratio_grades_the_whole_axis():
    case = load_case(LAYER, ["mesh.x_ratios=[2.0]"])
    xs, _ = mesh_lines(case)
    assert len(xs) == case.mesh.nx + 1


def test_a_pair_without_graded_support_is_refused():
    with pytest.raises(CaseError, match="'taylor-hood-p2p1' does not support a graded mesh"):
        load_case(LAYER, GRADED + ["discretisation.scheme='taylor-hood-p2p1'"])


# ------------------------------------------------------------- the Q2–Q1 discretisation
def graded_disc(length=1.0, height=0.25, nx=7, nz=5, periodic=False):
    """Q2–Q1 on a grid graded both ways: x fine towards x = 0.3 from both sides (ratios 1/4
    and 3), z fine at the bed (ratio 5)."""
    from femchute.discretisation import TaylorHoodQ2Q1
    xs = grid_lines(length, nx, [0.3 * length], [3, nx - 3], [0.25, 3.0])
    zs = grid_lines(height, nz, None, None, [5.0])
    return TaylorHoodQ2Q1(length, height, nx, nz, periodic_x=periodic, xs=xs, zs=zs)


def _nu_eff(s):
    from femchute.rheology import effective_viscosity
    return effective_viscosity(s, 0.01, 0.04, 100.0)


#: the fast and the generic assembly order their sums of ~10² products differently: they
#: agree to ~10² ε of the largest entry (as tests/test_assembly.py and test_cut_pairs.py)
ROUND_OFF = 1e-12


@pytest.mark.parametrize("periodic", [False, True])
def test_fast_assembly_matches_generic_on_a_graded_grid(periodic):
    disc = graded_disc(periodic=periodic)
    assert disc.graded and disc.hx.max() / disc.hx.min() > 3
    rng = np.random.default_rng(1)
    x_adv, x_old = rng.normal(size=disc.n_dofs), rng.normal(size=disc.n_dofs)
    active = np.union1d(np.sort(rng.choice(disc.ncells, size=20, replace=False)), [0, 5, 10])
    g = (9.81 * np.sin(0.7), -9.81 * np.cos(0.7))

    def fr(xq, ub):
        return 0.4 * np.sign(ub) * (1 + xq), 0.1 * np.abs(ub)
    region = FluidRegion.whole(active)
    assert_assemblies_agree(disc.assemble(region, x_adv, x_old, 1e-3, g, _nu_eff, fr),
                            disc.assemble_generic(region, x_adv, x_old, 1e-3, g, _nu_eff, fr),
                            ROUND_OFF)


def test_fast_cut_assembly_matches_generic_on_a_graded_grid():
    """A rough surface over the graded grid: full, cut (flat, sloped, peaked) and thin cells,
    the ghost penalty across faces between cells of different sizes."""
    from femchute.cutcell import fluid_region
    disc = graded_disc(0.6, 0.2, 6, 4)
    rng = np.random.default_rng(1)
    h = rng.uniform(0.02, 0.17, disc.nx)
    h[-1] = 0.004
    region = fluid_region(h, disc.nx, disc.nz, disc.dx, disc.dz, 0.01,
                          lines=(disc.x_lines, disc.z_lines))
    assert 0 < len(region.cut.cells) < len(region.cells)
    x_adv, x_old = rng.normal(size=disc.n_dofs), rng.normal(size=disc.n_dofs)
    args = (x_adv, x_old, 0.01, (3.0, -9.0), lambda D: 0.01 + 0.02 / (D + 0.1),
            lambda xq, ub: 0.4 * np.tanh(ub) + xq)
    assert_assemblies_agree(disc.assemble(region, *args), disc.assemble_generic(region, *args),
                            ROUND_OFF)


def test_points_are_located_and_evaluated_on_the_graded_lattice():
    """The structured point location (a search per axis) reproduces a Q2 field exactly: the
    interpolant of a biquadratic velocity and a bilinear pressure evaluate to themselves,
    with the gradient, at random points (to round-off)."""
    disc = graded_disc()
    x = disc.interpolate(lambda x, z: (x * x * z + z * z, x * z * z - x),
                         lambda x, z: 1 + x * z)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(0, 1.0, 200), rng.uniform(0, 0.25, 200)])
    X, Z = pts.T
    np.testing.assert_allclose(disc.velocity_at(x, pts),
                               np.column_stack([X * X * Z + Z * Z, X * Z * Z - X]),
                               atol=1e-14)
    G = disc.gradient_at(x, pts)
    np.testing.assert_allclose(G[:, 0, 0], 2 * X * Z, atol=1e-12)
    np.testing.assert_allclose(G[:, 0, 1], X * X + 2 * Z, atol=1e-12)
    np.testing.assert_allclose(G[:, 1, 0], Z * Z - 1, atol=1e-12)
    np.testing.assert_allclose(disc.pressure_at(x, pts), 1 + X * Z, atol=1e-14)
    cells = disc.cells_containing(pts)
    i, j = cells // disc.nz, cells % disc.nz
    assert np.all((disc.x_lines[i] <= X) & (X <= disc.x_lines[i + 1]))
    assert np.all((disc.z_lines[j] <= Z) & (Z <= disc.z_lines[j + 1]))


# -------------------------------------------------- overlay grid, markers and the surface
def _graded_grid():
    from femchute.markers import OverlayGrid
    xs = grid_lines(1.0, 8, [0.3], [3, 5], [0.25, 3.0])
    zs = grid_lines(0.25, 5, None, None, [5.0])
    return OverlayGrid(1.0, 0.25, 8, 5, xs=xs, zs=zs)


def test_the_line_index_is_the_search_of_the_grid_lines():
    """grading.LineIndex answers what np.searchsorted(lines, x, side="right") - 1 does, for
    every x (random, on the lines, one ulp either side of them, beyond the ends, ±inf),
    exactly: it is a table lookup plus one comparison each way, no arithmetic on x but the
    bucket's.  NaN is the last cell (searchsorted: one past it; callers clip or mask NaN)."""
    from femchute.grading import LineIndex
    rng = np.random.default_rng(7)
    for lines in (grid_lines(1.0, 50, [0.3], [20, 30], [6.0, 1.0]),
                  grid_lines(0.4, 12, [0.1, 0.15], [5, 3, 4], [3.0, 0.333, 2.0]),
                  np.linspace(0.0, 3.0, 7), np.array([0.0, 1e-3, 1.0])):
        x = np.concatenate([rng.uniform(lines[0] - 0.2, lines[-1] + 0.2, 20000), lines,
                            np.nextafter(lines, -np.inf), np.nextafter(lines, np.inf),
                            [np.inf, -np.inf, 1e300, -1e300]])
        np.testing.assert_array_equal(LineIndex(lines).cells(x),
                                      np.searchsorted(lines, x, side="right") - 1)
        assert LineIndex(lines).cells(np.array([np.nan]))[0] == len(lines) - 2
    with pytest.raises(ValueError, match="increasing"):
        LineIndex([0.0, 0.5, 0.5, 1.0])


def test_overlay_grid_locates_by_a_search_per_axis():
    g = _graded_grid()
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-0.1, 1.1, 500), rng.uniform(-0.1, 0.3, 500)])
    i, j = g.locate(pts)
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < 1.0) & (pts[:, 1] >= 0) & (pts[:, 1] < 0.25)
    ok = ((g.x_lines[i] <= pts[:, 0]) & (pts[:, 0] < g.x_lines[i + 1])
          & (g.z_lines[j] <= pts[:, 1]) & (pts[:, 1] < g.z_lines[j + 1]))
    assert np.all(ok[inside]) and i.min() == 0 and i.max() == 7 and j.max() == 4
    assert np.allclose(g.column_centres(), 0.5 * (g.x_lines[1:] + g.x_lines[:-1]))


def test_seeded_markers_give_every_column_the_layer_depth():
    """k x k or more markers per cell, all of one area; the footprint kernel and the count
    give a seeded layer its depth in every column (mass-consistent: Σ h Δx = volume)."""
    from femchute.markers import MarkerSet
    g = _graded_grid()
    m = MarkerSet.seed(g, 3, lambda x, z: z < 0.1)
    counts = m.cell_counts(g).reshape(g.nx, g.nz)
    assert counts[:, 0].min() >= 9
    for h in (m.kernel_depth(g), m.kernel_depth(g, periodic=True), m.column_depth(g)):
        assert np.sum(h * g.widths) == pytest.approx(m.volume, rel=1e-13)
    # depth 0.1 is not a multiple of the lattice's vertical spacing: compare with its rows
    d = m.volume / g.length
    np.testing.assert_allclose(m.kernel_depth(g), d, rtol=1e-12)
    m.positions[:, 0] = np.mod(m.positions[:, 0] + 0.123, 1.0)     # the layer moved
    np.testing.assert_allclose(m.kernel_depth(g, periodic=True), d, rtol=1e-12)


def test_a_marker_crossing_a_grading_change_keeps_rk2_accuracy():
    """A Q2 velocity u = 0.2 + x², w = 0.05 (1 + z) (represented exactly on the graded grid)
    carries a marker from x = 0.05 across x = 0.3, where the grading turns (cells 0.059 m
    wide on its left, 0.086 m on its right, 0.148 m at x = 0), to x = 0.406: the position
    equals that of the same midpoint rule in the exact field to round-off (location and
    evaluation on the graded lattice add nothing), and its error against the exact path
    x(t) = √0.2 tan(√0.2 t + atan(x₀/√0.2)), z(t) = (1 + z₀) e^{0.05 t} − 1 falls as Δt²:
    measured orders 1.94, 1.97, 1.99 for Δt halved from T/10 to T/80.  The observed order of
    a second-order error approaches 2 with an O(Δt) correction (here halving each time): the
    order of the two smallest steps must lie within 0.1 of 2, seven times its measured
    deficit and a tenth of what a first-order (lost) step would show."""
    from femchute.discretisation import TaylorHoodQ2Q1
    from femchute.markers import MarkerSet
    g = _graded_grid()
    disc = TaylorHoodQ2Q1(1.0, 0.25, 8, 5, xs=g.x_lines, zs=g.z_lines)
    xv = disc.interpolate(lambda x, z: (0.2 + x * x, 0.05 * (1 + z)))

    def exact_field(p):
        return np.column_stack([0.2 + p[:, 0] ** 2, 0.05 * (1 + p[:, 1])])
    T, x0, z0 = 1.4, 0.05, 0.01
    c = np.sqrt(0.2)
    exact = np.array([c * np.tan(c * T + np.arctan(x0 / c)), (1 + z0) * np.exp(0.05 * T) - 1])
    assert x0 < 0.3 < exact[0] < 1.0
    errors = []
    for n in (10, 20, 40, 80):
        m = MarkerSet([[x0, z0]], 1.0)
        ref = MarkerSet([[x0, z0]], 1.0)
        for _ in range(n):
            m.advect(lambda p: disc.velocity_at(xv, p), T / n, grid=g)
            ref.advect(exact_field, T / n)
        assert np.max(np.abs(m.positions - ref.positions)) < 1e-13
        errors.append(np.max(np.abs(m.positions[0] - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert abs(orders[-1] - 2.0) < 0.1, (errors, orders)


def _graded_grid_times(k):
    """:func:`_graded_grid` with every segment's cell count times k (the same grading)."""
    from femchute.markers import OverlayGrid
    xs = grid_lines(1.0, 8 * k, [0.3], [3 * k, 5 * k], [0.25, 3.0])
    zs = grid_lines(0.25, 5 * k, None, None, [5.0])
    return OverlayGrid(1.0, 0.25, 8 * k, 5 * k, xs=xs, zs=zs)


def test_substeps_keep_each_marker_within_its_own_cells_courant_bound():
    """A constant velocity U across a graded grid, one step of dt = 0.5 s (U dt = 24 times
    the finest column): every substep h has h U/Δx_i <= cfl in the column the marker is in at
    its start (h from the midpoint stage, x* − x = h/2 U), and the end position is x + U dt to
    round-off (the midpoint rule is exact for a constant field, so the substeps must add up to
    dt exactly, up to the sum's rounding)."""
    from femchute.markers import MarkerSet
    g, U, dt, cfl = _graded_grid_times(4), np.array([0.6, 0.0]), 0.5, 0.8
    start = np.column_stack([np.linspace(0.005, 0.6, 40), np.full(40, 0.1)])
    calls = []

    def field(p):
        calls.append(np.array(p, copy=True))
        return np.tile(U, (len(p), 1))
    m = MarkerSet(start, 1e-4)
    substeps = m.advect_in_substeps(field, dt, g, cfl)
    np.testing.assert_allclose(m.positions, start + U * dt, rtol=0, atol=1e-14)
    assert U[0] * dt > 20 * g.widths.min()
    ratios = []
    # calls: k1 at the start, then per substep the midpoints, then k1 of those still moving
    for p, xm in zip(calls[0::2], calls[1::2]):
        h = 2 * (xm[:, 0] - p[:, 0]) / U[0]
        i, _ = g.locate(p)
        ratios.append(h * U[0] / g.widths[i])
    assert len(ratios) == substeps > 1
    assert max(r.max() for r in ratios) <= cfl * (1 + 1e-12)


def test_substeps_keep_the_rk2_order_in_the_cell_size():
    """The field of the test above, one step of T = 1.4 s in substeps at cfl = 0.5: the
    substeps follow the cells, so the error against the exact path falls as the square of
    the cell size when the same grading is refined (k = 1, 2, 4: measured orders 1.82, 1.94;
    1.99 at k = 8): the order of the finer pair within 0.15 of 2 (an O(h) correction as in the
    test above, about halving per level; a first-order integrator would give 1)."""
    from femchute.markers import MarkerSet

    def exact_field(p):
        return np.column_stack([0.2 + p[:, 0] ** 2, 0.05 * (1 + p[:, 1])])
    T, x0, z0 = 1.4, 0.05, 0.01
    c = np.sqrt(0.2)
    exact = np.array([c * np.tan(c * T + np.arctan(x0 / c)), (1 + z0) * np.exp(0.05 * T) - 1])
    errors = []
    for k in (1, 2, 4):
        m = MarkerSet([[x0, z0]], 1.0)
        m.advect_in_substeps(exact_field, T, _graded_grid_times(k), 0.5)
        errors.append(np.max(np.abs(m.positions[0] - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert abs(orders[-1] - 2.0) < 0.15, (errors, orders)


CASES = ROOT / "cases" / "release"
G = 9.81
#: x graded towards x = 0.07 from both sides, z towards the bed; the release depths are not
#: whole numbers of cells on either grid
POOL_GRADING = ["mesh.x_breaks=[0.07]", "mesh.x_cells=[4,6]", "mesh.x_ratios=[0.4,2.0]",
                "mesh.z_ratios=[3.0]"]
LAYER_GRADING = ["mesh.x_ratios=[2.0]", "mesh.z_ratios=[3.0]"]


def _build(name, overrides):
    from femchute.simulation import build
    return build(load_case(CASES / f"{name}.toml", overrides))


def _bed_pressure(sim):
    xs = sim.grid.column_centres()
    return sim.disc.pressure_at(sim.x, np.column_stack([xs, np.zeros_like(xs)]))


# The three release layers are exact in the discrete space on any grid: a flat surface at the
# markers' depth (the footprint kernel gives it in every column), cut rows integrated exactly
# (flat cut: polynomial rule), the hydrostatic pressure and the film's quadratic velocity
# lie in Q1 and Q2.  What is left is round-off (measured 1e-15 to 1e-11) and, for the film,
# the e^-32 transient of the uniform-grid test: the bounds are those of tests/test_cut_pairs.py.
def test_still_pool_stays_at_rest_with_its_bed_pressure_on_a_graded_mesh():
    sim = _build("still-pool", POOL_GRADING)
    run_simulation(sim)
    assert sim.steps >= 100 and sim.grid.graded
    np.testing.assert_allclose(sim.column_depth(), 0.0437, rtol=1e-12)
    assert np.max(np.abs(sim.x[:sim.disc.n_velocity])) < 1e-8
    assert np.max(np.abs(_bed_pressure(sim) / (G * 0.0437) - 1)) < 1e-10


def test_nusselt_film_has_its_surface_velocity_on_a_graded_mesh():
    import math
    sim = _build("nusselt-film", LAYER_GRADING)
    run_simulation(sim)
    h = 0.00874
    exact = G * math.sin(math.radians(10.0)) * h**2 / (2 * 0.01)
    xs = sim.grid.column_centres()
    u = sim.disc.velocity_at(sim.x, np.column_stack([xs, sim.column_depth()]))[:, 0]
    assert np.max(np.abs(u / exact - 1)) < 1e-6


def test_coulomb_layer_slides_with_the_exact_acceleration_on_a_graded_mesh():
    """Mean acceleration g (sin ζ − tan δ cos ζ) and p_bed = g cos ζ h (bounds 5e-3 as on the
    uniform grid; measured 5e-13 and 5e-14)."""
    import math
    sim = _build("coulomb-slide", LAYER_GRADING)
    loop = simulation_loop(sim)
    zeta, delta, h = math.radians(45.0), math.radians(25.0), 0.00874
    ts, um = [0.0], [1.0]
    while sim.t < 0.05 - 1e-12:
        loop.time_step(loop.aligned_dt(sim.stable_dt()))
        ts.append(sim.t)
        um.append(sim.diagnostics.profiles(sim.x, np.array([0.02]), np.array([h]))["u_mean"][0])
    a = np.polyfit(ts[1:], um[1:], 1)[0]
    assert a == pytest.approx(G * (math.sin(zeta) - math.tan(delta) * math.cos(zeta)),
                              rel=5e-3)
    np.testing.assert_allclose(_bed_pressure(sim), G * math.cos(zeta) * h, rtol=5e-3)


# ------------------------------------------------- commands: converge, check, the FD reference
CHUTE = ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"
CHUTE_GRADING = ["mesh.x_breaks=[0.2]", "mesh.x_cells=[20,30]", "mesh.x_ratios=[0.3,3.0]",
                 "mesh.z_breaks=[0.15]", "mesh.z_cells=[9,3]", "mesh.z_ratios=[3.0,1.0]"]


def test_converge_levels_refine_the_same_grading():
    from femchute.convergence import level_meshes, level_overrides
    base = load_case(CHUTE, CHUTE_GRADING)
    (nx1, nz1), (nx2, nz2) = level_meshes(base.mesh.nx, base.mesh.nz, 3, 2.0)[1:]
    assert level_overrides(base, nx1, nz1) == ["mesh.nx=100", "mesh.nz=24",
                                               "mesh.x_cells=[40,60]", "mesh.z_cells=[18,6]"]
    fine = load_case(CHUTE, CHUTE_GRADING + level_overrides(base, nx2, nz2))
    xs0, zs0 = mesh_lines(base)
    xs2, zs2 = mesh_lines(fine)
    # ratio 4 in the counts: every line of the coarse level is a line of the fine one
    np.testing.assert_allclose(xs2[::4], xs0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(zs2[::4], zs0, rtol=0, atol=1e-15)


def test_check_estimates_the_step_of_the_mean_or_the_smallest_column():
    """With marker substeps (the default) a graded mesh takes the uniform mesh's step
    cfl L/(nx U); without, the smallest column's cfl min Δx_i / U (U = 0.9 m/s, the inflow)."""
    from femchute.estimate import estimate
    uniform, graded = load_case(CHUTE), load_case(CHUTE, CHUTE_GRADING)
    smallest = load_case(CHUTE, CHUTE_GRADING + ["time.marker_substeps=false"])
    xs, _ = mesh_lines(graded)
    assert graded.time.cfl * np.diff(xs).min() / 0.9 < graded.time.dt_max
    assert estimate(smallest).dt == pytest.approx(graded.time.cfl * np.diff(xs).min() / 0.9)
    assert estimate(smallest).steps > estimate(uniform).steps
    assert estimate(graded).dt == estimate(uniform).dt


def test_the_fd_reference_refuses_a_graded_mesh():
    from verification.solver import check_supported
    with pytest.raises(CaseError, match="the FD reference runs on a uniform staggered grid") as e:
        check_supported(load_case(CHUTE, CHUTE_GRADING))
    assert "\n" not in str(e.value)


def test_a_graded_chute_runs_and_writes_its_columns(tmp_path):
    """A short graded chute through the command line: outputs on the non-uniform columns
    (profiles' x the column centres, the fields' vertices the grid lines), the mass balance
    closed within the injector's bound."""
    import json
    import subprocess
    import sys
    from femchute.rundir import read_csv
    out = tmp_path / "run"
    args = [sys.executable, "-m", "femchute.cli", "run", str(CHUTE), "--out", str(out),
            "--set", "time.end=0.1", "--set", "output.every=0.05"]
    for item in CHUTE_GRADING:
        args += ["--set", item]
    subprocess.run(args, check=True, capture_output=True)
    xs, _ = mesh_lines(load_case(CHUTE, CHUTE_GRADING))
    prof = read_csv(out / "profiles.csv")
    last = prof["t"] == prof["t"].max()
    np.testing.assert_allclose(prof["x"][last], 0.5 * (xs[1:] + xs[:-1]), rtol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "finished"
    mb = summary["mass_balance"]
    assert abs(mb["error"]) <= mb["bound_injection"]


def test_converge_runs_the_levels_of_a_graded_case(tmp_path):
    """`femchute converge` on a graded case runs every level with its refined segment counts
    (the check that a finished level may be reused builds each level's case with them too:
    with nx and nz alone the segment counts no longer summed to them, and the study
    stopped before its second level), and reuses them on a second call."""
    from femchute.cli import main
    args = ["converge", str(ROOT / "cases" / "paper" / "no-slip-graded-coarse.toml"),
            "--levels", "2", "--ratio", "1.5", "--set", "time.end=0.004",
            "--out", str(tmp_path / "conv")]
    assert main(args) == 0
    fine = load_case(tmp_path / "conv" / "level-1" / "case.toml")
    assert (fine.mesh.nx, fine.mesh.nz) == (75, 18)
    assert sum(fine.mesh.x_cells) == 75 and sum(fine.mesh.z_cells) == 18
    assert main(args) == 0


def test_the_channel_mean_weights_graded_columns_by_their_widths():
    """𝓗 = (1/L) Σ h_i w_i on graded columns: a uniform layer has its own depth, and a
    layer filling only the first half (of unequal columns) has half of it."""
    from femchute.sweep import _profile_scalars
    edges = np.array([0.0, 0.05, 0.15, 0.3, 0.5, 0.75, 1.0])
    x = 0.5 * (edges[1:] + edges[:-1])
    ones = np.ones_like(x)
    p = {"x": x, "h": 0.1 * ones, "gamma_mean": ones, "u_mean": ones, "u_surf": ones,
         "u_base": ones}
    assert _profile_scalars(p, 1.0)["h_channel_mean"] == pytest.approx(0.1, rel=1e-14)
    p["h"] = np.where(x < 0.5, 0.1, 0.0)
    assert _profile_scalars(p, 1.0)["h_channel_mean"] == pytest.approx(0.05, rel=1e-14)


def test_vector_glyphs_are_spread_evenly_over_graded_columns():
    """femchute.plots.glyph_lines: on equal spacing the old rule (every step-th line from
    step // 2, or from 0); on 50 lines graded 6:1 over the first 0.3 (20 cells there) and
    uniform beyond, one line in five picks the lines nearest to 0.05, 0.15, ..., 0.95: three
    in the fine third, not the four of every fifth line (which puts the arrows twice as close
    there), and every gap between picked lines within one coarse cell (0.023) of the target
    spacing 0.1, since each pick lies within half a cell of its target."""
    from femchute.plots import glyph_lines
    uniform = np.linspace(0.0, 1.0, 51)
    np.testing.assert_array_equal(glyph_lines(uniform, 5), np.arange(51) % 5 == 2)
    np.testing.assert_array_equal(glyph_lines(uniform, 2, offset=0), np.arange(51) % 2 == 0)
    graded = grid_lines(1.0, 50, [0.3], [20, 30], [6.0, 1.0])
    picked = graded[glyph_lines(graded, 5)]
    assert len(picked) == 10 and np.count_nonzero(picked < 0.3) == 3
    coarse = np.diff(graded).max()
    assert np.all(np.abs(np.diff(picked) - 0.1) <= coarse + 1e-12)
