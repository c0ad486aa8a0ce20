"""Every command answers an error in one line with femchute's exit codes: usage errors,
extreme numbers, deeply nested values, the FD reference's errors and Ctrl-C; case strings
with control characters round-trip through case.toml; a case can come from a pipe
(docs/outputs.md)."""
import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from femchute.cli import main
from femchute.rundir import RunDirectory

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "stick-layer.toml"
FD_LAYER = ROOT / "cases" / "verification" / "fd-layer-coulomb.toml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("argv", [["run", "--bogus"], ["plot"], ["frobnicate"],
                                  ["sweep", str(LAYER)], ["converge", str(LAYER)]])
def test_usage_errors_are_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert one_line(capsys.readouterr().err).startswith("femchute")


@pytest.mark.parametrize("override", ["initial.velocity=1e308", "time.end=1e308",
                                      "time.cfl=5e-324"])
def test_extreme_numbers_give_the_estimates_refusal_in_short_numbers(override, capsys):
    assert main(["check", str(LAYER), "--set", override]) == 2
    line = one_line(capsys.readouterr().err)
    assert "too large to run by accident" in line and len(line) < 400, line


def test_a_deeply_nested_value_is_a_one_line_refusal(tmp_path, capsys):
    case = tmp_path / "deep.toml"
    case.write_text(LAYER.read_text() + "\n[extra]\nv = " + "[" * 5000 + "]" * 5000 + "\n")
    assert main(["check", str(case)]) == 2
    assert "nested too deeply" in one_line(capsys.readouterr().err)
    assert main(["check", str(LAYER), "--set", "case.description=" + "[" * 5000]) == 2
    assert "nested too deeply" in one_line(capsys.readouterr().err)


@pytest.mark.parametrize("text", ["two\nlines", "bell\x07del\x7f", "cr\rnul\x00"])
def test_case_strings_with_control_characters_round_trip(tmp_path, capsys, text):
    out = tmp_path / "run"
    assert main(["run", str(LAYER), "--quiet", "--out", str(out), "--set",
                 "time.end=0.01", "--set", "output.every=0.01",
                 "--set", f"case.description={json.dumps(text)}"]) == 0
    written = tomllib.loads((out / "case.toml").read_text())
    assert written["case"]["description"] == text
    assert RunDirectory(out).case.case.description == text
    assert main(["run", "--resume", str(out), "--quiet", "--set", "time.end=0.02"]) == 0


def test_a_case_path_with_a_newline_gives_a_case_toml_that_parses(tmp_path, capsys):
    odd = tmp_path / "odd\nname.toml"
    odd.write_text(LAYER.read_text())
    out = tmp_path / "run"
    assert main(["run", str(odd), "--quiet", "--out", str(out), "--set", "time.end=0.01",
                 "--set", "output.every=0.01"]) == 0
    tomllib.loads((out / "case.toml").read_text())
    assert main(["run", "--resume", str(out), "--quiet", "--set", "time.end=0.02"]) == 0


def test_a_case_from_a_pipe_works(tmp_path):
    r = subprocess.run([sys.executable, "-m", "femchute.cli", "check", "/dev/stdin"],
                       input=LAYER.read_text(), capture_output=True, text=True, env=ENV,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "# estimate:" in r.stdout


def _fd(*args, **kw):
    return subprocess.run([sys.executable, "-m", "verification", *map(str, args)],
                          capture_output=True, text=True, env=ENV, timeout=300, **kw)


@pytest.mark.parametrize("args,code,expect", [
    (["fd"], 2, "required"),
    (["compare", str(FD_LAYER), "--refine", "-3"], 2, "--refine"),
    (["fd", str(FD_LAYER), "--out", "/proc/femchute-not-here"], 2, "femchute-not-here"),
])
def test_the_fd_reference_errors_are_one_line_with_femchutes_codes(args, code, expect):
    r = _fd(*args)
    assert r.returncode == code and expect in one_line(r.stderr), r.stderr


def test_the_fd_reference_interrupted_is_one_line_and_130(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "verification", "fd", str(FD_LAYER),
                             "--out", str(tmp_path / "fd"), "--quiet", "--set",
                             "time.end=50"], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (tmp_path / "fd" / "summary.json").exists():
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in one_line(err)
    assert json.loads((tmp_path / "fd" / "summary.json").read_text())["status"] == \
        "interrupted"
