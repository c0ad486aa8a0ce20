"""``femchute plot`` writes only below ``--out``, one file per run even when runs share a case
or directory name, and an interrupted figure or animation leaves no file that looks complete
(docs/outputs.md)."""
import json
import os
from pathlib import Path

import pytest

from femchute.cli import main

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "stick-layer.toml"


def _run(out: Path, name: str) -> Path:
    case = out.parent / f"{out.name}.toml"
    case.write_text(LAYER.read_text().replace('name = "stick-layer"',
                                              f"name = {json.dumps(name)}"))
    assert main(["run", str(case), "--quiet", "--out", str(out), "--set", "time.end=0.02",
                 "--set", "output.every=0.01", "--set", "discretisation.solver='superlu'"]) \
        == 0
    return out


def files(root: Path) -> set:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    base = tmp_path_factory.mktemp("plots")
    (base / "a").mkdir()
    (base / "b").mkdir()
    return base, _run(base / "a" / "run", "same"), _run(base / "b" / "run", "same")


def test_a_case_name_cannot_take_a_figure_out_of_out(tmp_path, capsys):
    deep = tmp_path / "w1" / "w2" / "w3"
    deep.mkdir(parents=True)
    run = _run(deep / "run", "x/../../../../escaped")
    before = files(tmp_path)
    figs = deep / "figs"
    assert main(["plot", str(run), "--out", str(figs)]) == 0
    new = files(tmp_path) - before
    assert new and all(p.startswith("w1/w2/w3/figs/") for p in new), new
    assert any("snapshots" in p for p in new)


def test_two_runs_with_one_case_name_get_two_snapshot_files(twins, tmp_path, capsys):
    _, a, b = twins
    assert main(["plot", str(a), str(b), "--out", str(tmp_path)]) == 0
    snaps = sorted(p.name for p in tmp_path.glob("*snapshots*"))
    assert len(snaps) == 2, snaps


def test_two_runs_with_one_directory_name_get_two_animations(twins, tmp_path, capsys):
    _, a, b = twins
    assert main(["plot", "--animate", str(a), str(b), "--out", str(tmp_path)]) == 0
    gifs = sorted(p.name for p in tmp_path.glob("*.gif"))
    assert len(gifs) == 2, gifs


def test_an_interrupted_animation_leaves_no_gif(twins, tmp_path, monkeypatch):
    from matplotlib.animation import PillowWriter
    _, a, _ = twins
    calls = {"n": 0}
    real = PillowWriter.grab_frame

    def interrupted(self, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(self, **kw)
    monkeypatch.setattr(PillowWriter, "grab_frame", interrupted)
    from femchute.plots import animate
    with pytest.raises(KeyboardInterrupt):
        animate(a, tmp_path / "movie.gif")
    assert os.listdir(tmp_path) == []


def test_an_interrupted_figure_leaves_no_png(twins, tmp_path, monkeypatch):
    from matplotlib.figure import Figure
    _, a, _ = twins
    real = Figure.savefig

    def interrupted(self, fname, **kw):
        real(self, fname, **kw)                # the file is written, then Ctrl-C
        raise KeyboardInterrupt
    monkeypatch.setattr(Figure, "savefig", interrupted)
    from femchute.plots import snapshots
    with pytest.raises(KeyboardInterrupt):
        snapshots(a, tmp_path / "snap.png")
    assert os.listdir(tmp_path) == []
