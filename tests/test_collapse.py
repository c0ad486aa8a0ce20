"""The column collapse's stop criterion (``time.stop_kinetic_energy``, docs/validation.md) and
the kinetic energy it reads (timeseries.csv and summary.json of kind = "release").

The coarse a = 2 collapse (cases/release/column-collapse.toml, 40 × 12 cells) runs until its
kinetic energy has stayed below 1 % of its peak for an output interval (t = 0.4 s of the
1 s it is given): it stops there as at its end time, with every output written, and
the markers keep the released area (no outflow).
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import CaseError, load_case
from femchute.rundir import read_run
from femchute.simulation import build

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases" / "release"


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("collapse") / "run"
    case = load_case(CASES / "column-collapse.toml", ["time.stop_kinetic_energy=1e-2",
                                                            "time.end=1.0"])
    sim = build(case)
    summary = run_simulation(sim, out)
    return case, sim, summary, read_run(out)


def test_the_collapse_stops_by_its_kinetic_energy_as_at_its_end(stopped_run):
    case, sim, summary, run = stopped_run
    every, end = case.output.every, case.time.end
    assert summary["status"] == "finished"
    assert summary["details"]["stopped_by"] == "kinetic_energy"
    t = summary["t_end"]
    assert t == summary["details"]["stop_time"] == pytest.approx(sim.t)
    assert 0.1 < t < end - every                     # well before the end time ...
    assert t / every == pytest.approx(round(t / every), abs=1e-9)   # ... at an output time
    # all outputs are written, the last at the stop time
    assert np.unique(run.profiles["t"])[-1] == pytest.approx(t)
    assert run.timeseries["t"][-1] == pytest.approx(t)
    assert run.summary["details"]["stopped_by"] == "kinetic_energy"
    assert run.summary["t_end"] == t


@pytest.mark.parametrize("extra", [[], ["--set", "time.end=2.0"]])
def test_a_resumed_stopped_collapse_ends_where_it_stopped(stopped_run, tmp_path, extra):
    """--resume of the stopped run (its last checkpoint is the one at the stop, as for a run
    killed while it wrote its last files), with its end time or a later one: it ends where
    the uninterrupted run ended, its tables byte for byte."""
    import json
    import shutil

    from femchute.cli import main
    _, _, summary, run = stopped_run
    again = tmp_path / "again"
    shutil.copytree(run.path, again)
    assert main(["run", "--resume", str(again), "--quiet", *extra]) == 0
    resumed = json.loads((again / "summary.json").read_text())
    assert (resumed["t_end"], resumed["steps"]) == (summary["t_end"], summary["steps"])
    assert resumed["details"]["stopped_by"] == "kinetic_energy"
    for name in ("profiles.csv", "stations.csv", "timeseries.csv"):
        assert (again / name).read_bytes() == (run.path / name).read_bytes(), name


def test_the_stop_follows_the_rule_of_the_key(stopped_run):
    """Below f × peak at every step of the last output interval, not of the one before."""
    case, _, summary, run = stopped_run
    f, every = case.time.stop_kinetic_energy, case.output.every
    ts = run.timeseries
    e, t = ts["kinetic_energy"], ts["t"]
    assert e[0] == 0.0 and np.all(e >= 0.0)
    peak = e.max()
    assert peak > 0.1                                 # J/m: ρ/2 |u|² of the collapse
    assert summary["details"]["kinetic_energy_peak"] == pytest.approx(peak, rel=1e-12)
    assert summary["details"]["kinetic_energy"] == pytest.approx(e[-1], rel=1e-12)
    t_stop = summary["t_end"]
    last = (t > t_stop - every * (1 + 1e-9)) & (t > 0)
    before = (t > t_stop - 2 * every * (1 + 1e-9)) & ~last & (t > 0)
    assert np.all(e[last] < f * peak)
    assert np.any(e[before] >= f * peak)


def test_the_stopped_collapse_spread_and_kept_its_mass(stopped_run):
    _, sim, summary, run = stopped_run
    mb = summary["mass_balance"]
    assert mb["outflow"] == 0.0 and mb["escaped"] == 0.0
    # the marker bound: the area is carried by whole markers, so nothing may be lost at all
    assert abs(mb["error"]) <= 1e-12 * mb["initial"]
    assert abs(mb["in_domain"] - mb["initial"]) < sim.markers.area
    assert np.all(np.abs(run.timeseries["mass_error"]) <= 1e-12 * mb["initial"])
    assert summary["x_front"] > 3 * 0.05             # it spread from L0 = 0.05 m past 3 L0


def test_kinetic_energy_of_a_sliding_plug_is_half_rho_volume_u_squared():
    """The Coulomb-bed plug (cases/release/coulomb-slide.toml) slides with (nearly) one
    velocity, so its kinetic energy is ρ/2 V ū² with ū its depth-mean velocity at one station,
    to 1e-4 (measured: 2e-5, the plug's small shear)."""
    case = load_case(CASES / "coulomb-slide.toml", ["material.density=2000.0"])
    sim = build(case)
    loop = simulation_loop(sim)
    h = case.initial.depth
    for _ in range(5):
        loop.time_step(loop.aligned_dt(sim.stable_dt()))
        um = sim.diagnostics.profiles(sim.x, np.array([0.02]), np.array([h]))["u_mean"][0]
        exact = 0.5 * 2000.0 * sim.markers.volume * um ** 2
        assert sim.surface.kinetic_energy == pytest.approx(exact, rel=1e-4)
        assert sim.series_row()["kinetic_energy"] == sim.surface.kinetic_energy
    assert sim.surface.kinetic_energy_peak >= sim.surface.kinetic_energy > 0


def test_without_the_key_the_run_goes_to_its_end():
    case = load_case(CASES / "still-pool.toml", ["time.end=0.01"])
    assert case.time.stop_kinetic_energy is None
    sim = build(case)
    summary = run_simulation(sim)
    assert summary["t_end"] == pytest.approx(0.01)
    assert "stopped_by" not in summary.get("details", {})
    assert sim.stopped_by is None


def test_a_key_that_is_never_met_ends_at_the_end_time():
    sim = build(load_case(CASES / "column-collapse.toml",
                          ["time.stop_kinetic_energy=1e-9", "time.end=0.1"]))
    summary = run_simulation(sim)
    assert summary["t_end"] == pytest.approx(0.1)
    assert summary["details"]["stopped_by"] == "end"


@pytest.mark.parametrize("value", ["0", "1", "1.0", "-0.1", "2", "nan", "'small'", "true"])
def test_stop_kinetic_energy_outside_0_1_is_refused_naming_the_key(value):
    with pytest.raises(CaseError, match=r"time\.stop_kinetic_energy"):
        load_case(CASES / "column-collapse.toml", [f"time.stop_kinetic_energy={value}"])


@pytest.mark.parametrize("value", [1e-6, 0.01, 0.5, 0.999])
def test_stop_kinetic_energy_inside_0_1_is_accepted(value):
    case = load_case(CASES / "column-collapse.toml", [f"time.stop_kinetic_energy={value}"])
    assert case.time.stop_kinetic_energy == value
    assert math.isfinite(case.time.stop_kinetic_energy)


def test_stop_kinetic_energy_is_for_released_material_and_finite_silos_only():
    """A chute needs a silo that stops feeding (inflow.duration; tests/test_finite_silo.py),
    a layer of fixed depth never stops."""
    with pytest.raises(CaseError, match=r"time\.stop_kinetic_energy needs inflow\.duration"):
        load_case(ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml",
                  ["time.stop_kinetic_energy=1e-3"])
    with pytest.raises(CaseError, match=r"time\.stop_kinetic_energy is for kind = 'release' "
                                        r"and 'chute', not kind = 'layer'"):
        load_case(ROOT / "cases" / "verification" / "coulomb-layer.toml",
                  ["time.stop_kinetic_energy=1e-3"])
