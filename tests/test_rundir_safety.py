"""The run directory is femchute's and only its own files in it: nothing is written through a
link planted there, a user's files with femchute's names are not replaced without --force, the
lock survives the removal of run.lock, field steps survive turning the fields off and on
(docs/outputs.md)."""
import json
import os
import subprocess
import sys
from pathlib import Path

from femchute.cli import main
from femchute.rundir_lock import RunLock

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "stick-layer.toml"
FD_LAYER = ROOT / "cases" / "verification" / "fd-layer-coulomb.toml"
ARGS = [str(LAYER), "--quiet", "--set", "discretisation.solver='superlu'",
        "--set", "time.end=0.03", "--set", "output.every=0.01"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def field_times(out: Path) -> list[float]:
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as r:
        r.read_points_cells()
        return [r.read_data(k)[0] for k in range(r.num_steps)]


# --------------------------------------------------------------------- links planted
def test_a_run_lock_planted_as_a_symlink_is_never_followed(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    (out / "run.lock").symlink_to(victim)
    assert main(["run", *ARGS, "--out", str(out)]) == 0
    assert victim.read_text() == "keep me\n"
    assert not os.path.lexists(out / "run.lock")          # the run's own lock file removed


def test_a_run_log_planted_as_a_symlink_is_refused_and_not_written_through(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    (out / "run.log").symlink_to(victim)
    assert main(["run", *ARGS, "--out", str(out), "--force"]) == 2
    assert "run.log" in one_line(capsys.readouterr().err)
    assert victim.read_text() == "keep me\n"


def test_a_planted_temporary_fields_file_is_not_written_through(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    (out / f".fields.h5.{os.getpid()}.tmp").symlink_to(victim)
    assert main(["run", *ARGS, "--out", str(out)]) == 0
    assert victim.read_text() == "keep me\n"
    assert len(field_times(out)) == 4


def test_a_fields_h5_link_planted_before_a_resume_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", *ARGS, "--out", str(out)]) == 0
    victim = tmp_path / "victim.h5"
    (out / "fields.h5").rename(victim)
    before = victim.read_bytes()
    (out / "fields.h5").symlink_to(victim)
    capsys.readouterr()
    assert main(["run", "--resume", str(out), "--set", "time.end=0.05", "--quiet"]) == 2
    assert "fields.h5" in one_line(capsys.readouterr().err)
    assert victim.read_bytes() == before


# ----------------------------------------------------------------------- the lock
def test_removing_run_lock_does_not_release_the_lock(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    with RunLock(out):
        os.unlink(out / "run.lock")
        assert main(["run", *ARGS, "--out", str(out)]) == 2
        assert "in use by another femchute run" in one_line(capsys.readouterr().err)
    assert not (out / "summary.json").exists()


def test_removing_run_lock_of_a_running_process_does_not_let_a_second_writer_in(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom femchute.rundir_lock import RunLock\n"
         f"lock = RunLock({str(out)!r}).acquire()\nprint('held', flush=True)\ntime.sleep(60)"],
        env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        os.unlink(out / "run.lock")
        r = subprocess.run([sys.executable, "-m", "femchute.cli", "run", *ARGS, "--out",
                            str(out)], env=ENV, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "in use by another" in one_line(r.stderr)
        assert not (out / "summary.json").exists()
    finally:
        holder.kill()
        holder.wait()


# -------------------------------------------------------------- nothing replaced
def test_a_users_files_with_femchutes_names_are_refused_without_force(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    mine = {"case.toml": "# my notes\n[case]\nname = 'x'\n", "profiles.csv": "a,b\n1,2\n",
            "run.log": "my log\n"}
    for name, text in mine.items():
        (out / name).write_text(text)
    assert main(["run", *ARGS, "--out", str(out)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "--force" in line and "case.toml" in line
    assert {n: (out / n).read_text() for n in mine} == mine
    assert sorted(p.name for p in out.iterdir()) == sorted(mine)
    assert main(["run", *ARGS, "--out", str(out), "--force"]) == 0
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"


def _fd(*args):
    return subprocess.run([sys.executable, "-m", "verification", "fd", str(FD_LAYER),
                           "--set", "time.end=0.01", "--set", "output.every=0.01", "--quiet",
                           *map(str, args)], env=ENV, capture_output=True, text=True,
                          timeout=300)


def test_the_fd_reference_refuses_a_directory_holding_a_run_without_force(tmp_path):
    out = tmp_path / "run"
    assert main(["run", *ARGS, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = _fd("--out", out)
    assert r.returncode == 2 and "already holds a run" in one_line(r.stderr)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    r = _fd("--out", out, "--force")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["solver"] == "fd-mac"


# --------------------------------------------------------------- fields kept
def test_field_steps_survive_a_resume_with_the_fields_off(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", *ARGS, "--out", str(out)]) == 0
    first = field_times(out)
    assert len(first) == 4
    assert main(["run", "--resume", str(out), "--quiet", "--set", "time.end=0.05",
                 "--set", "output.fields=false"]) == 0
    assert main(["run", "--resume", str(out), "--quiet", "--set", "time.end=0.07",
                 "--set", "output.fields=true"]) == 0
    times = field_times(out)
    assert times[:4] == first                       # the earlier steps are all there
    assert len(times) == 6 and abs(times[-1] - 0.07) < 1e-12
