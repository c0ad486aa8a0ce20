"""Sweeps, convergence studies and the FD reference: the work estimate guards each before
anything runs and counts every key that scales the work; a second sweep into one directory is
refused; a finished variant is reused only when its resolved case is the one asked for
(docs/outputs.md)."""
import json
from pathlib import Path

import pytest

from femchute.cli import main
from femchute.estimate import estimate
from femchute.cases import load_case
from femchute.rundir_lock import RunLock

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "stick-layer.toml"
FD_LAYER = ROOT / "cases" / "verification" / "fd-layer-coulomb.toml"
QUICK = ["--set", "time.end=0.01", "--set", "output.every=0.01",
         "--set", "discretisation.solver='superlu'"]


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_the_estimate_counts_every_key_that_scales_the_work():
    base = load_case(LAYER)
    e0 = estimate(base)
    assert estimate(load_case(LAYER, ["time.picard_iterations=3"])).solves == 3 * e0.solves
    assert estimate(load_case(LAYER, ["output.points_per_depth=42"])).station_rows == \
        2 * e0.station_rows
    disc = load_case(LAYER, ["discretisation.scheme='q2-p1disc'"])
    m = base.mesh
    # Q2-P1disc: 3 pressure dofs per cell; Q2-Q1: one per vertex (the estimate counts a
    # non-periodic grid)
    assert estimate(disc).unknowns - e0.unknowns == 3 * m.nx * m.nz - (m.nx + 1) * (m.nz + 1)


@pytest.mark.parametrize("command", ["sweep", "converge", "fd"])
def test_every_entry_point_refuses_absurd_work_before_running(tmp_path, capsys, command):
    out = tmp_path / "out"
    huge = ["--set", "output.points_per_depth=100000000"]
    if command == "fd":
        import subprocess
        import sys
        r = subprocess.run([sys.executable, "-m", "verification", "fd", str(FD_LAYER),
                            "--out", str(out), "--quiet", *huge], capture_output=True,
                           text=True, timeout=120, env={"PYTHONPATH": str(ROOT), "PATH": ""})
        code, err = r.returncode, r.stderr
    else:
        extra = (["--vary", "basal.friction_angle_deg=20,25"] if command == "sweep"
                 else ["--levels", "2"])
        code = main([command, str(LAYER), *extra, "--out", str(out), *QUICK, *huge])
        err = capsys.readouterr().err
    assert code == 2 and "station_rows" in one_line(err)
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("ratio", ["nan", "inf", "1e308", "1.01"])
def test_converge_refuses_a_bad_ratio_before_any_level_runs(tmp_path, capsys, ratio):
    out = tmp_path / "conv"
    code = main(["converge", str(LAYER), "--levels", "2", "--ratio", ratio, "--out",
                 str(out), *QUICK])
    assert code == 2 and "--ratio" in one_line(capsys.readouterr().err)
    assert not out.exists() or not any(out.iterdir())


def test_a_second_sweep_into_one_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "sweep"
    out.mkdir()
    with RunLock(out, name="sweep.lock", what="femchute sweep"):
        code = main(["sweep", str(LAYER), "--vary", "basal.friction_angle_deg=20", "--out",
                     str(out), "--workers", "1", *QUICK])
        assert code == 2 and "in use by another femchute sweep" in \
            one_line(capsys.readouterr().err)
    assert not (out / "sweep.csv").exists()


def test_a_finished_variant_of_another_case_is_not_reported_as_the_new_result(tmp_path,
                                                                             capsys):
    out = tmp_path / "sweep"
    args = ["sweep", str(LAYER), "--vary", "basal.friction_angle_deg=20", "--out", str(out),
            "--workers", "1", *QUICK]
    assert main(args) == 0
    first = (out / "sweep.csv").read_text()
    variant = next(p for p in out.iterdir() if p.is_dir())
    before = (variant / "summary.json").read_text()
    capsys.readouterr()
    assert main(args + ["--set", "material.viscosity=0.5", "--set", "time.end=0.02"]) == 1
    captured = capsys.readouterr()
    assert "another case" in captured.out + captured.err
    assert (variant / "summary.json").read_text() == before          # kept, not replaced
    assert (out / "sweep.csv").read_text() != first
    row = (out / "sweep.csv").read_text().splitlines()[1]
    assert "finished" not in row.split(",")
    assert main(args) == 0                                   # the same case: reused
    assert json.loads((variant / "summary.json").read_text())["status"] == "finished"
