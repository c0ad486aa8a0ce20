"""The case's own time scale (femchute.scales.case_time_scale): a release falls over
√(H0/g), H0 = initial.depth (the collapse literature's t* = t√(g/H0)); a chute runs over the
paper's T = √(L/g).  The progress line, the closing line and summary.json use it."""
import math
from pathlib import Path

import pytest

from femchute.cases import load_case
from femchute.scales import case_time_scale

CASES = Path(__file__).resolve().parents[1] / "cases"


def test_a_release_uses_its_initial_depth_and_a_chute_its_length():
    case = load_case(CASES / "release" / "column-collapse.toml")
    T, name = case_time_scale(case)
    assert name == "t*" and T == pytest.approx(math.sqrt(case.initial.depth / 9.81), rel=1e-15)
    case = load_case(CASES / "paper" / "no-slip-coarse.toml")
    T, name = case_time_scale(case)
    assert name == "t/T" and T == pytest.approx(math.sqrt(1.0 / 9.81), rel=1e-15)


def test_the_summary_and_the_progress_line_carry_it(tmp_path, capsys):
    import json

    from femchute.cli import main
    assert main(["run", str(CASES / "release" / "column-collapse.toml"), "--out",
                 str(tmp_path / "run"), "--set", "time.end=0.02"]) == 0
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["time_scale_s"] == pytest.approx(math.sqrt(0.1 / 9.81), rel=1e-12)
    assert s["t_end_scaled"] == pytest.approx(0.02 / s["time_scale_s"], rel=1e-12)
    out = capsys.readouterr()
    assert "t* = 0.198" in out.out and "t* = " in out.err
