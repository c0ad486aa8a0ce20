"""A finite silo (``inflow.duration``; docs/theory-surface.md, "A finite silo"): the gate
closes at the given time, the inflow volume is exactly h_in ū_in duration, the inlet becomes a
no-slip wall, and a chute can come to rest and stop itself (``time.stop_kinetic_energy``).

The case, cases/verification/silo-rest.toml: a uniform inflow 0.04 m × 0.5 m/s for 0.125 s
onto a straight Coulomb bed at 15° (below δ = 25°, so the deposit stops), 30 × 4 cells; a run
takes about 2 s.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from femchute.cases import CaseError, load_case
from femchute.markers import Injector, OverlayGrid
from femchute.rundir import read_run
from femchute.run import KineticEnergyStop, run_simulation
from femchute.simulation import build

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "verification" / "silo-rest.toml"
TABLES = ("profiles.csv", "stations.csv", "timeseries.csv")


def _run(out, overrides=()):
    case = load_case(CASE, list(overrides))
    sim = build(case)
    summary = run_simulation(sim, out)
    return case, sim, summary, read_run(out)


@pytest.fixture(scope="module")
def silo(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("silo") / "run")


def test_a_step_lands_on_the_closing_time_and_the_inflow_stops_there(silo):
    """0.125 s is not a multiple of the 0.01 s steps: one step is shortened to end on it;
    flux_in is q up to it and 0 from it on, the inflow volume q·duration from it on."""
    case, _, _, run = silo
    inf = case.inflow
    q = inf.height * inf.mean_velocity
    ts = run.timeseries
    t = ts["t"]
    k = int(np.argmin(np.abs(t - inf.duration)))
    # the times of the loop are sums of steps: round-off of a few ulps of 0.125 s
    assert t[k] == pytest.approx(inf.duration, abs=1e-15)
    assert ts["dt"][k] < 0.01 * (1 - 1e-6)              # the shortened step
    assert np.all(ts["flux_in"][1:k] == pytest.approx(q, rel=1e-14))
    assert np.all(ts["flux_in"][k:] == 0.0)
    # uniform profile: every strip's 16-point Gauss flux is exact, so q·t to round-off
    assert np.all(ts["inflow_volume"][k:] == pytest.approx(q * inf.duration, rel=1e-14))


def test_the_inflow_volume_is_exact_and_the_markers_hold_it_to_the_injection_bound(silo):
    """in = h_in ū_in duration (round-off); the markers carry all of it but the parcels not yet
    whole at the closing, less than one marker per inlet strip (``bound_injection``); nothing
    left, so the mass error is exactly that remainder."""
    case, sim, summary, _ = silo
    inf = case.inflow
    mb = summary["mass_balance"]
    assert mb["inflow"] == pytest.approx(inf.height * inf.mean_velocity * inf.duration,
                                         rel=1e-14)
    assert 0.0 <= mb["inflow"] - mb["injected"] < mb["bound_injection"]
    assert mb["outflow"] == 0.0 and mb["escaped"] == 0.0
    assert mb["in_domain"] == pytest.approx(mb["injected"], rel=1e-13)
    assert mb["error"] == pytest.approx(mb["inflow"] - mb["injected"], abs=1e-15)


def test_the_closed_gate_is_a_no_slip_wall(silo):
    """After the closing every velocity dof at x = 0 is a Dirichlet zero (u = w = 0)."""
    _, sim, _, _ = silo
    inlet = sim.disc.velocity_dofs_where(lambda X, Z: np.isclose(X, 0.0))
    assert len(inlet) and np.all(sim.x[inlet] == 0.0)
    fixed = dict(zip(sim.fixed.tolist(), sim.fixed_values.tolist()))
    assert all(fixed[d] == 0.0 for d in inlet)
    assert not sim.surface.gate_open and sim.surface.inlet_height == 0.0


def test_the_deposit_stops_itself_after_the_gate_closed(silo):
    """The stop fires at an output time after the closing, when the kinetic energy has stayed
    below 1 % of its peak over the output interval before it (and not in the one before)."""
    case, _, summary, run = silo
    f, every = case.time.stop_kinetic_energy, case.output.every
    assert summary["status"] == "finished"
    assert summary["details"]["stopped_by"] == "kinetic_energy"
    t_stop = summary["t_end"]
    assert case.inflow.duration < t_stop < case.time.end - every
    assert t_stop / every == pytest.approx(round(t_stop / every), abs=1e-9)
    ts = run.timeseries
    e, t = ts["kinetic_energy"], ts["t"]
    peak = e.max()
    assert summary["details"]["kinetic_energy_peak"] == pytest.approx(peak, rel=1e-12)
    last = t > t_stop - every * (1 + 1e-9)
    before = (t > t_stop - 2 * every * (1 + 1e-9)) & ~last
    assert np.all(e[last] < f * peak) and np.any(e[before] >= f * peak)
    # at rest on the bed below its friction angle: the front is well inside the chute
    assert 0.05 < summary["x_front"] < 0.5 * case.geometry.length


def test_an_output_time_on_the_closing_time_is_not_a_check(tmp_path):
    """With the gate closing on an output time (0.15 s) the window of that time has no step
    after the closing: the first check is at the next output time or later."""
    case, _, summary, _ = _run(tmp_path / "run", ["inflow.duration=0.15"])
    assert summary["details"]["stopped_by"] == "kinetic_energy"
    assert summary["t_end"] >= 0.15 + case.output.every * (1 - 1e-9)


def test_no_check_while_the_gate_is_open():
    """KineticEnergyStop does nothing while the silo feeds, even with a zero window."""
    class Surface:
        gate_open = True
        kinetic_energy_peak = 1.0
        kinetic_energy_window_steps = 5

        def restart_kinetic_energy_window(self):
            raise AssertionError("the window is not read while the gate is open")

    class Model:
        t = 1.0
        stopped_by = None
        surface = Surface()

    class Loop:
        callbacks = {}
        end = 9.0
    stop = KineticEnergyStop(Loop(), 0.5)
    stop(Model())
    assert Model.stopped_by is None and Loop.end == 9.0


def test_an_injector_step_across_the_closing_time_injects_up_to_it():
    """Steps that straddle the closing time (0.1 + 0.1 s across 0.13 s) emit the markers of
    the steps that land on it (0.13 + 0.07 s), the same number per strip: the inflow time
    stops at the closing.  (Their positions differ: a marker is placed where its parcel is at
    the end of the step that emits it, and the flow carries it from there.)"""
    grid = OverlayGrid(1.0, 0.1, 20, 5)

    def profile(z):
        return 0.4 + 3.0 * z
    a, b = (Injector(grid, 3, 0.05, profile, duration=0.13) for _ in range(2))
    na = len(a.inject(0.1)) + len(a.inject(0.1))
    nb = len(b.inject(0.13)) + len(b.inject(0.07))
    assert a.closed and b.closed and a.time == b.time == 0.13
    assert np.array_equal(a.emitted, b.emitted) and na == nb == a.emitted.sum() > 0
    q = 0.4 * 0.05 + 1.5 * 0.05 ** 2                  # ∫_0^0.05 (0.4 + 3 z) dz
    assert a.inflow_volume == pytest.approx(q * 0.13, rel=1e-14)
    assert 0 <= a.inflow_volume - a.injected_volume < a.nstrips * a.area
    assert len(a.inject(0.5)) == 0 and a.inflow_volume == pytest.approx(q * 0.13, rel=1e-14)


@pytest.mark.parametrize("t_part", [0.1, 0.2], ids=["before-closing", "after-closing"])
def test_a_resumed_finite_silo_writes_the_same_tables(silo, tmp_path, t_part):
    """Resumed from a checkpoint before or after the closing, the run ends where the
    uninterrupted one did, its tables byte for byte (the gate's state is in the injector's
    time; the inlet conditions are rebuilt from it)."""
    from femchute.cli import main
    _, _, summary, run = silo
    part = tmp_path / "part"
    _run(part, [f"time.end={t_part}"])
    assert main(["run", "--resume", str(part), "--quiet", "--set", "time.end=2.0"]) == 0
    resumed = json.loads((part / "summary.json").read_text())
    assert (resumed["t_end"], resumed["steps"]) == (summary["t_end"], summary["steps"])
    for name in TABLES:
        assert (part / name).read_bytes() == (run.path / name).read_bytes(), name


@pytest.mark.parametrize("overrides,message", [
    (["inflow.duration=0"], "inflow.duration = 0.0: must be > 0"),
    (["inflow.duration=-1"], "inflow.duration = -1.0: must be > 0"),
    (["inflow.duration='long'"], "inflow.duration = 'long': must be a number"),
])
def test_bad_durations_name_the_key(overrides, message):
    with pytest.raises(CaseError) as err:
        load_case(CASE, overrides)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_release_has_no_inflow_section():
    with pytest.raises(CaseError, match=r"section \[inflow\] is for kind = 'chute'"):
        load_case(ROOT / "cases" / "release" / "column-collapse.toml", ["inflow.duration=1"])


def test_the_fd_reference_refuses_a_finite_silo():
    from verification.solver import check_supported
    with pytest.raises(CaseError, match="inflow.duration"):
        check_supported(load_case(CASE))


def test_the_deposit_analysis_of_the_study_keeps_the_mass(silo):
    """cases/studies/curved_runout.py --chute on the silo run: the hat-kernel depth is
    mass-consistent (Σ h Δx = the markers' area, docs/theory-surface.md "Flow depth"), so the
    deposit's volume is the volume in the domain to round-off; on a straight bed the
    physical area is the same; the markers' front is the summary's x_front."""
    import sys
    sys.path.insert(0, str(ROOT / "cases" / "studies"))
    from curved_runout import analyse_chute
    _, _, summary, run = silo
    c = analyse_chute(run.path)
    assert c["volume"] == pytest.approx(summary["mass_balance"]["in_domain"], rel=1e-12)
    assert c["area"] == c["volume"]
    assert c["front"] == summary["x_front"]
    assert c["stopped_by"] == "kinetic_energy" and c["closes_at"] == 0.125
    assert c["rear"] < c["s_h_max"] < c["front_profile"] <= c["front"] + 0.02
