"""A step whose new velocity breaks the Courant bound is repeated with a shorter Δt
(femchute.simulation.Simulation._solve_step) instead of stopping the run.

The paper's no-slip chute with cut cells on 100×25, its gate lowered to 0.12 m: its second
step, Δt chosen from the inflow's speed, accelerates the material at the inlet so that the
markers' Courant number exceeds 1 (the paper's 0.15 m gate did so until 0.2.0 counted the
gate's pending parcels into the inlet column's depth; with them it stays at 1.07 after the
step and below 1 at the check).  Without the repetition the Courant guard stops the run
there (the test shows it by setting COURANT_RETRIES = 0); with it the step is solved again
with Δt·cfl/Courant and the run goes on, every realised Courant number at most 1."""
import json
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import load_case
from femchute.loop import SimulationError
from femchute.simulation import Simulation, build

CASE = Path(__file__).resolve().parents[1] / "cases" / "paper" / "no-slip.toml"
CUT = ["discretisation.surface='cut-cell'", "basal.coulomb_model='stick'", "time.end=0.04",
       "inflow.height=0.12"]


def _courant_numbers(sim):
    out = []
    loop = simulation_loop(sim)
    loop.add_callback("courant", lambda m: out.append(m.dt_last * m.courant_rate()))
    return loop, out


def test_a_step_that_breaks_the_courant_bound_is_repeated_shorter(tmp_path):
    sim = build(load_case(CASE, CUT))
    loop, courant = _courant_numbers(sim)
    summary = run_simulation(sim, tmp_path / "run", force=True, loop=loop)
    assert summary["status"] == "finished"
    assert summary["details"]["courant_retries"] >= 1
    assert max(courant) <= 1.0
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["details"][
        "courant_retries"] == summary["details"]["courant_retries"]
    # each repetition is a warning line in run.log, not on stderr only
    log = (tmp_path / "run" / "run.log").read_text()
    # the shortened step is recorded as the step taken (dt printed to 3 digits)
    import re
    shortened = [float(v) for v in re.findall(r"repeated with dt = (\S+) s", log)]
    assert shortened and summary["dt_min"] <= min(shortened) * (1 + 1e-3)
    assert np.isfinite(sim.x).all()
    assert log.count("] warning step ") == summary["details"]["courant_retries"]
    assert "Courant number" in log and not sim.notes


def test_without_the_repetition_the_guard_stops_the_same_run(tmp_path, monkeypatch):
    """The guard judges the step by the Courant number the repetition check computed (at
    the markers' positions before they moved), so it stops the run at the step the
    repetition would have repeated, with the same number."""
    import re
    sim = build(load_case(CASE, CUT))
    run_simulation(sim, tmp_path / "with", force=True)
    note = re.search(r"step 2 at t = \S+ s: Courant number (\S+) > 1 with dt",
                     (tmp_path / "with" / "run.log").read_text())
    assert note is not None
    monkeypatch.setattr(Simulation, "COURANT_RETRIES", 0)
    sim = build(load_case(CASE, CUT))
    with pytest.raises(SimulationError,
                       match=rf"Courant number {re.escape(note.group(1))} > 1 after step 2"):
        run_simulation(sim, tmp_path / "without", force=True)


def test_the_count_of_repeated_steps_survives_a_resume(tmp_path):
    """The repeated step happens before t = 0.02 s; a run stopped there and resumed to
    0.04 s (from its checkpoint at 0.02 s: checkpoints every 5 ms) reports the count of the
    uninterrupted run (it is part of the checkpoint)."""
    from femchute.cli import main
    sets = [a for kv in [c for c in CUT if not c.startswith("time.end")]
            + ["output.checkpoint_every=0.005"] for a in ("--set", kv)]
    for name, end in (("full", 0.04), ("part", 0.02)):
        assert main(["run", str(CASE), "--out", str(tmp_path / name), "--quiet", *sets,
                     "--set", f"time.end={end}"]) == 0
    assert main(["run", "--resume", str(tmp_path / "part"), "--set", "time.end=0.04",
                 "--quiet"]) == 0
    full, part = (json.loads((tmp_path / n / "summary.json").read_text())["details"]
                  for n in ("full", "part"))
    assert full["courant_retries"] >= 1
    assert part["courant_retries"] == full["courant_retries"]
