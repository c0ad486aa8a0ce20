"""The fields of a run can be read while it writes them: the documented meshio snippet
(docs/outputs.md), ``femchute plot`` and ``plot --animate`` on a live run; a reader that holds
fields.h5 open does not make ``--resume`` refuse."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np

from femchute.cli import main

ROOT = Path(__file__).resolve().parents[1]
COARSE = ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}


def _steps(xdmf: Path) -> int:
    try:
        return xdmf.read_text().count("<Time ")
    except OSError:
        return 0


def test_fields_are_read_during_a_run_and_a_reader_does_not_stop_a_resume(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "femchute.cli", "run", str(COARSE),
                             "--out", str(out), "--quiet", "--set", "time.end=3.0"],
                            env=ENV, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while _steps(out / "fields.xdmf") < 3 and time.time() < deadline:
            time.sleep(0.05)
        # the snippet of docs/outputs.md, on the live run
        with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as r:
            points, cells = r.read_points_cells()
            assert r.num_steps >= 3
            for k in range(r.num_steps):
                t, point_data, cell_data = r.read_data(k)
                assert np.all(np.isfinite(point_data["u"]))
        assert main(["plot", "--animate", str(out), "--out", str(tmp_path / "a.gif")]) == 0
        assert main(["plot", str(out), "--out", str(tmp_path / "figs")]) == 0
        assert proc.poll() is None, "the run ended before the readers did: make it longer"
        # a reader (another process) holds fields.h5 open while the run stops and resumes
        holder = subprocess.Popen(
            [sys.executable, "-c", "import sys, h5py; f = h5py.File(sys.argv[1], 'r'); "
             "print(f['data0'].shape[0], flush=True); sys.stdin.read()",
             str(out / "fields.h5")], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True)
        try:
            assert int(holder.stdout.readline()) == len(points)
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=120)
            assert proc.returncode == 130, err
            t_stop = json.loads((out / "summary.json").read_text())["t_end"]
            assert main(["run", "--resume", str(out), "--quiet",
                         "--set", f"time.end={t_stop + 0.05}"]) == 0
            assert holder.poll() is None
        finally:
            holder.communicate("", timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"
