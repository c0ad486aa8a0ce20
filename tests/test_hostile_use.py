"""Probes of a hostile or unlucky user (docs/outputs.md): two writers racing for one
run directory, kill -9 at many points of a run and of a resume, crafted and foreign
checkpoints, edited case files, unwritable and file-shaped output paths, a full disk, case
names that escape the output root, files that are not UTF-8, Ctrl-C at start-up and twice in
a step, --force, absurd work.  Each gives one line on stderr and the documented exit code.

The probes run on tiny cases (the stick-bed layer, a short coarse chute); the ones that need a
real process (races, kills, signals) start ``python -m femchute.cli`` from this tree.
"""
import errno
import json
import os
import pickle
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from femchute.checkpoint import read_checkpoint
from femchute.cli import main
from femchute.loop import SimulationError, TimeInterval, TimeLoop
from femchute.rundir_lock import RunLock

ROOT = Path(__file__).resolve().parents[1]
COARSE = ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"
LAYER = ROOT / "cases" / "verification" / "stick-layer.toml"
TABLES = ("profiles.csv", "stations.csv", "timeseries.csv")
SUPERLU = ["--set", "discretisation.solver='superlu'"]
#: the layer with 11 output times (t = 0, 0.01, ..., 0.1): many points to kill at
LAYER_ARGS = [str(LAYER), "--quiet", "--set", "output.every=0.01", *SUPERLU]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}


def one_line(err: str) -> str:
    """The single line of an error output (asserts there is one and no traceback)."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def femchute(*args, hook: str = "", **kw) -> subprocess.Popen:
    """``python -m femchute.cli ARGS`` in a subprocess (``hook``: Python run first)."""
    code = f"import sys\n{hook}\nfrom femchute.cli import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.Popen([sys.executable, "-c", code, *map(str, args)], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def finish(proc, timeout=120) -> tuple[int, str]:
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


def wait_for(predicate, timeout=60.0):
    deadline = time.time() + timeout
    while not predicate():
        assert time.time() < deadline, "timed out"
        time.sleep(0.02)


def lock_pid(out: Path):
    try:
        return int((out / "run.lock").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def field_steps(out: Path) -> list[tuple[float, np.ndarray]]:
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as r:
        r.read_points_cells()
        steps = []
        for k in range(r.num_steps):
            t, pd, _ = r.read_data(k)
            steps.append((t, pd["u"]))
    return steps


def assert_same_run(out: Path, ref: Path) -> None:
    """Byte-identical tables and the same field steps (times and u) as the reference run;
    no temporary file left."""
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    for name in TABLES:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    a, b = field_steps(out), field_steps(ref)
    assert [t for t, _ in a] == [t for t, _ in b]
    assert all(np.array_equal(u, v) for (_, u), (_, v) in zip(a, b))


@pytest.fixture(scope="module")
def layer_ref(tmp_path_factory):
    """An uninterrupted run of the layer: what every interrupted and resumed run must equal."""
    out = tmp_path_factory.mktemp("ref") / "layer"
    assert main(["run", *LAYER_ARGS, "--out", str(out)]) == 0
    return out


# ------------------------------------------------------------------------ one writer
def test_two_writers_started_together_one_is_refused(tmp_path):
    out = tmp_path / "run"
    procs = [femchute("run", *LAYER_ARGS, "--out", out) for _ in range(2)]
    results = sorted(finish(p) for p in procs)
    (ok, _), (refused, err) = results
    assert (ok, refused) == (0, 2), results
    assert "in use by another femchute run" in one_line(err) or \
        "already holds a run" in one_line(err)
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"
    assert len(field_steps(out)) == 11 and not (out / "run.lock").exists()


def test_a_second_writer_and_a_second_resume_are_refused_naming_the_holder(tmp_path):
    out = tmp_path / "run"
    first = femchute("run", COARSE, "--out", out, "--quiet", *SUPERLU)
    wait_for(lambda: lock_pid(out) == first.pid)
    code, err = finish(femchute("run", COARSE, "--out", out, "--quiet", "--force"))
    assert code == 2 and f"pid {first.pid}" in one_line(err)
    first.send_signal(signal.SIGINT)
    assert finish(first)[0] in (0, 130)             # 0: it had finished meanwhile
    resumed = femchute("run", "--resume", out, "--quiet")
    wait_for(lambda: lock_pid(out) == resumed.pid)
    code, err = finish(femchute("run", "--resume", out, "--quiet"))
    assert code == 2 and f"pid {resumed.pid}" in one_line(err)
    resumed.send_signal(signal.SIGINT)
    assert finish(resumed)[0] in (0, 130)
    meta, _ = read_checkpoint(out / "checkpoint.npz")
    assert len(field_steps(out)) == meta["fields_written"] and not (out / "run.lock").exists()


def test_a_lock_held_in_this_process_refuses_a_run_and_a_stale_lock_is_taken_over(
        tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    with RunLock(out):
        assert main(["run", *LAYER_ARGS, "--out", str(out)]) == 2
        assert f"pid {os.getpid()}" in one_line(capsys.readouterr().err)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / "run.lock").write_text(f"{dead.pid} {os.uname().nodename}\n")
    assert main(["run", *LAYER_ARGS, "--out", str(out)]) == 0
    assert f"stale lock taken over t=0 s step=0 pid={dead.pid}" in (out / "run.log").read_text()
    assert not (out / "run.lock").exists()


# --------------------------------------------------------------------- kill -9 anywhere
#: hooks that kill the process (SIGKILL) at the n-th call of a function of the run (before
#: or after it; ``only``: count only the calls whose first argument's name starts so)
KILL = """
import os, signal
def _kill_at(owner, name, n, after=False, only=None):
    real = getattr(owner, name)
    calls = [0]
    def wrapped(*a, **k):
        counted = only is None or os.path.basename(str(a[-1])).startswith(only)
        calls[0] += counted
        if counted and calls[0] == n and not after:
            os.kill(os.getpid(), signal.SIGKILL)
        out = real(*a, **k)
        if counted and calls[0] == n:
            os.kill(os.getpid(), signal.SIGKILL)
        return out
    setattr(owner, name, wrapped)
import h5py, femchute.rundir
"""
FLUSH = "_kill_at(h5py.File, 'flush', {}, after=True)"          # a fields step flushed
CHECKPOINT = "_kill_at(os, 'replace', {}, only='checkpoint.')"  # written, not yet renamed
TABLE = "_kill_at(femchute.rundir.Table, 'write', {})"              # an output's tables
KILL_POINTS = {
    "start-up": FLUSH.format(1),                 # the first fields step, before a checkpoint
    "in-a-fields-step": FLUSH.format(5),         # flushed, not yet listed in fields.xdmf
    "in-a-checkpoint": CHECKPOINT.format(3),
    "after-a-checkpoint": "_kill_at(os, 'replace', 4, after=True, only='checkpoint.')",
    "between-tables": TABLE.format(20),
}


@pytest.mark.parametrize("point", KILL_POINTS)
def test_kill_9_during_a_run_then_resume_completes_every_field_step(tmp_path, layer_ref,
                                                                    point):
    out = tmp_path / "run"
    code, err = finish(femchute("run", *LAYER_ARGS, "--out", out,
                                hook=KILL + KILL_POINTS[point]))
    assert code == -signal.SIGKILL, err
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert_same_run(out, layer_ref)


RESUME_KILL_POINTS = {"resume-fields-1": FLUSH.format(1), "resume-fields-3": FLUSH.format(3),
                      "resume-tables": TABLE.format(2), "resume-checkpoint": CHECKPOINT.format(2)}


@pytest.mark.parametrize("point", RESUME_KILL_POINTS)
def test_kill_9_during_a_resume_then_resume_again(tmp_path, layer_ref, point):
    out = tmp_path / "run"
    code, err = finish(femchute("run", *LAYER_ARGS, "--out", out, hook=KILL + FLUSH.format(5)))
    assert code == -signal.SIGKILL, err
    code, err = finish(femchute("run", "--resume", out, "--quiet",
                                hook=KILL + RESUME_KILL_POINTS[point]))
    assert code == -signal.SIGKILL, err
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert_same_run(out, layer_ref)


def test_kill_9_at_random_times_of_a_chute_run_and_its_resumes(tmp_path):
    args = [COARSE, "--quiet", "--set", "time.end=0.2", "--set", "output.every=0.01",
            *SUPERLU]
    ref, out = tmp_path / "ref", tmp_path / "run"
    assert main(["run", *map(str, args), "--out", str(ref)]) == 0
    rng = np.random.default_rng(17)
    proc = femchute("run", *args, "--out", out)
    for k in range(3):
        wait_for(lambda: lock_pid(out) == proc.pid or proc.poll() is not None)
        time.sleep(rng.uniform(0.05, 0.6))
        proc.kill()
        proc.communicate()
        if proc.returncode == 0:
            break
        proc = femchute("run", "--resume", out, "--quiet")
    else:
        assert finish(proc)[0] == 0
    assert_same_run(out, ref)


def test_an_h5_step_in_progress_leaves_the_listed_steps_intact(tmp_path):
    """fields.h5 keeps its structure while a run writes into it: only values change, in
    space no listed step uses (the bytes outside the datasets' values stay as created)."""
    import h5py

    from femchute.rundir import FieldWriter
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    w = FieldWriter(tmp_path, pts, np.array([[0, 1, 2, 3]]), slots=4)
    w.write(0.0, {"u": np.zeros(4)}, {"fluid": np.ones(1)})
    with h5py.File(tmp_path / "fields.h5", "r") as f:
        values = [(f[k].id.get_offset(), f[k].id.get_storage_size()) for k in f]

    def structure():
        data = bytearray((tmp_path / "fields.h5").read_bytes())
        for offset, size in values:
            data[offset:offset + size] = bytes(size)
        return bytes(data)
    before = structure()
    for k in range(1, 4):
        w.write(0.1 * k, {"u": np.full(4, k)}, {"fluid": np.ones(1)})
        assert structure() == before
    w.write(0.4, {"u": np.full(4, 4.0)}, {"fluid": np.ones(1)})     # grows: a new file
    w.close()
    assert [t for t, _ in field_steps(tmp_path)] == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4]
    assert [u[0] for _, u in field_steps(tmp_path)] == [0, 1, 2, 3, 4]


# ------------------------------------------------------------------------- checkpoints
def _layer_run(tmp_path, name="run", *extra):
    out = tmp_path / name
    assert main(["run", *LAYER_ARGS, "--out", str(out), "--set", "time.end=0.05",
                 *extra]) == 0
    return out


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({str(self.marker)!r}, 'w').write('pwned')",))


def test_a_crafted_pickle_checkpoint_is_never_loaded(tmp_path, capsys):
    out = _layer_run(tmp_path)
    marker = tmp_path / "pwned"
    (out / "checkpoint.npz").unlink()
    (out / "checkpoint.pkl").write_bytes(pickle.dumps({"format": 2, "x": _Payload(marker)}))
    capsys.readouterr()
    assert main(["run", "--resume", str(out), "--set", "time.end=0.1"]) == 2
    assert "no checkpoint.npz to resume from" in one_line(capsys.readouterr().err)
    assert not marker.exists()


def test_a_checkpoint_with_a_pickled_array_is_refused_without_running_it(tmp_path, capsys):
    out = _layer_run(tmp_path)
    marker = tmp_path / "pwned"
    path = out / "checkpoint.npz"
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    import io
    buf = io.BytesIO()
    np.save(buf, np.array([_Payload(marker)], dtype=object), allow_pickle=True)
    members["sim/x.npy"] = buf.getvalue()
    with zipfile.ZipFile(path, "w") as zf:
        for n, data in members.items():
            zf.writestr(n, data)
    capsys.readouterr()
    assert main(["run", "--resume", str(out), "--set", "time.end=0.1"]) == 2
    assert "checkpoint.npz" in one_line(capsys.readouterr().err)
    assert not marker.exists()


def _rewrite_meta(path, change):
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    meta = json.loads(members["meta.json"])
    change(meta)
    members["meta.json"] = json.dumps(meta).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for n, data in members.items():
            zf.writestr(n, data)


@pytest.mark.parametrize("damage,expect", [
    ("truncated", "not a readable femchute checkpoint"),
    ("no-tables", "does not fit this case"),
    ("bad-node", "bad node"),
    ("format", "checkpoint format 99"),
    ("version", "was written by femchute 0.0.1"),
    ("later-end", "before the checkpoint's time"),
])
def test_damaged_or_foreign_format_checkpoints_are_refused_in_one_line(tmp_path, capsys,
                                                                      damage, expect):
    out = _layer_run(tmp_path)
    path = out / "checkpoint.npz"
    summary = (out / "summary.json").read_bytes()
    end = "0.1"
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[:500])
    elif damage == "no-tables":
        _rewrite_meta(path, lambda m: m["tree"]["dict"].pop("tables"))
    elif damage == "bad-node":
        _rewrite_meta(path, lambda m: m["tree"]["dict"]["sim"]["dict"].update(x={"eval": 1}))
    elif damage == "format":
        _rewrite_meta(path, lambda m: m.update(format=99))
    elif damage == "version":
        _rewrite_meta(path, lambda m: m.update(femchute_version="0.0.1"))
    else:
        end = "0.02"
    capsys.readouterr()
    assert main(["run", "--resume", str(out), "--set", f"time.end={end}"]) == 2
    assert expect in one_line(capsys.readouterr().err)
    assert (out / "summary.json").read_bytes() == summary      # nothing was touched


def test_a_checkpoint_of_another_case_or_mesh_is_refused_naming_the_key(tmp_path, capsys):
    a = _layer_run(tmp_path, "a")
    b = _layer_run(tmp_path, "b", "--set", "mesh.nz=6")
    c = tmp_path / "c"
    assert main(["run", str(ROOT / "cases" / "verification" / "coulomb-layer.toml"), "--out",
                 str(c), "--quiet", "--set", "time.end=0.01"]) == 0
    (b / "checkpoint.npz").write_bytes((a / "checkpoint.npz").read_bytes())
    (c / "checkpoint.npz").write_bytes((a / "checkpoint.npz").read_bytes())
    capsys.readouterr()
    assert main(["run", "--resume", str(b), "--set", "time.end=0.1"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "belongs to another case: mesh.nz = 8 in the checkpoint, 6" in line
    assert main(["run", "--resume", str(c), "--set", "time.end=0.1"]) == 2
    assert "belongs to another case" in one_line(capsys.readouterr().err)


def test_an_edited_case_toml_is_refused_unless_only_the_end_or_outputs_changed(tmp_path,
                                                                              capsys,
                                                                              layer_ref):
    out = _layer_run(tmp_path)
    toml = (out / "case.toml").read_text()
    (out / "case.toml").write_text(toml.replace("\nviscosity = 0.01", "\nviscosity = 0.02"))
    capsys.readouterr()
    assert main(["run", "--resume", str(out)]) == 2
    assert "material.viscosity" in one_line(capsys.readouterr().err)
    (out / "case.toml").write_text(toml.replace("end = 0.05", "end = 0.1"))
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert_same_run(out, layer_ref)


def test_resume_usage_errors_exit_2(tmp_path, capsys):
    out = _layer_run(tmp_path)
    assert main(["run", "--resume", str(out), "--out", str(tmp_path / "other")]) == 2
    assert "drop --out" in one_line(capsys.readouterr().err)
    (out / "checkpoint.npz").unlink()
    assert main(["run", "--resume", str(out), "--set", "time.end=0.1"]) == 2
    assert "no checkpoint.npz to resume from" in one_line(capsys.readouterr().err)
    assert main(["run", "--resume", str(tmp_path / "nowhere")]) == 2
    assert "not a run directory" in one_line(capsys.readouterr().err)


def test_the_checkpoint_is_plain_data(tmp_path):
    out = _layer_run(tmp_path)
    with zipfile.ZipFile(out / "checkpoint.npz") as zf:
        assert all(n == "meta.json" or n.endswith(".npy") for n in zf.namelist())
    meta, state = read_checkpoint(out / "checkpoint.npz")
    assert meta["format"] == 4 and len(meta["case_sha256"]) == 64
    assert meta["t"] == state["sim"]["t"] == pytest.approx(0.05, abs=1e-12)
    assert meta["fields_written"] == 6 and meta["steps"] == 50
    assert isinstance(state["sim"]["x"], np.ndarray)
    src = "\n".join(p.read_text() for p in (ROOT / "femchute").rglob("*.py"))
    assert "pickle.load" not in src and "allow_pickle=True" not in src


# ------------------------------------------------------------------- paths and the disk
def test_output_paths_that_cannot_be_used_exit_2_in_one_line(tmp_path, capsys, monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("not a directory\n")
    for out, expect in ((afile, "exists and is not a directory"),
                        (afile / "below", "a part of the path is a file")):
        assert main(["run", *LAYER_ARGS, "--out", str(out)]) == 2
        assert expect in one_line(capsys.readouterr().err)
    assert afile.read_text() == "not a directory\n"
    locked = tmp_path / "readonly"
    locked.mkdir()
    if os.geteuid() != 0:
        locked.chmod(0o555)
    else:                                            # root writes anywhere: deny the open
        real_open = os.open

        def denied(path, *a, **k):
            if str(path).startswith(str(locked)):
                raise PermissionError(errno.EACCES, "Permission denied", str(path))
            return real_open(path, *a, **k)
        monkeypatch.setattr(os, "open", denied)
    try:
        assert main(["run", *LAYER_ARGS, "--out", str(locked)]) == 2
        assert "Permission denied" in one_line(capsys.readouterr().err)
    finally:
        locked.chmod(0o755)


def test_debug_adds_the_traceback(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    for argv in (["--debug", "run", str(LAYER), "--out", str(afile)],
                 ["run", str(LAYER), "--out", str(afile), "--debug"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" in err and err.splitlines()[-1].startswith("femchute: error: ")


@pytest.mark.parametrize("what", ["csv", "everything"])
def test_a_full_disk_fails_the_run_in_one_line(tmp_path, capsys, monkeypatch, what):
    import femchute.rundir as fio
    real = fio.atomic_write
    calls = {"n": 0}

    def full(path, data):
        calls["n"] += 1
        if calls["n"] > 12 and (what == "everything" or Path(path).suffix == ".csv"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, data)
    monkeypatch.setattr(fio, "atomic_write", full)
    out = tmp_path / "run"
    assert main(["run", *LAYER_ARGS, "--out", str(out)]) == 1
    line = one_line(capsys.readouterr().err)
    assert "run failed: cannot write" in line and "No space left on device" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == ("failed" if what == "csv" else "running")
    if what == "csv":
        assert "No space left on device" in summary["message"]
    assert not (out / "run.lock").exists()


@pytest.mark.parametrize("name", ["../escaped", "a/b", "/ABS", ".."])
def test_case_names_never_escape_the_output_root(tmp_path, capsys, monkeypatch, name):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    name = str(tmp_path / "abs") if name == "/ABS" else name
    text = LAYER.read_text().replace('name = "stick-layer"', f"name = {json.dumps(name)}")
    case = tmp_path / "case.toml"
    case.write_text(text)
    assert main(["run", str(case), "--quiet"]) == 2
    assert "case.name" in one_line(capsys.readouterr().err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml", "work"]
    assert not list(work.iterdir())


def test_a_case_file_that_is_not_utf8_exits_2(tmp_path, capsys):
    case = tmp_path / "latin1.toml"
    case.write_bytes(LAYER.read_bytes().replace(b'description = "', b'description = "\xe9 '))
    for command in ("run", "check"):
        assert main([command, str(case)]) == 2
        assert "not UTF-8" in one_line(capsys.readouterr().err)


def test_force_removes_what_femchute_wrote_and_nothing_else(tmp_path):
    out = _layer_run(tmp_path)
    (out / "notes.txt").write_text("mine\n")
    (out / "sub").mkdir()
    (out / ".fields.h5.123.tmp").write_bytes(b"half")
    assert main(["run", *LAYER_ARGS, "--out", str(out), "--force", "--set", "time.end=0.02",
                 "--set", "output.fields=false"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["case.toml", "checkpoint.npz", "notes.txt", "profiles.csv", "run.log",
                     "stations.csv", "sub", "summary.json", "timeseries.csv"]


def test_every_file_of_a_run_gets_the_same_permissions(tmp_path):
    out = _layer_run(tmp_path)
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir()}
    assert len(set(modes.values())) == 1, modes


# ---------------------------------------------------------------------------- signals
@pytest.mark.parametrize("delay", [0.2, 0.35, 0.5])
def test_ctrl_c_in_the_first_half_second_exits_130_in_one_line(tmp_path, delay):
    """Ctrl-C during femchute's start-up (its imports, the case, the first step), counted from
    the moment the interpreter runs user code: a signal inside Python's own start-up (site
    imports) is Python's, and on a loaded machine that alone took longer than 0.2 s."""
    up = tmp_path / "interpreter-up"
    proc = femchute("run", *LAYER_ARGS, "--out", tmp_path / "run",
                    hook=f"open({str(up)!r}, 'w').close()")
    wait_for(up.exists)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    code, err = finish(proc)
    assert code == 130 and "interrupted" in one_line(err), err


#: Ctrl-C at step 30, and again in the middle of that step (the velocity updated, the time
#: and the markers not): nothing may checkpoint that state
DOUBLE_CTRL_C = """
import os, signal
from femchute.simulation import Simulation
_advance = Simulation.advance
def advance(self, dt):
    if self.steps == 30:
        os.kill(os.getpid(), signal.SIGINT)
        move = self.surface.move
        def second(*a, **k):
            os.kill(os.getpid(), signal.SIGINT)
            return move(*a, **k)
        self.surface.move = second
    return _advance(self, dt)
Simulation.advance = advance
"""


def test_a_double_ctrl_c_never_checkpoints_a_half_done_step(tmp_path, layer_ref):
    out = tmp_path / "run"
    code, err = finish(femchute("run", *LAYER_ARGS, "--out", out, hook=DOUBLE_CTRL_C))
    assert code == 130 and "in the middle of a step" in one_line(err)
    meta, _ = read_checkpoint(out / "checkpoint.npz")
    assert meta["t"] == pytest.approx(0.03, abs=1e-12)            # the last output time
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert_same_run(out, layer_ref)


# ------------------------------------------------------------------------ absurd work
def test_check_estimates_the_work_and_refuses_the_absurd(tmp_path, capsys):
    assert main(["check", str(COARSE)]) == 0
    out = capsys.readouterr().out
    assert "# estimate: 600 cells, 5713 unknowns" in out and "23 outputs" in out
    huge = ["--set", "mesh.nx=100000", "--set", "mesh.nz=100"]
    assert main(["check", str(COARSE), *huge]) == 2
    line = one_line(capsys.readouterr().err)
    assert "unknowns 9.05e+07 > 1e+07" in line and "--yes" in line
    assert main(["check", str(COARSE), *huge, "--yes"]) == 0
    capsys.readouterr()
    assert main(["run", str(COARSE), *huge, "--out", str(tmp_path / "huge")]) == 2
    assert "too large" in one_line(capsys.readouterr().err)
    often = ["--set", "output.every=1e-12"]
    for args in (["check", str(COARSE), *often],
                 ["run", str(COARSE), *often, "--out", str(tmp_path / "often")]):
        assert main(args) == 2
        assert "below time.dt_min" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "huge").exists() and not (tmp_path / "often").exists()


def test_the_loop_refuses_outputs_more_frequent_than_its_steps():
    class Model:
        t, steps = 0.0, 0

        def stable_dt(self):
            return 1e-3

        def advance(self, dt):
            self.t += dt
            self.steps += 1
    loop = TimeLoop(Model(), end=1e-9, dt_min=1e-7)
    loop.add_callback("outputs", lambda m: None, TimeInterval(1e-12))
    with pytest.raises(SimulationError, match="outputs more frequent than the steps allow"):
        loop.run()
