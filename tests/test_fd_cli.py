"""FD reference: command line, output files and a short chute run (mass balance)."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from femchute.cases import load_case
from femchute.rundir import (PROFILE_COLUMNS, STATION_COLUMNS, TIMESERIES_COLUMNS, check_summary,
                         read_csv)
from verification import run_fd

ROOT = Path(__file__).resolve().parents[1]


def test_cli_layer_writes_contract_files(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "verification", "fd",
                        str(ROOT / "cases/verification/fd-layer-coulomb.toml"),
                        "--set", "time.end=0.02", "--set", "output.every=0.01",
                        "--out", str(out), "--quiet"], cwd=ROOT, capture_output=True,
                       text=True, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert r.returncode == 0, r.stderr
    for name in ("case.toml", "summary.json", "profiles.csv", "stations.csv",
                 "timeseries.csv", "fields.xdmf", "fields.h5"):
        assert (out / name).exists(), name
    s = json.loads((out / "summary.json").read_text())
    check_summary(s)                     # the FEM's schema, FD-specific keys under details
    assert s["status"] == "finished" and s["solver"] == "fd-mac"
    dt = s["details"]["dt"]
    assert dt["viscous_bound"] > 0 and s["dt_max"] <= dt["viscous_bound"]
    assert 0 < s["dt_min"] <= s["dt_max"]
    assert s["bed_law"] == "coulomb (paper)" and s["kind"] == "layer"
    assert s["t_end_hat"] == pytest.approx(0.02 / math.sqrt(0.1 / 9.81), rel=1e-12)
    assert s["mass_balance"]["error"] == 0.0
    assert tuple(read_csv(out / "profiles.csv")) == PROFILE_COLUMNS
    assert tuple(read_csv(out / "stations.csv")) == STATION_COLUMNS
    assert tuple(read_csv(out / "timeseries.csv")) == TIMESERIES_COLUMNS
    prof = read_csv(out / "profiles.csv")
    assert np.allclose(prof["h"], 0.05)
    assert sorted(set(prof["t"])) == pytest.approx([0.0, 0.01, 0.02])


def test_cli_bad_key_is_an_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "verification", "fd",
                        str(ROOT / "cases/verification/fd-layer-coulomb.toml"),
                        "--set", "mesh.nxx=3", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert r.returncode == 2 and "mesh.nxx" in r.stderr


@pytest.mark.parametrize("law", ["no-slip", "coulomb"])
def test_short_chute_mass_balance(tmp_path, law):
    # markers carry the material: volume + pending inflow + outflow = U h_in t up to the
    # round-off of summing ~1e3 marker areas (1e-12 relative)
    case = load_case(ROOT / "cases/paper/coulomb-d25-coarse.toml",
                     ["mesh.nx=20", "mesh.nz=5", "time.end=0.06", "output.every=0.03",
                      f"basal.law=\"{law}\"", "output.fields=false"])
    s = run_fd(case, tmp_path / law, quiet=True)
    assert s["status"] == "finished"
    check_summary(s)
    mb = s["mass_balance"]
    # error = inflow - outflow - in domain is the inflow not yet emitted (pending); with it
    # the balance closes (residual, the timeseries.csv mass_error)
    assert abs(mb["residual"]) <= 1e-12 * mb["inflow"]
    assert mb["error"] == pytest.approx(mb["pending"], abs=1e-12 * mb["inflow"])
    assert mb["in_domain"] > 0.5 * mb["inflow"]
    series = read_csv(tmp_path / law / "timeseries.csv")
    assert series["mass_error"][-1] == mb["residual"]
    prof = read_csv(tmp_path / law / "profiles.csv")
    last = prof["t"] == prof["t"].max()
    assert np.nanmax(prof["h"][last]) > 0.05


@pytest.mark.parametrize("case, message", [
    ("cases/verification/voellmy-layer.toml", "basal.law = 'voellmy'"),
    ("cases/verification/bagnold-layer.toml", "material.rheology = 'mu-i'"),
    ("cases/release/still-pool.toml", "case.kind = 'release'"),
])
def test_fd_reference_refuses_what_it_does_not_implement(case, message, capsys):
    """The FD reference is the paper's scheme: other rheologies, bed laws and kinds get a
    one-line error and exit 2 instead of a traceback or a silent substitute."""
    from verification.cli import main as fd_main
    assert fd_main(["fd", str(ROOT / case)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
