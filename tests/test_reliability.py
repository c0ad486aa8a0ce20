"""Reliability: resume gives identical outputs, Ctrl-C stops cleanly, blow-ups stop
with a message and keep the outputs so far, outputs are written atomically, runs are
deterministic, run.log records the run."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import load_case
from femchute.cli import main
from femchute.rundir import atomic_write
from femchute.simulation import SimulationError, build

ROOT = Path(__file__).resolve().parents[1]
COARSE = ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"
TABLES = ("profiles.csv", "stations.csv", "timeseries.csv")


# byte-identical resumes need a stateless linear solver: the default ('auto' is SuperLU,
# femchute/linsolve.py; PARDISO's cached analysis is not part of a checkpoint, so with it a
# resumed run agrees only to round-off).  The tests run the default solver, as users do.


def _run(out, *extra):
    return main(["run", str(COARSE), "--out", str(out), "--quiet", *extra])


LAYER = ROOT / "cases" / "verification" / "coulomb-layer.toml"


@pytest.mark.parametrize("case,scheme", [(COARSE, "backward-euler"), (COARSE, "bdf2"),
                                         (LAYER, "backward-euler")])
def test_resume_gives_the_outputs_of_an_uninterrupted_run(tmp_path, case, scheme):
    s = ["--set", f"time.scheme='{scheme}'"]
    for name, end in (("full", 0.2), ("part", 0.1)):
        assert main(["run", str(case), "--out", str(tmp_path / name), "--quiet", "--set",
                     f"time.end={end}", *s]) == 0
    assert main(["run", "--resume", str(tmp_path / "part"), "--set", "time.end=0.2",
                 "--quiet"]) == 0
    for name in TABLES:
        assert (tmp_path / "full" / name).read_bytes() == (tmp_path / "part" / name).read_bytes()
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "full" / "fields.xdmf")) as a, \
            meshio.xdmf.TimeSeriesReader(str(tmp_path / "part" / "fields.xdmf")) as b:
        a.read_points_cells(), b.read_points_cells()
        assert a.num_steps == b.num_steps
        ta, pa, _ = a.read_data(a.num_steps - 1)
        tb, pb, _ = b.read_data(b.num_steps - 1)
        assert ta == tb and np.array_equal(pa["u"], pb["u"])


def test_resume_refuses_overrides_that_change_the_run(tmp_path, capsys):
    assert _run(tmp_path / "r", "--set", "time.end=0.01") == 0
    assert main(["run", "--resume", str(tmp_path / "r"), "--set", "mesh.nx=10"]) == 2
    assert "only time.end and output.* may change" in capsys.readouterr().err


def _rows(path):
    try:
        return len(path.read_text().splitlines())
    except OSError:
        return 0


def test_ctrl_c_stops_at_the_end_of_a_step_and_can_resume(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "femchute.cli", "run", str(COARSE),
                             "--out", str(out), "--quiet"],
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not _rows(out / "timeseries.csv") > 2 and time.time() < deadline:
        time.sleep(0.05)          # past the second output time: the loop is running
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0 < summary["t_end"] < 0.70241
    assert "Traceback" not in err
    # the interrupted run continues to the end and equals an uninterrupted one
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert _run(tmp_path / "ref") == 0
    for name in TABLES:
        assert (out / name).read_bytes() == (tmp_path / "ref" / name).read_bytes(), name


def test_time_step_below_the_floor_fails_with_a_message_and_keeps_outputs(tmp_path, capsys):
    """cfl = 0.05 on dx = 0.02 m asks for Δt < 0.05·0.02/u, below dt_min = 9e-4 s as soon
    as u > 1.11 m/s: a controlled failure."""
    out = tmp_path / "run"
    code = _run(out, "--set", "time.cfl=0.05", "--set", "time.dt_min=0.0009")
    assert code == 1
    err = capsys.readouterr().err
    assert "below time.dt_min" in err and "at t = " in err and "step" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "below time.dt_min" in summary["message"]
    with open(out / "profiles.csv") as fh:
        assert len(fh.readlines()) > 1
    assert (out / "fields.xdmf").is_file()


def test_non_finite_solution_stops_the_run(tmp_path, monkeypatch):
    sim = build(load_case(COARSE))
    real_step = sim.stepper.step
    calls = {"n": 0}

    def poisoned(*args, **kw):
        x, info = real_step(*args, **kw)
        calls["n"] += 1
        if calls["n"] == 5:
            calls["step"] = sim.steps + 1
            x = x.copy()
            x[3] = np.nan
        return x, info
    monkeypatch.setattr(sim.stepper, "step", poisoned)
    with pytest.raises(SimulationError, match="non-finite solution at t = .* s, step") as err:
        run_simulation(sim, tmp_path / "run")
    assert f"step {calls['step']}" in str(err.value)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    # the finite-solution check is a callback after the step (as Oceananigans' NaNChecker):
    # the step that produced the NaN is the last one counted
    assert summary["status"] == "failed" and summary["steps"] == calls["step"]
    series = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()
    assert len(series) == 1 + calls["step"]            # header, t = 0, the finite steps


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    path = tmp_path / "a.csv"
    atomic_write(path, "old\n")

    def boom(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write(path, "new\n")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.csv"]


def test_runs_are_deterministic_and_leave_no_temporary_files(tmp_path):
    for name in ("a", "b"):
        assert _run(tmp_path / name, "--set", "time.end=0.1") == 0
    for name in TABLES:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert not [p for p in (tmp_path / "a").iterdir() if p.name.endswith(".tmp")]


def test_run_log_records_case_versions_solver_and_timings(tmp_path):
    assert _run(tmp_path / "r", "--set", "time.end=0.02") == 0
    log = (tmp_path / "r" / "run.log").read_text()
    for text in ("femchute", "scikit-fem", "linear solver", "[case]", "finished",
                 "timings=assembly:"):
        assert text in log, text


# ----------------------------------------- a non-finite coefficient is named before the solve
def _nan_viscosity(norm_D):
    """A broken rheology: ν_eff = sqrt(−1 − |D|), NaN everywhere (with numpy's
    'invalid value' warning when evaluated unguarded)."""
    return np.sqrt(-1.0 - norm_D)


@pytest.mark.parametrize("scheme", ["taylor-hood-q2q1", "taylor-hood-p2p1", "q2-p1disc"])
def test_a_non_finite_viscosity_is_named_before_the_solve(scheme):
    """The step reports the quantity, where and when in one line, raises before the linear
    solve (no 'Factor is exactly singular'), and no numpy RuntimeWarning reaches the user."""
    import warnings
    from conftest import layer_case
    sim = build(layer_case(discretisation={"scheme": scheme}))
    loop = simulation_loop(sim)
    sim.stepper.problem.viscosity_of = _nan_viscosity
    with warnings.catch_warnings():
        warnings.simplefilter("error")                 # any warning fails the test
        with pytest.raises(SimulationError) as err:
            loop.time_step(1e-3)
    message = str(err.value)
    assert message.startswith("non-finite effective viscosity nu_eff (")
    assert "quadrature points, the first " in message and " m:" in message
    assert ("at (x, z) = (" in message) or ("in grid cell (i, j) = (" in message)
    assert message.endswith("at t = 0.001 s, step 1") and "\n" not in message
    assert "singular" not in message and sim.solves == 0


def test_a_non_finite_bed_factor_is_named_before_the_solve():
    import warnings
    from conftest import layer_case
    sim = build(layer_case(basal={"law": "coulomb", "coulomb_model": "paper",
                                  "friction_angle_deg": 20.0}))
    loop = simulation_loop(sim)
    sim.bed.friction = lambda: (lambda xq, ub: np.log(-1.0 - np.abs(ub)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SimulationError) as err:
            loop.time_step(1e-3)
    message = str(err.value)
    assert message.startswith("non-finite bed friction factor c_F (")
    assert ", 0) m: the step system was not solved at t = 0.001 s, step 1" in message


def test_a_non_finite_viscosity_in_a_cut_cell_names_the_cell():
    """The fast Q2–Q1 cut-cell matrices and the generic cut assembly check their ν_eff too."""
    from femchute.cutcell import fluid_region
    from femchute.discretisation import TaylorHoodQ2Q1
    from femchute.discretisation.assembly import NonFiniteCoefficient
    d = TaylorHoodQ2Q1(0.6, 0.2, 6, 4)
    region = fluid_region(np.full(6, 0.07), 6, 4, d.dx, d.dz, 0.01)
    assert region.cut is not None
    x = np.zeros(d.n_dofs)

    def nan_in_cut_cells(norm_D):     # finite at the 9 (3) points of a full cell (edge), NaN
        return np.full(np.shape(norm_D), 0.01 if np.shape(norm_D)[-1] <= 9 else np.nan)
    with pytest.raises(NonFiniteCoefficient, match="non-finite effective viscosity") as fast:
        d.assemble(region, x, x, 1e-3, (1.0, -9.0), nan_in_cut_cells)
    assert "in grid cell (i, j) = (0, 1) with centre (x, z) = (0.05, 0.075) m" in str(fast.value)
    with pytest.raises(NonFiniteCoefficient, match="non-finite effective viscosity") as generic:
        d.assemble_generic(region, x, x, 1e-3, (1.0, -9.0), nan_in_cut_cells)
    z = float(str(generic.value).split("at (x, z) = (")[1].split(",")[1].split(")")[0])
    assert 0.05 < z < 0.07                              # a point of the cut part of row 1
