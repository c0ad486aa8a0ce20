"""Marker-tracked exact cases (kind = "release") with depths that are not whole numbers of
cells, and the cut-cell quadrature behind them (docs/theory-surface.md, "Cut cells";
docs/verification.md, ladder 7).

The surface is the markers' height function; partly filled cells are integrated over their
fluid part.  Each exact solution below is a polynomial the Q2–Q1 space holds (u = 0 with a
linear pressure; a quadratic film profile; a plug sliding with a linear pressure), the
cut-cell rule integrates these integrands exactly for a flat surface, and the ghost penalty
vanishes on them, so the discrete solution is the exact one up to round-off and the
transient that is left at the end time.  The tolerances are the cut cells' acceptance bounds
(0.5 % on the bed pressure, 1 % on the surface velocity) and are met with orders of
magnitude to spare; the whole-cell staircase, run alongside, misses them by the O(Δz/depth)
the cut cells remove.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import load_case
from femchute.cutcell import CutQuadrature, FluidRegion, _cut_rule, fluid_region
from femchute.discretisation import TaylorHoodQ2Q1
from femchute.simulation import build

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases" / "release"
G = 9.81


def _run(name, *overrides):
    sim = build(load_case(CASES / f"{name}.toml", list(overrides)))
    run_simulation(sim)
    return sim


def _bed_pressure(sim):
    xs = sim.grid.column_centres()
    return sim.disc.pressure_at(sim.x, np.column_stack([xs, np.zeros_like(xs)]))


@pytest.mark.parametrize("mesh", [("10", "8"), ("20", "16")])
def test_still_pool_stays_at_rest_with_the_bed_pressure_of_its_true_depth(mesh):
    """depth 0.0437 m: depth/dz = 4.37 and 8.74.  |u| < 1e-8 m/s after 100 steps and
    p_bed = g depth within 0.5 % in every column (whole cells would give up to dz/depth)."""
    nx, nz = mesh
    sim = _run("still-pool", f"mesh.nx={nx}", f"mesh.nz={nz}")
    assert sim.steps >= 100
    assert np.max(np.abs(sim.x[:sim.disc.n_velocity])) < 1e-8
    p = _bed_pressure(sim)
    np.testing.assert_allclose(p, G * 0.0437, rtol=5e-3)
    assert np.max(np.abs(p / (G * 0.0437) - 1)) < 1e-10       # in fact round-off
    assert sim.mass_balance()["error"] == 0.0


def test_still_pool_on_whole_cells_sees_the_staircase_depth():
    """The same pool with the paper's whole-cell surface: the bed pressure is g times the
    height of the fluid cells, 0.05 m instead of 0.0437 m (+14 %)."""
    sim = _run("still-pool", "discretisation.surface='whole-cell'")
    np.testing.assert_allclose(_bed_pressure(sim), G * 0.05, rtol=1e-6)


def _surface_velocity(sim):
    xs = sim.grid.column_centres()
    h = sim.column_depth()
    return sim.disc.velocity_at(sim.x, np.column_stack([xs, h]))[:, 0]


@pytest.mark.parametrize("nz", [10, 20])
def test_nusselt_film_reaches_the_surface_velocity_of_its_true_depth(nz):
    """u_surf = g sin ζ h²/(2ν) within 1 % with about four (and nine) cells through the
    depth; the transient left at t = 0.1 s (13 relaxation times h²/ν) is e^-32 of it."""
    sim = _run("nusselt-film", f"mesh.nz={nz}")
    h = 0.00874
    exact = G * math.sin(math.radians(10.0)) * h**2 / (2 * 0.01)
    np.testing.assert_allclose(sim.column_depth(), h, rtol=1e-12)
    np.testing.assert_allclose(_surface_velocity(sim), exact, rtol=1e-2)
    assert np.max(np.abs(_surface_velocity(sim) / exact - 1)) < 1e-6


def test_nusselt_film_on_whole_cells_is_too_fast_by_the_staircase():
    """Whole cells: the film is 5 cells = 0.01 m deep, u_surf (0.01/0.00874)² = 1.31 times
    the exact value (+31 %: the staircase error the cut cells remove)."""
    sim = _run("nusselt-film", "discretisation.surface='whole-cell'")
    exact = G * math.sin(math.radians(10.0)) * 0.00874**2 / (2 * 0.01)
    ratio = np.max(sim.disc.velocity_at(sim.x, np.array([[0.02, 0.01]]))[:, 0]) / exact
    assert ratio == pytest.approx((0.01 / 0.00874) ** 2, rel=1e-3)


def test_coulomb_layer_slides_with_the_exact_acceleration_and_bed_pressure():
    """While it slides: mean acceleration g (sin ζ − tan δ cos ζ) and p_bed = g cos ζ h,
    both within 0.5 % (measured: round-off)."""
    sim = build(load_case(CASES / "coulomb-slide.toml"))
    loop = simulation_loop(sim)
    zeta, delta, h = math.radians(45.0), math.radians(25.0), 0.00874
    ts, um = [0.0], [1.0]
    xm, hm = np.array([0.02]), np.array([h])
    while sim.t < 0.05 - 1e-12:
        loop.time_step(loop.aligned_dt(sim.stable_dt()))
        ts.append(sim.t)
        um.append(sim.diagnostics.profiles(sim.x, xm, hm)["u_mean"][0])
    a = np.polyfit(ts[1:], um[1:], 1)[0]
    exact = G * (math.sin(zeta) - math.tan(delta) * math.cos(zeta))
    assert a == pytest.approx(exact, rel=5e-3)
    np.testing.assert_allclose(_bed_pressure(sim), G * math.cos(zeta) * h, rtol=5e-3)


# ----------------------------------------------------------------------- the quadrature
def test_cut_rule_integrates_the_fluid_area_exactly():
    """Σ w over full and cut cells is ∫ η dx = Σ h_i Δx (the marker volume) for a rough
    surface, and a flat, a sloped and a peaked cut cell have their exact areas."""
    nx, nz, dx, dz = 4, 5, 0.25, 0.1
    h = np.array([0.237, 0.3, 0.151, 0.42])
    reg = fluid_region(h, nx, nz, dx, dz, 0.0)
    n_full = len(np.setdiff1d(reg.cells, reg.cut.cells))
    assert n_full * dx * dz + reg.cut.w.sum() == pytest.approx(h.sum() * dx, rel=1e-14)
    _, _, w, _, bw = _cut_rule(np.array([[1.0, 1.0, 1.0], [0.5, 0.5, 0.5],
                                         [0.2, 0.8, 0.3], [-0.5, 0.5, 1.5]]), dx, dz)
    # last: τ = -0.5, 0.5, 1.5: areas 1/16 (left half, wet beyond its middle) + 7/16
    np.testing.assert_allclose(w.sum(1) / (dx * dz), [1.0, 0.5, 0.525, 1 / 16 + 7 / 16],
                               rtol=1e-13)
    np.testing.assert_allclose(bw.sum(1) / dx, [1.0, 1.0, 1.0, 0.75], rtol=1e-13)


def test_cut_assembly_of_a_full_cell_equals_the_reference_and_the_penalty_spares_polynomials():
    """A 'cut' cell whose surface lies above it gives the whole-cell matrices (Newtonian,
    constant advection: polynomial integrands, exact in both rules), and the ghost penalty
    is zero on a global quadratic velocity."""
    d = TaylorHoodQ2Q1(1.0, 0.5, 4, 3)
    rng = np.random.default_rng(0)
    x_old = rng.standard_normal(d.n_dofs)
    xa = np.zeros(d.n_dofs)
    xa[:d.n_velocity:2], xa[1:d.n_velocity:2] = 0.7, -0.3

    def visc(D):
        return 0.01 + 0 * D

    def fric(xq, ub):
        return 0.4 + 0.1 * xq
    cells = np.arange(d.ncells)
    A = d.assemble(cells, xa, x_old, 1e-3, (6.9, -6.9), visc, fric)
    cc = np.array([0, 4, 6])
    s, t, w, bs, bw = _cut_rule(np.full((3, 3), 1.5), d.dx, d.dz)
    bed = cc % d.nz == 0
    cut = CutQuadrature(cc, s, t, w, w.sum(1) / (d.dx * d.dz), cc[bed], bs[bed], bw[bed])
    B = d.assemble(FluidRegion(cells, cut), xa, x_old, 1e-3, (6.9, -6.9), visc, fric)
    poly = d.interpolate(velocity=lambda X, Z: (0.3 + X * Z + Z**2, X**2 - 0.5 * Z))
    assert np.abs((B.base - A.base) @ poly).max() < 1e-12 * abs(A.base).max()
    assert np.abs(B.rhs - A.rhs).max() < 1e-13 * np.abs(A.rhs).max()
    assert abs(B.friction - A.friction).max() < 1e-14
    assert abs(B.normal_force - A.normal_force).max() < 1e-14


@pytest.mark.parametrize("nz", [12, 18, 27])
def test_l2_inlet_trace_carries_the_exact_inflow_flux(nz):
    """inflow.trace = 'l2': ∫ u_h dz over the inlet = ∫ u_in dz = ū h_in on every mesh (the
    nodal trace misses it by up to 0.16 % here, a different amount on each mesh)."""
    from femchute.markers import inflow_profile
    from femchute.surface import l2_trace
    u_in = inflow_profile("exponential", 0.9, 0.15, 1000.0, 45.9)
    dz = 0.25 / nz
    c = l2_trace(u_in, 0.15, nz, dz)
    flux = sum(dz / 6 * (c[2 * j] + 4 * c[2 * j + 1] + c[2 * j + 2]) for j in range(nz))
    assert flux == pytest.approx(0.9 * 0.15, rel=1e-12)
    case = load_case(ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml",
                     [f"mesh.nz={nz}", "inflow.trace='l2'"])
    sim = build(case)
    inlet = sim.surface.inlet_conditions(sim.disc)
    loc = sim.disc.velocity_dof_locations()[:, inlet[0]]
    u = inlet[1][inlet[0] % 2 == 0]
    z = loc[1][inlet[0] % 2 == 0]
    np.testing.assert_allclose(u[np.argsort(z)], c, rtol=1e-12, atol=1e-14)


@pytest.fixture(scope="module")
def coarse_collapse(tmp_path_factory):
    from femchute.rundir import read_run
    sim = build(load_case(CASES / "column-collapse.toml"))
    out = tmp_path_factory.mktemp("collapse") / "run"
    run_simulation(sim, out)
    return sim, read_run(out).profiles


def _collapse_front(p, t):
    sel = p["t"] == t
    return p["x"][sel][p["h"][sel] > 1e-3].max()


def test_column_collapse_spreads_and_keeps_its_mass(coarse_collapse):
    """The coarse a = 2 collapse (cases/release/column-collapse.toml): the column spreads
    (the front moves from L0 = 0.05 m past 3 L0) and the markers keep the released area
    exactly (no outflow: the deposit ends far from x = L)."""
    sim, p = coarse_collapse
    assert _collapse_front(p, np.unique(p["t"])[-1]) > 3 * 0.05
    mb = sim.mass_balance()
    assert mb["outflow"] == 0.0 and mb["error"] == pytest.approx(0.0, abs=1e-15)
    assert sim.summary("finished", "", 0.0)["x_front"] > 3 * 0.05


@pytest.mark.xfail(strict=True, reason=(
    "known defect, not yet fixed: with the markers redistributed over the material every 10 "
    "moves (femchute/redistribution.py) the coarse collapse's no-slip front is still moving "
    "one column (0.195 -> 0.205 m) between t = 0.4 and 0.5 s and the surface creeps at 1.0-"
    "1.3 cm/s (1.0-1.3 % of sqrt(g H0)) to t = 0.8 s; without the redistribution it rests "
    "by 0.45 s at 0.5-0.7 cm/s.  The creep is the same redistributing every 40 moves, "
    "restacking only (no remap in x) or with a Navier contact line (l_s = 2 d): it is the "
    "shorter, steeper deposit (front 0.205 against 0.225 m) creeping under the regularised "
    "mu(I), not a disturbance of each application"))
def test_column_collapse_comes_to_rest(coarse_collapse):
    """Over the last 0.1 s the front moves less than 1 % of L0 and the surface speed falls
    below 1 % of √(g H0) = 0.99 m/s (the regularised μ(I) creeps below that)."""
    _, p = coarse_collapse
    times = np.unique(p["t"])
    assert abs(_collapse_front(p, times[-1]) - _collapse_front(p, times[-3])) < 0.01 * 0.05
    last = p["t"] == times[-1]
    assert np.nanmax(np.abs(p["u_surf"][last])) < 0.01 * math.sqrt(G * 0.1)


def test_release_timeseries_and_summary_carry_the_front_and_the_largest_depth(tmp_path):
    """kind = 'release' adds x_front and h_max to timeseries.csv and summary.json."""
    from femchute.rundir import read_run
    sim = build(load_case(CASES / "still-pool.toml", ["time.end=0.01"]))
    run_simulation(sim, tmp_path / "run")
    run = read_run(tmp_path / "run")
    ts = run.timeseries
    assert np.all(ts["h_max"] == pytest.approx(0.0437, rel=1e-12))
    assert np.all(ts["x_front"] > 0.19) and np.all(ts["x_front"] < 0.2)
    assert run.summary["h_max"] == pytest.approx(0.0437, rel=1e-12)
