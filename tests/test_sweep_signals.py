"""femchute sweep stopped by a signal to its own process (as schedulers send it): the running
variants stop after their step, write their checkpoints and release their locks, the sweep
exits with 130 (SIGINT) or 143 (SIGTERM) within seconds, no worker outlives it, and sweep.csv
says what each run directory holds (docs/outputs.md)."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from femchute.rundir_lock import RunLock
from femchute.sweep import read_sweep

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}


def _rows(path: Path) -> int:
    try:
        return len(path.read_text().splitlines())
    except OSError:
        return 0


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _summary_status(d: Path):
    try:
        return json.loads((d / "summary.json").read_text())
    except OSError:
        return None


@pytest.fixture(scope="module", params=[(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                ids=["SIGTERM", "SIGINT"])
def stopped(request, tmp_path_factory):
    """A sweep of three variants on two workers, signalled once both run their loops."""
    if not sys.platform.startswith("linux"):
        pytest.skip("reads /proc")
    sig, code = request.param
    out = tmp_path_factory.mktemp("sweep") / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "femchute.cli", "sweep", str(CASE), "--vary",
         "basal.friction_angle_deg=20,25,30", "--workers", "2", "--out", str(out),
         "--set", "discretisation.solver='superlu'"],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    running = [out / "friction_angle_deg-20", out / "friction_angle_deg-25"]
    try:
        deadline = time.time() + 120
        while min(_rows(d / "timeseries.csv") for d in running) < 4 and \
                time.time() < deadline:
            time.sleep(0.05)           # both workers are in their time loops
        workers = _children(proc.pid)
        assert workers
        t0 = time.time()
        proc.send_signal(sig)          # to the sweep only, not to its process group
        _, err = proc.communicate(timeout=90)
        took = time.time() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    deadline = time.time() + 10
    while any(_alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.1)
    return dict(out=out, code=code, rc=proc.returncode, err=err, took=took, workers=workers,
                running=running)


def test_a_signal_to_the_sweep_ends_it_within_seconds_with_its_code(stopped):
    assert stopped["rc"] == stopped["code"], stopped["err"]
    assert stopped["took"] < 20, stopped["took"]
    err = stopped["err"]
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err


def test_a_signal_to_the_sweep_stops_its_workers_with_their_checkpoints(stopped):
    assert not [w for w in stopped["workers"] if _alive(w)]
    assert not (stopped["out"] / "sweep.lock").exists()
    for d in stopped["running"]:
        summary = _summary_status(d)
        assert summary["status"] == "interrupted", summary["message"]
        assert (d / "checkpoint.npz").is_file() and not (d / "run.lock").exists()
        RunLock(d).acquire().release()             # the lock was released
    assert not (stopped["out"] / "friction_angle_deg-30").exists()   # never started


def test_sweep_csv_of_a_stopped_sweep_says_what_each_directory_holds(stopped):
    rows = read_sweep(stopped["out"] / "sweep.csv")
    assert [r["variant"] for r in rows] == ["friction_angle_deg-20", "friction_angle_deg-25",
                                            "friction_angle_deg-30"]
    for row in rows:
        summary = _summary_status(stopped["out"] / row["variant"])
        if summary is None:
            assert row["status"] == "not started"
        else:
            assert row["status"] == summary["status"]
            assert row["t_end"] == summary["t_end"]


def test_a_signal_to_converge_stops_its_level_and_runs_no_other(tmp_path):
    """converge runs its levels in its own process: SIGTERM stops the level after its step
    (checkpoint written), no later level starts, exit code 143."""
    out = tmp_path / "conv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "femchute.cli", "converge", str(CASE), "--levels", "2",
         "--out", str(out), "--set", "discretisation.solver='superlu'"],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while _rows(out / "level-0" / "timeseries.csv") < 4 and time.time() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 143, err
    assert _summary_status(out / "level-0")["status"] == "interrupted"
    assert (out / "level-0" / "checkpoint.npz").is_file()
    assert not (out / "level-1").exists() and not (out / "converge.lock").exists()
