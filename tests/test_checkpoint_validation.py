"""A checkpoint is checked against the directory it resumes, not only against the case: one
of another run, out-of-range counts, times and loop counters, arrays of the wrong kind, a
tree too deep, an oversized or compressed meta.json are each refused in one line with exit
code 2 before anything in the directory changes (docs/outputs.md)."""
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from femchute.cli import main

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "stick-layer.toml"
ARGS = [str(LAYER), "--quiet", "--set", "discretisation.solver='superlu'",
        "--set", "output.every=0.01"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def snapshot(out: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def run(out: Path, end="0.03", *extra) -> Path:
    assert main(["run", *ARGS, "--out", str(out), "--set", f"time.end={end}", *extra]) == 0
    return out


def resume(out: Path, end="0.05") -> tuple[int, str]:
    """--resume in a subprocess (a checkpoint that makes the loop hang fails by timeout)."""
    r = subprocess.run([sys.executable, "-m", "femchute.cli", "run", "--resume", str(out),
                        "--quiet", "--set", f"time.end={end}"], env=ENV, capture_output=True,
                       text=True, timeout=120)
    return r.returncode, r.stderr


def members(path: Path) -> dict:
    with zipfile.ZipFile(path) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def write_members(path: Path, items: dict, compress: dict | None = None) -> None:
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in items.items():
            zf.writestr(name, data, compress_type=(compress or {}).get(name,
                                                                       zipfile.ZIP_STORED))


def change_meta(path: Path, change) -> None:
    items = members(path)
    meta = json.loads(items["meta.json"])
    change(meta)
    items["meta.json"] = json.dumps(meta).encode()
    write_members(path, items)


def npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return run(tmp_path_factory.mktemp("ck") / "base")


@pytest.fixture
def damaged(base, tmp_path):
    """A copy of the base run, and a function that checks a resume of it is refused."""
    import shutil
    out = tmp_path / "run"
    shutil.copytree(base, out)

    def refused(expect: str):
        before = snapshot(out)
        code, err = resume(out)
        assert code == 2, err
        assert expect in one_line(err)
        assert snapshot(out) == before
    return out, refused


def _set(key, value):
    def change(meta):
        meta[key] = value
    return change


def _loop(key, value):
    def change(meta):
        meta["loop"]["outputs"][key] = value
    return change


@pytest.mark.parametrize("change,expect", [
    (_set("fields_written", -1), "fields_written"),
    (_set("fields_written", 99), "fields_written"),
    (_set("t", float("nan")), "not a finite time"),
    (_set("t", -1.0), "not a finite time"),
    (_set("steps", -3), "steps"),
    (_set("t", 0.0123), "differs"),
    (_loop("index", -5), "outputs schedule"),
    (_loop("index", 10 ** 6), "outputs schedule"),
    (_loop("interval", 0.0), "outputs schedule"),
    (_loop("index", 1.5), "outputs schedule"),
], ids=["fields-negative", "fields-beyond", "t-nan", "t-negative",
        "steps-negative", "t-not-the-state's", "k-negative", "k-far", "interval-zero",
        "k-float"])
def test_out_of_range_positions_are_refused_before_anything_changes(damaged, change, expect):
    out, refused = damaged
    change_meta(out / "checkpoint.npz", change)
    refused(expect)


def test_a_stop_that_is_no_stop_is_refused(damaged):
    """stopped_by (time.stop_kinetic_energy: the run stays stopped at its checkpoint) is
    None or "kinetic_energy"."""
    out, refused = damaged

    def change(meta):
        meta["tree"]["dict"]["sim"]["dict"]["stopped_by"] = "forever"
    change_meta(out / "checkpoint.npz", change)
    refused("stopped_by")


def test_fields_written_beyond_what_fields_h5_holds_is_refused(damaged):
    out, refused = damaged
    # 3 output times so far in the tables: claim 4 field steps after cutting the .h5 to 2
    import h5py
    with h5py.File(out / "fields.h5", "r+") as f:
        f.attrs["femchute_slots"] = 2
        f["times"][2:] = np.nan
    change_meta(out / "checkpoint.npz", _set("fields_written", 4))
    refused("fields_written")


@pytest.mark.parametrize("member,array,expect", [
    ("sim/x.npy", "int", "sim/x"),
    ("sim/x.npy", "2d", "sim/x"),
    ("sim/active_cells.npy", "float", "sim/active_cells"),
])
def test_arrays_of_the_wrong_dtype_or_shape_are_refused(damaged, member, array, expect):
    out, refused = damaged
    path = out / "checkpoint.npz"
    items = members(path)
    a = np.load(io.BytesIO(items[member]), allow_pickle=False)
    bad = {"int": a.astype(np.int32), "2d": np.stack([a, a], axis=1),
           "float": a.astype(float)}[array]
    items[member] = npy(bad)
    write_members(path, items)
    refused(expect)


def test_a_tree_too_deep_is_refused(damaged):
    out, refused = damaged
    path = out / "checkpoint.npz"
    items = members(path)
    meta = json.loads(items["meta.json"])
    deep = '{"list": [' * 5000 + "1" + "]}" * 5000
    text = json.dumps(meta).replace('"tree": {', '"deep": ' + deep + ', "tree": {', 1)
    items["meta.json"] = text.encode()
    write_members(path, items)
    refused("checkpoint.npz")


def test_a_deep_state_node_is_refused(damaged):
    out, refused = damaged

    def deepen(meta):
        node = 1
        for _ in range(200):
            node = {"list": [node]}
        meta["tree"]["dict"]["sim"]["dict"]["timings"] = node
    change_meta(out / "checkpoint.npz", deepen)
    refused("nested deeper")


def test_a_compressed_or_huge_meta_json_is_refused_before_it_is_inflated(damaged):
    out, refused = damaged
    path = out / "checkpoint.npz"
    items = members(path)
    meta = json.loads(items["meta.json"])
    padded = json.dumps(meta).encode()[:-1] + b" " * (64 << 20) + b"}"
    items["meta.json"] = padded
    write_members(path, items, compress={"meta.json": zipfile.ZIP_DEFLATED})
    assert path.stat().st_size < 2 << 20          # a small file that would inflate to 64 MB
    refused("meta.json")


def test_a_checkpoint_of_another_run_of_the_same_case_is_refused(base, tmp_path):
    other = run(tmp_path / "other", "0.03", "--set", "output.every=0.015")
    mine = run(tmp_path / "mine", "0.03")
    (mine / "checkpoint.npz").write_bytes((other / "checkpoint.npz").read_bytes())
    before = snapshot(mine)
    code, err = resume(mine)
    assert code == 2 and "another run" in one_line(err)
    assert snapshot(mine) == before


def test_the_wall_time_of_a_resumed_run_is_the_whole_runs(tmp_path):
    out = run(tmp_path / "run", "0.05")
    first = json.loads((out / "summary.json").read_text())["wall_time_s"]
    code, err = resume(out, "0.06")
    assert code == 0, err
    whole = json.loads((out / "summary.json").read_text())["wall_time_s"]
    assert whole > first
