"""Every verification case runs with `femchute run` and writes every output file with the
documented columns (DESIGN.md §6); the fields open with meshio's XDMF reader."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from femchute.cli import main
from femchute.io import PROFILE_COLUMNS, STATION_COLUMNS, TIMESERIES_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
VERIFICATION = sorted(p for p in (ROOT / "cases" / "verification").glob("*.toml")
                      if not p.name.startswith("fd-"))


def header(path):
    with open(path) as fh:
        return tuple(next(csv.reader(fh)))


def check_run_directory(out: Path, finished=True):
    for name in ("case.toml", "summary.json", "profiles.csv", "stations.csv",
                 "timeseries.csv", "fields.xdmf", "fields.h5"):
        assert (out / name).is_file(), name
    assert header(out / "profiles.csv") == PROFILE_COLUMNS
    assert header(out / "stations.csv") == STATION_COLUMNS
    assert header(out / "timeseries.csv") == TIMESERIES_COLUMNS
    summary = json.loads((out / "summary.json").read_text())
    for key in ("status", "solver", "version", "t_end", "steps", "dofs", "wall_time_s",
                "mass_balance"):
        assert key in summary, key
    if finished:
        assert summary["status"] == "finished"
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        t, point_data, cell_data = reader.read_data(reader.num_steps - 1)
    for name in ("u", "w", "p", "nu_eff"):
        assert point_data[name].shape == (len(points),)
        assert np.all(np.isfinite(point_data[name]))
    assert "fluid" in cell_data
    return summary


@pytest.mark.parametrize("path", VERIFICATION, ids=lambda p: p.stem)
def test_verification_case_runs_and_writes_every_output(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)          # the .h5 must land beside the .xdmf, not in cwd
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    summary = check_run_directory(out)
    assert not list(tmp_path.glob("*.h5"))
    case_t_end = float([line for line in (out / "case.toml").read_text().splitlines()
                        if line.startswith("end = ")][0].split("=")[1])
    assert summary["t_end"] == pytest.approx(case_t_end, rel=1e-12)


def test_refuses_to_overwrite_a_finished_run(tmp_path):
    path = ROOT / "cases" / "verification" / "free-slip-layer.toml"
    out = tmp_path / "run"
    args = ["run", str(path), "--out", str(out), "--quiet", "--set", "time.end=0.002"]
    assert main(args) == 0
    assert main(args) == 2
    assert main(args + ["--force"]) == 0
