"""The time loop with scheduled callbacks (femchute/loop.py), on a model whose every number is
known: a constant stable step, so the step sequence and the output times can be written down."""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import load_case
from femchute.loop import EveryStep, SimulationError, TimeInterval, TimeLoop
from femchute.simulation import build

ROOT = Path(__file__).resolve().parents[1]


class Clock:
    """A model that only counts: t, steps and a fixed stable step (s)."""

    def __init__(self, stable=0.3):
        self.t, self.steps, self.stable, self.dts = 0.0, 0, stable, []

    def stable_dt(self):
        return self.stable

    def advance(self, dt):
        self.t += dt
        self.steps += 1
        self.dts.append(dt)


def test_aligned_schedule_shortens_steps_to_land_on_its_times_and_the_end():
    """stable Δt = 0.3, outputs every 0.25 to t = 0.9: the steps are cut to 0.25, 0.25, 0.25 and
    the last 0.15 to the end; the output callback runs at 0.25, 0.5, 0.75 and (at_end) 0.9."""
    m = Clock(0.3)
    loop = TimeLoop(m, end=0.9)
    seen = []
    loop.add_callback("out", lambda mod: seen.append(mod.t), TimeInterval(0.25), at_end=True)
    loop.run()
    assert m.dts == pytest.approx([0.25, 0.25, 0.25, 0.15], abs=1e-15)
    assert seen == pytest.approx([0.25, 0.5, 0.75, 0.9], abs=1e-15)
    assert loop.callbacks["out"].schedule.index == 4       # next output time 1.0


def test_unaligned_schedule_fires_once_its_time_has_passed():
    """A checkpoint-like schedule every 0.5 s with steps of 0.3 s does not shorten steps; it
    runs after the step that passes 0.5 (t = 0.6) and after the one that passes 1.0 (t = 1.2)."""
    m = Clock(0.3)
    loop = TimeLoop(m, end=1.2)
    seen = []
    loop.add_callback("ck", lambda mod: seen.append(mod.t), TimeInterval(0.5, aligned=False))
    loop.run()
    assert m.dts == pytest.approx([0.3] * 4)
    assert seen == pytest.approx([0.6, 1.2])


def test_callbacks_run_in_the_order_they_were_added_after_every_step():
    m = Clock(0.5)
    loop = TimeLoop(m, end=1.0)
    order = []
    loop.add_callback("a", lambda mod: order.append(("a", mod.steps)))
    loop.add_callback("b", lambda mod: order.append(("b", mod.steps)), EveryStep())
    loop.run()
    assert order == [("a", 1), ("b", 1), ("a", 2), ("b", 2)]


def test_a_step_below_dt_min_stops_the_loop_with_time_and_step():
    m = Clock(1e-4)
    loop = TimeLoop(m, end=1.0, dt_min=1e-3)
    with pytest.raises(SimulationError, match=r"below time.dt_min .* at t = 0 s, step 1"):
        loop.run()
    assert m.steps == 0


def test_a_step_error_is_reported_with_the_time_and_step_it_happened_at():
    class Failing(Clock):
        def advance(self, dt):
            raise ArithmeticError("solve failed")
    loop = TimeLoop(Failing(0.1), end=1.0, step_errors=(ArithmeticError,))
    with pytest.raises(SimulationError, match=r"solve failed at t = 0.1 s, step 1"):
        loop.run()


def test_user_callback_runs_in_the_simulation_loop_at_its_times(tmp_path):
    """A callback added to a simulation's loop runs in the run on its schedule; the layer's
    steps are cut to land on it (dt_max = 1e-3, callback every 2.5e-3 s to the end 1e-2 s)."""
    case = load_case(ROOT / "cases" / "verification" / "stick-layer.toml",
                     ["time.end=0.01", "time.dt_max=0.001"])
    sim = build(case)
    loop = simulation_loop(sim)
    seen = []
    loop.add_callback("probe", lambda s: seen.append(s.t), TimeInterval(2.5e-3))
    run_simulation(sim, tmp_path / "run", loop=loop)
    assert seen == pytest.approx([2.5e-3, 5e-3, 7.5e-3, 1e-2], rel=1e-12)
    assert math.isclose(sim.t, 0.01, rel_tol=1e-12)


# ------------------------------------------------------------------- no sliver steps
EVERY = 0.025240938867307612          # four intervals end 3.1e-11 s before END
END = 0.1009637555


@pytest.mark.parametrize("end", [END, 4 * EVERY - (END - 4 * EVERY)])
def test_an_end_within_round_off_of_an_output_time_lands_on_it(end):
    """An end 3.1e-11 s past (or before) the fourth output time: the loop lands there and
    ends, with one output at that time and no sliver step after it."""
    m = Clock(0.004)
    loop = TimeLoop(m, end=end)
    seen = []
    loop.add_callback("out", lambda mod: seen.append(mod.t), TimeInterval(EVERY), at_end=True)
    loop.run()
    assert min(m.dts) > 1e-3                     # steps of 0.004 cut to the outputs, no sliver
    assert len(seen) == 4 and seen[-1] == m.t
    assert m.t == pytest.approx(end, rel=1e-9)


def test_a_step_that_would_stop_a_sliver_short_of_an_output_time_lands_on_it():
    """A stable step 1e-11 s shorter than the way to the output time: the step is taken to
    the output time (not 1e-11 s short of it, with a step of 1e-11 s after it)."""
    m = Clock(0.1 - 1e-11)
    loop = TimeLoop(m, end=0.2)
    seen = []
    loop.add_callback("out", lambda mod: seen.append(mod.t), TimeInterval(0.1), at_end=True)
    loop.run()
    assert m.dts == [0.1, 0.1] and seen == [0.1, 0.2]


def test_a_release_ending_just_past_its_fourth_output_takes_no_sliver_step(tmp_path):
    """A release with time.end four output intervals and 3.1e-11 s: the last step is an
    ordinary one, its bed pressure that of the steps before, and the final output is at the
    fourth output time."""
    from femchute.rundir import read_run
    case = load_case(ROOT / "cases" / "release" / "column-collapse.toml",
                     [f"time.end={END}", f"output.every={EVERY!r}", "mesh.nx=20",
                      "mesh.nz=6"])
    summary = run_simulation(build(case), tmp_path / "run")
    run = read_run(tmp_path / "run")
    dt = run.timeseries["dt"]
    assert dt[-1] > 0.1 * dt[-2]
    assert summary["t_end"] == pytest.approx(4 * EVERY, rel=1e-9)
    times = np.unique(run.profiles["t"])
    assert len(times) == 5 and times[-1] == summary["t_end"]
    p = run.profiles["p_base"]
    last, before = p[run.profiles["t"] == times[-1]], p[run.profiles["t"] == times[-2]]
    assert np.nanmax(last) < 10 * np.nanmax(before)


def _probe_run(out, end, resume=False):
    """The stick layer to ``end`` with a user's callback every 2e-3 s (steps land on its
    times; outputs every 5e-3 s: its position is its own, not the outputs')."""
    case = load_case(ROOT / "cases" / "verification" / "stick-layer.toml",
                     [f"time.end={end}", "time.dt_max=0.001", "output.every=0.005"])
    sim = build(case)
    loop = simulation_loop(sim)
    seen = []
    loop.add_callback("probe", lambda s: seen.append(s.t), TimeInterval(2e-3))
    run_simulation(sim, out, resume=resume, loop=loop)
    return seen


def test_a_users_time_interval_callback_is_restored_on_resume(tmp_path):
    """Every named callback's schedule is in the checkpoint: a run stopped at t = 0.005 and
    resumed to 0.01 calls the user's callback at the times of an uninterrupted run (its
    schedule starting again at index 1 would aim the next step at 2e-3 s, before the time of
    the checkpoint)."""
    whole = _probe_run(tmp_path / "whole", 0.01)
    first = _probe_run(tmp_path / "parts", 0.005)
    rest = _probe_run(tmp_path / "parts", 0.01, resume=True)
    assert whole == pytest.approx([2e-3, 4e-3, 6e-3, 8e-3, 1e-2], rel=1e-12)
    assert first + rest == pytest.approx(whole, rel=1e-12)
