"""Verification ladder 3: the free-surface chute (docs/theory-surface.md, docs/verification.md).

* a horizontal pool at rest in a closed box stays at rest with hydrostatic pressure;
* the mass balance of a coarse chute run closes;
* in quasi-steady state h·ū equals the inflow flux along the channel (coarse Coulomb case);
* the chute's output files carry the documented columns.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import load_case
from femchute.rundir import read_csv
from femchute.markers import Injector, MarkerSet
from femchute.simulation import build
from test_run_outputs import check_run_directory

ROOT = Path(__file__).resolve().parents[1]
COARSE = ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"
T = math.sqrt(1.0 / 9.81)


@pytest.mark.parametrize("surface", ["whole-cell", "cut-cell"])
def test_pool_at_rest_stays_at_rest_with_hydrostatic_pressure(surface):
    """ζ = 0, gate closed, a wall at x = L, material seeded to z < 0.047 m (14 marker rows of
    dz/3: the markers' surface stands at z_s = 0.04667 m, in the 5th row of cells).

    u = 0 with p = g (z_top − z) is the exact discrete solution (p is linear, in Q1, and
    balances gravity cell by cell), where z_top is the top of the fluid region: on whole
    cells the top of the fluid cells (the free-surface condition holds there, up to dz above
    the markers: the MAC method's first-order surface position); on cut cells the markers'
    surface z_s itself.  A cut-cell surface stands at least at the gate opening h_in at
    x = 0 (the silo fills it), so the gate is put at z_s there: a higher gate would be a
    real step in the surface, and drive a real flow.  So the spurious velocities are
    round-off: bound 1e-10 m/s (|g| Δt times the solver's relative accuracy 1e-8, times 100
    steps, with margin)."""
    k, dz = 3, 0.01
    z_s = 14 * dz / k
    h_in = z_s if surface == "cut-cell" else 0.05
    case = load_case(COARSE, ["geometry.inclination_deg=0.0", "basal.law='no-slip'",
                              "mesh.nx=20", "mesh.nz=10", "geometry.length=0.4",
                              "geometry.height=0.1", f"inflow.height={h_in!r}",
                              "output.stations=[0.2]", f"mesh.markers_per_cell={k}",
                              f"discretisation.surface='{surface}'"])
    sim = build(case)
    grid = sim.grid
    assert grid.dz == pytest.approx(dz)
    depth = 0.047                               # cuts the 5th row of cells (dz = 0.01)
    sim.surface.markers = MarkerSet.seed(grid, k, lambda x, z: z < depth)
    sim.surface.injector = Injector(grid, k, case.inflow.height, lambda z: 0.0 * z)
    sim.fixed_values = np.zeros_like(sim.fixed_values)            # gate closed
    sim.x[:] = 0.0
    wall = sim.disc.velocity_dofs_where(lambda x, z: np.isclose(x, case.geometry.length))
    sim.fixed = np.concatenate([sim.fixed, wall])
    sim.fixed_values = np.concatenate([sim.fixed_values, np.zeros(len(wall))])
    start = sim.markers.positions.copy()
    for _ in range(100):
        sim.advance(2e-3)
    n_vel = sim.disc.n_velocity
    assert np.max(np.abs(sim.x[:n_vel])) < 1e-10
    assert np.max(np.abs(sim.markers.positions - start)) < 1e-10
    z_top = math.ceil(depth / grid.dz) * grid.dz if surface == "whole-cell" else z_s
    z = np.linspace(0.0, z_top, 11)
    pts = np.column_stack([np.full_like(z, 0.2), z])
    np.testing.assert_allclose(sim.disc.pressure_at(sim.x, pts), 9.81 * (z_top - z),
                               atol=1e-9 * 9.81 * z_top)


@pytest.fixture(scope="module")
def long_coarse_run(tmp_path_factory):
    """The coarse Coulomb δ = 25° case to t̂ = 3.5 (quasi-steady everywhere: the front
    leaves the channel at t̂ ≈ 1.5, the outflow rate is within 1 % of the inflow after 3)."""
    out = tmp_path_factory.mktemp("chute") / "run"
    case = load_case(COARSE, [f"time.end={3.5 * T}"])
    sim = build(case)
    summary = run_simulation(sim, out)
    return case, sim, summary, out


def test_chute_outputs_carry_the_documented_columns(long_coarse_run):
    case, sim, summary, out = long_coarse_run
    check_run_directory(out)
    stations = read_csv(out / "stations.csv")
    assert set(np.round(np.unique(stations["x"]), 12)) == set(case.stations)


def test_mass_balance_closes(long_coarse_run):
    """inflow (exact ∫ flux dt) − outflow − in domain = the inflow not yet emitted as markers,
    which lies in [0, one marker area per inlet strip) by construction of the injector."""
    case, sim, summary, out = long_coarse_run
    mb = summary["mass_balance"]
    assert 0.0 <= mb["error"] < mb["bound_injection"]
    assert mb["escaped"] == 0.0
    assert mb["outflow"] > 0.5 * mb["inflow"]
    # the flow depth is mass-consistent: Σ h dx = the markers' volume plus the parcels at
    # the gate not yet emitted, i.e. the exact inflow minus the outflow
    pending = sim.surface.injector.pending_area()
    assert 0.0 <= pending < mb["bound_injection"]
    assert pending == pytest.approx(mb["error"], rel=1e-9, abs=1e-15)
    assert sim.column_depth().sum() * sim.grid.dx == pytest.approx(
        mb["in_domain"] + pending, rel=1e-12)
    assert sim.column_depth().sum() * sim.grid.dx == pytest.approx(
        mb["inflow"] - mb["outflow"], rel=1e-12)
    series = read_csv(out / "timeseries.csv")
    assert np.all(np.abs(series["mass_error"]) < mb["bound_injection"])


def test_quasi_steady_flux_equals_the_inflow_along_the_channel(long_coarse_run):
    """Time mean over t̂ ∈ (3, 3.5] of h ū at every column centre but the first (x = dx/2,
    where the depth kernel is clipped at the inlet and the depth falls steeply) within 5 % of
    U h_in = 0.135 m²/s.  Measured: within 1.8 %; the first column 11 % low."""
    case, sim, summary, out = long_coarse_run
    p = read_csv(out / "profiles.csv")
    times = np.unique(p["t"])
    late = times[times > 3.0 * T]
    assert len(late) >= 5
    flux = np.mean([(p["h"] * p["u_mean"])[p["t"] == t] for t in late], axis=0)
    q_in = case.inflow.mean_velocity * case.inflow.height
    ratio = flux[1:] / q_in
    print("h u_mean / q_in:", np.round(ratio, 3))
    assert np.all(np.abs(ratio - 1.0) < 0.05)
    series = read_csv(out / "timeseries.csv")
    m = series["t"] > 3.0 * T
    outflow = np.sum(series["flux_out"][m] * series["dt"][m]) / np.sum(series["dt"][m])
    assert outflow == pytest.approx(q_in, rel=0.05)


def test_the_courant_guard_judges_the_step_by_the_positions_it_moved():
    """The paper's δ = 35° chute on 100 × 25: at step 38 (t = 0.228 s) the step's own Courant
    number, at the markers' positions before they move, passes the repeated-step check
    (≤ 1), but at the positions the step carried them to, in faster material at the front,
    the same velocity gives 1.01 — which stopped the run as a blow-up at 2.1 m/s.  The
    guard must judge the step by the motion it made: the run passes that step, and every
    step's Courant number stays ≤ 1."""
    case = load_case(ROOT / "cases" / "paper" / "coulomb-d35.toml", ["time.end=0.25"])
    sim = build(case)
    loop = simulation_loop(sim)
    worst = 0.0
    while sim.t < 0.25 - 1e-12:
        loop.time_step(min(sim.stable_dt(), 0.25 - sim.t))
        worst = max(worst, sim.step_courant or 0.0)
    assert sim.steps > 38
    assert worst <= 1.0
