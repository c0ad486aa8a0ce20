"""Every verification case runs with `femchute run` and writes every output file with the
documented columns and summary schema (docs/outputs.md); the fields open with meshio's XDMF
reader; the run-directory reader and the summary builder of femchute.rundir."""
import csv
from pathlib import Path

import numpy as np
import pytest

from femchute.cli import main
from femchute.rundir import (MASS_BALANCE_KEYS, PROFILE_COLUMNS, STATION_COLUMNS, SUMMARY_KEYS,
                         TIMESERIES_COLUMNS, NotARunError, RunDirectory, RunDirectoryError,
                         SummaryError, check_summary, make_summary, read_run)

ROOT = Path(__file__).resolve().parents[1]
VERIFICATION = sorted(p for p in (ROOT / "cases" / "verification").glob("*.toml")
                      if not p.name.startswith("fd-"))


#: the columns a release, and a chute from a finite silo (inflow.duration), add to
#: timeseries.csv (docs/outputs.md)
RELEASE_COLUMNS = ("x_front", "h_max", "kinetic_energy")


def header(path):
    with open(path) as fh:
        return tuple(next(csv.reader(fh)))


def check_run_directory(out: Path, finished=True):
    for name in ("case.toml", "summary.json", "profiles.csv", "stations.csv",
                 "timeseries.csv", "fields.xdmf", "fields.h5"):
        assert (out / name).is_file(), name
    assert header(out / "profiles.csv") == PROFILE_COLUMNS
    assert header(out / "stations.csv") == STATION_COLUMNS
    run = RunDirectory(out)
    case = run.case
    finite_silo = case.kind == "chute" and case.inflow.duration is not None
    columns = TIMESERIES_COLUMNS + (RELEASE_COLUMNS if case.kind == "release" or finite_silo
                                    else ())
    assert header(out / "timeseries.csv") == columns
    summary = check_summary(run.summary)
    assert summary["solver"] == "femchute-fem"
    assert tuple(run.profiles) == PROFILE_COLUMNS and tuple(run.stations) == STATION_COLUMNS
    assert tuple(run.timeseries) == columns
    assert run.case.case.name == summary["case"] and run.has_fields
    if finished:
        assert summary["status"] == "finished"
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(run.fields_path)) as reader:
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
    if summary.get("details", {}).get("stopped_by") == "kinetic_energy":   # came to rest
        assert summary["t_end"] < case_t_end
    else:
        assert summary["t_end"] == pytest.approx(case_t_end, rel=1e-12)


def test_refuses_to_overwrite_a_finished_run(tmp_path):
    path = ROOT / "cases" / "verification" / "free-slip-layer.toml"
    out = tmp_path / "run"
    args = ["run", str(path), "--out", str(out), "--quiet", "--set", "time.end=0.002"]
    assert main(args) == 0
    assert main(args) == 2
    assert main(args + ["--force"]) == 0


def _fields(**change):
    mb = {k: 0.0 for k in MASS_BALANCE_KEYS}
    fields = {k: 0 for k in SUMMARY_KEYS}
    fields.update(status="finished", solver="fd-mac", scheme="s", timings_s={},
                  mass_balance=mb)
    fields.update(change)
    return {k: v for k, v in fields.items() if v is not None}


def test_make_summary_checks_the_keys():
    s = make_summary(**_fields(markers=3, details={"nx": 4}))
    assert tuple(s)[:len(SUMMARY_KEYS)] == SUMMARY_KEYS and s["details"] == {"nx": 4}
    with pytest.raises(SummaryError, match="missing key 'dt_min'"):
        make_summary(**_fields(dt_min=None))
    with pytest.raises(SummaryError, match="unknown key 'nx'"):
        make_summary(**_fields(nx=4))
    with pytest.raises(SummaryError, match="missing key .mass_balance.outflow."):
        make_summary(**_fields(mass_balance={"inflow": 0.0}))
    with pytest.raises(SummaryError, match="scheme must be a string"):
        make_summary(**_fields(scheme={"grid": "MAC"}))
    with pytest.raises(SummaryError, match="status 'done'"):
        make_summary(**_fields(status="done"))


def test_run_directory_errors_name_the_file(tmp_path):
    with pytest.raises(NotARunError, match="no such directory"):
        RunDirectory(tmp_path / "nowhere")
    with pytest.raises(NotARunError, match="no case.toml"):
        read_run(tmp_path)
    (tmp_path / "case.toml").write_text("[case]\nname = 'x'\n")
    run = RunDirectory(tmp_path)
    with pytest.raises(NotARunError, match="profiles.csv: missing"):
        run.profiles
    with pytest.raises(FileNotFoundError, match="summary.json: missing"):
        run.summary
    assert run.status is None and not run.finished and not run.has_fields
    with pytest.raises(RunDirectoryError, match="case.toml"):
        run.case
    (tmp_path / "summary.json").write_text("{")
    with pytest.raises(RunDirectoryError, match="summary.json: not valid JSON"):
        RunDirectory(tmp_path).summary


def test_run_directory_reads_a_run(tmp_path):
    path = ROOT / "cases" / "verification" / "free-slip-layer.toml"
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--set", "time.end=0.002",
                 "--set", "output.every=0.001"]) == 0
    run = read_run(out)
    assert run.finished and run.status == "finished" and run.checkpoint_path.is_file()
    assert run.load_case(["time.end=0.004"]).time.end == 0.004 and run.case.time.end == 0.002
    last = run.rows_at("profiles")
    assert set(last["t"]) == {run.profiles["t"].max()}
    first = run.rows_at("profiles", 0.0)
    assert set(first["t"]) == {0.0} and len(first["x"]) == len(last["x"])
