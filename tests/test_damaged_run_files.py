"""Damaged run files (empty, cut, header-only or non-UTF-8 tables; a cut fields.xdmf; a
fields.h5 that is garbage or cut) make ``femchute plot``, ``plot --animate`` and ``femchute
converge`` exit with code 2 and one line naming the file; ``converge`` never analyses a level
that was cut short or did not finish (docs/outputs.md)."""
import json
import os
import shutil
from pathlib import Path

import pytest

from femchute.cli import main

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "stick-layer.toml"
QUICK = ["--set", "time.end=0.02", "--set", "output.every=0.01",
         "--set", "discretisation.solver='superlu'"]
CONVERGE = ["converge", str(LAYER), "--levels", "2", *QUICK]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("damaged") / "study"
    assert main([*CONVERGE, "--out", str(out)]) == 0
    return out


def _cut(data: bytes) -> bytes:
    return data[: len(data) * 2 // 3]


def _header_only(data: bytes) -> bytes:
    return data.split(b"\n")[0] + b"\n"


def _non_utf8(data: bytes) -> bytes:
    return data[:100] + b"\xff\xfe" + data[100:]


def _last_output_dropped(data: bytes) -> bytes:
    """profiles.csv without the rows of its last output time (cut at a line end)."""
    lines = data.decode().splitlines(keepends=True)
    last = lines[-1].split(",")[0]
    return "".join(line for line in lines if line.split(",")[0] != last).encode()


DAMAGES = {"empty": lambda d: b"", "cut": _cut, "header-only": _header_only,
           "non-utf8": _non_utf8, "garbage": lambda d: os.urandom(4000)}
CASES = ([(f, how, cmd) for f in ("profiles.csv", "timeseries.csv", "stations.csv")
          for how in ("empty", "cut", "header-only", "non-utf8")
          for cmd in ("plot", "converge")
          if not (f == "stations.csv" and (how == "header-only" or cmd == "converge"))]
         + [("profiles.csv", how, "animate") for how in ("empty", "cut", "header-only",
                                                        "non-utf8")]
         + [(f, how, cmd) for f, hows in (("fields.xdmf", ("empty", "cut")),
                                          ("fields.h5", ("garbage", "cut")))
            for how in hows for cmd in ("plot", "animate")])


@pytest.mark.parametrize("name,how,command", CASES,
                         ids=[f"{c}-{f}-{h}" for f, h, c in CASES])
def test_a_damaged_run_file_is_named_in_one_line_with_exit_code_2(study, tmp_path, capsys,
                                                                  name, how, command):
    copy = tmp_path / "study"
    shutil.copytree(study, copy)
    path = copy / "level-1" / name
    path.write_bytes(DAMAGES[how](path.read_bytes()))
    capsys.readouterr()
    if command == "plot":
        code = main(["plot", str(copy / "level-1"), "--out", str(tmp_path / "figs")])
    elif command == "animate":
        code = main(["plot", "--animate", str(copy / "level-1"), "--out",
                     str(tmp_path / "a.gif")])
        assert not (tmp_path / "a.gif").exists()
    else:
        code = main([*CONVERGE, "--out", str(copy)])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err and "unexpected" not in err, err
    assert str(path) in lines[0], err


def test_converge_does_not_analyse_a_level_cut_at_a_line_end(study, tmp_path, capsys):
    copy = tmp_path / "study"
    shutil.copytree(study, copy)
    for f in ("convergence.csv", "levels.csv"):
        (copy / f).unlink()
    path = copy / "level-1" / "profiles.csv"
    path.write_bytes(_last_output_dropped(path.read_bytes()))
    capsys.readouterr()
    assert main([*CONVERGE, "--out", str(copy)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "cut short" in err, err
    assert not (copy / "convergence.csv").exists()


def test_converge_does_not_analyse_a_level_that_did_not_finish(study, tmp_path):
    from femchute.convergence import LevelNotFinished, analyse_levels
    copy = tmp_path / "study"
    shutil.copytree(study, copy)
    s = copy / "level-1" / "summary.json"
    summary = json.loads(s.read_text())
    summary.update(status="failed", message="Courant number 3 > 1")
    s.write_text(json.dumps(summary))
    with pytest.raises(LevelNotFinished, match=r"level 1 .* did not finish .*'failed'"):
        analyse_levels([(copy / "level-0", 6, 2), (copy / "level-1", 12, 4)])
