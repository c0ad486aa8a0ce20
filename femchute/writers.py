"""The writer of a run directory: case.toml, summary.json, the CSV tables, fields.xdmf/.h5,
checkpoint.npz, run.log and the lock run.lock (docs/outputs.md; the names are those of
:mod:`femchute.rundir`; how a run proceeds is :mod:`femchute.run`).

The writers read only a model's public outputs, so the FEM simulation and the FD reference
share them.  A model has ``case``, ``t``, ``steps``, ``dt_last``, ``timings`` (dict of
seconds), ``stable_dt()``, ``advance(dt)`` and:

* ``series_row()`` -> one timeseries.csv row (dict);
* ``output_rows()`` -> (profiles rows, stations rows), dicts of columns including ``t``;
* ``output_mesh()`` -> (vertices, quads); ``fields()`` -> (point data, cell data);
* ``summary(status, message, wall)`` -> summary.json; ``describe()`` -> log header lines;
* ``state()`` / ``load_state(state)`` / ``release_caches()`` for checkpoints (plain data:
  :mod:`femchute.checkpoint`);
* ``extra_series_columns``: the timeseries.csv columns after those of docs/outputs.md (a
  tuple, may be empty);
* ``notes``: a deque of warnings since they were last read, emptied into run.log.

A run holds the directory's lock (:class:`femchute.rundir_lock.RunLock`) from before it
looks at the directory until its last file is written.
"""
from __future__ import annotations

import logging
import math
import platform
import time
import uuid
from pathlib import Path, PurePath

import numpy as np

from . import __version__
from .cases import CaseError, case_to_toml
from .checkpoint import (CHECKPOINT_NAME, FORMAT, CheckpointError,
                         read_checkpoint, verify, write_checkpoint)
from .loop import SimulationError
from .rundir import (CASE_FILE, PROFILE_COLUMNS, PROFILES_FILE, RUN_LOG_FILE, STATION_COLUMNS,
                     STATIONS_FILE, SUMMARY_FILE, TIMESERIES_COLUMNS, TIMESERIES_FILE,
                     FieldWriter, RunDirectoryError, Table, atomic_write,
                     make_output_directory, make_summary, open_append, prepare_run_directory,
                     remove_run_files, write_json)
from .rundir_lock import RunLock

__all__ = ["RunWriter", "default_output_dir", "CHECKPOINT_FORMAT",
           "CHECKPOINT_NAME"]

log = logging.getLogger(__name__)

#: version of checkpoint.npz's layout (:data:`femchute.checkpoint.FORMAT`)
CHECKPOINT_FORMAT = FORMAT
#: most field steps fields.h5 is first made for (it grows by copying beyond)
FIELD_SLOTS_MAX = 1000


def default_output_dir(case, root: str | Path = "runs") -> Path:
    """``root/<case.name>``; a CaseError when the name is not one plain directory name (a
    path separator, '..', '.', an absolute path, a NUL or an empty name would put the run
    elsewhere than below ``root``)."""
    name = case.case.name
    bad = (not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name
           or PurePath(name).is_absolute())
    if bad:
        raise CaseError(f"case.name {name!r} cannot name the output directory {root}/<name> "
                        "(it must be a plain name, without path separators or '..'); give "
                        "--out DIR")
    return Path(root) / name


def _os_message(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"cannot write {where}{exc.strerror or exc}"


class _QuietFileHandler(logging.StreamHandler):
    """A handler appending to a file opened without following a link planted under its name
    (:func:`femchute.rundir.open_append`); it drops a record it cannot write (a full disk)
    instead of printing a traceback: the run's own error message says what failed."""

    def __init__(self, path: Path):
        super().__init__(open_append(path))

    def handleError(self, record) -> None:
        log.debug("run.log: a record could not be written")

    def close(self) -> None:
        try:
            self.flush()
            self.stream.close()
        except OSError:
            pass
        finally:
            super().close()


class _RunLog:
    """run.log: a logging file handler on the ``femchute.run`` logger that takes only this
    run's records (several runs may share a process)."""

    def __init__(self, path: Path):
        self.logger = logging.getLogger("femchute.run")
        self.logger.setLevel(logging.INFO)
        self.handler = _QuietFileHandler(path)
        self.handler.setFormatter(logging.Formatter("[%(asctime)s] %(message)s",
                                                    datefmt="%Y-%m-%dT%H:%M:%S"))
        key = str(path)
        self.handler.addFilter(lambda rec: getattr(rec, "run_log", None) == key)
        self.key = key
        self.logger.addHandler(self.handler)

    def info(self, message: str) -> None:
        self.logger.info(message, extra={"run_log": self.key})

    def close(self) -> None:
        self.logger.removeHandler(self.handler)
        self.handler.close()


def _no_checkpoint_restart(directory: Path) -> bool:
    """A directory without a checkpoint may start again from t = 0 on --resume when its run
    stopped before it wrote one: no summary.json, or one of 0 steps not finished."""
    import json
    try:
        summary = json.loads((directory / SUMMARY_FILE).read_text())
    except FileNotFoundError:
        return True
    except (OSError, ValueError):
        return False
    return (isinstance(summary, dict) and summary.get("steps") == 0
            and summary.get("status") != "finished")


class RunWriter:
    """Writes one run directory for a model (see the module docstring).

    Opening it takes the lock, then: a new run refuses a directory holding a run (unless
    ``force``) and removes what an earlier one wrote; ``resume`` reads and verifies the
    checkpoint and loads it into the model and the tables (``counters``: the positions of the
    schedules of ``loop``, checked against them, :meth:`femchute.loop.Schedule.state`), and
    nothing in the directory changes before that has succeeded.  Errors are one-line
    RunDirectoryErrors (CheckpointError for a checkpoint)."""

    def __init__(self, model, out_dir, force=False, resume=False, series_every_step=True,
                 loop=None):
        self.model = model
        #: the time loop whose schedules a checkpoint's positions are checked against
        self.loop = loop
        self.series_every_step = series_every_step
        self.dir = Path(out_dir)
        self.counters: dict | None = None
        self.checkpoint_t: float | None = None
        #: field steps of fields.h5 that belong to the run while output.fields is off (a
        #: resume with it off keeps those of its checkpoint for a later resume with it on)
        self.fields_kept = 0
        #: the run's identity, in its summary.json, fields.h5 and checkpoints: a checkpoint
        #: of another run (even of the same case) is refused
        self.run_id = uuid.uuid4().hex
        #: wall time (s) of the run before this process's part (a resume: its checkpoint's)
        self.wall_before = 0.0
        self.wall0 = time.perf_counter()
        self.profiles = Table(PROFILE_COLUMNS)
        self.stations = Table(STATION_COLUMNS)
        self.series = Table(TIMESERIES_COLUMNS + tuple(model.extra_series_columns))
        #: the fields writer (None while output.fields is off) and run.log, once opened
        self.fields: FieldWriter | None = None
        self.run_log: _RunLog | None = None
        self.lock = RunLock(self.dir if resume else make_output_directory(self.dir)).acquire()
        try:
            keep = self._open(force, resume)
            self.fields = (FieldWriter(self.dir, *model.output_mesh(), slots=_slots(model.case),
                                       keep=keep, run_id=self.run_id,
                                       until=self.checkpoint_t)
                           if model.case.output.fields else None)
            atomic_write(self.dir / CASE_FILE, case_to_toml(model.case))
            self.run_log = _RunLog(self.dir / RUN_LOG_FILE)
            if self.counters is None:
                self._log_header()
                self.log("start")
            if self.lock.stale_pid is not None:
                self.log("stale lock taken over", pid=self.lock.stale_pid)
        except BaseException as exc:
            self._abandon()
            if isinstance(exc, OSError):
                raise RunDirectoryError(f"{self.dir}: {_os_message(exc)}") from None
            raise

    def _abandon(self) -> None:
        """Close what the opening got to and release the lock (the opening failed)."""
        if self.fields is not None:
            self.fields.close()
        if self.run_log is not None:
            self.run_log.close()
        self.lock.release()

    def _open(self, force: bool, resume: bool) -> int | None:
        """Prepare the directory; on resume restore the checkpoint and return the number of
        field steps that belong to it (None: new fields files)."""
        if not resume:
            prepare_run_directory(self.dir, force=force)
            return None
        path = self.dir / CHECKPOINT_NAME
        if path.is_file():
            meta, state = read_checkpoint(path)
            verify(meta, self.model.case, path, self.dir / CASE_FILE)
            keep = self._restore(path, meta, state)
            self._check_identity(path, meta)
            remove_run_files(self.dir, temporary_only=True)
            return keep
        if not _no_checkpoint_restart(self.dir):
            raise CheckpointError(f"{self.dir} has no {CHECKPOINT_NAME} to resume from")
        log.info("%s: no checkpoint (the run stopped during its start); starting at t = 0",
                 self.dir)
        remove_run_files(self.dir)
        return None

    # ------------------------------------------------------------------ run.log
    def _log_header(self) -> None:
        import meshio
        import scipy
        import skfem
        lines = [f"femchute {__version__} run log",
                 f"python {platform.python_version()} numpy {np.__version__} scipy "
                 f"{scipy.__version__} scikit-fem {getattr(skfem, '__version__', '?')} "
                 f"meshio {meshio.__version__}", *self.model.describe(),
                 "resolved case:", case_to_toml(self.model.case).rstrip()]
        self.run_log.info("\n".join(lines))

    def log(self, event: str, **info) -> None:
        """One line in run.log: the event, the model's time and step, ``key=value`` details."""
        m = self.model
        self._log_notes()
        detail = " ".join(f"{k}={v}" for k, v in info.items())
        self.run_log.info(f"{event} t={m.t:.6g} s step={m.steps} {detail}".rstrip())

    # -------------------------------------------------------------- diagnostics
    def _log_notes(self) -> None:
        """The model's warnings since the last call (e.g. a step repeated for the Courant
        bound) as ``warning`` lines in run.log; they are on stderr already."""
        notes = self.model.notes
        while notes:
            self.run_log.info(f"warning {notes.popleft()}")

    def record_step(self, _=None) -> None:
        """Append the timeseries.csv row of the current state (and log the model's notes)."""
        self._log_notes()
        t0 = time.perf_counter()
        self.series.add(**self.model.series_row())
        self.model.timings["diagnostics"] += time.perf_counter() - t0

    def output(self, _=None) -> None:
        """Append the profiles and stations rows, rewrite the tables, add a fields step and
        write summary.json with status "running"."""
        m = self.model
        self._log_notes()
        t0 = time.perf_counter()
        prof, st = m.output_rows()
        self.profiles.add(**prof)
        if len(st["x"]):
            self.stations.add(**st)
        if not self.series_every_step:
            self.series.add(**m.series_row())
        t1 = time.perf_counter()
        self._write_tables()
        if self.fields is not None:
            self.fields.write(m.t, *m.fields())
        wall = time.perf_counter() - self.wall0
        write_json(self.dir / SUMMARY_FILE,
                   self._summary(make_summary(**m.summary("running", "", wall))))
        m.timings["diagnostics"] += t1 - t0
        m.timings["output"] += time.perf_counter() - t1

    def _write_tables(self) -> None:
        self.profiles.write(self.dir / PROFILES_FILE)
        self.stations.write(self.dir / STATIONS_FILE)
        self.series.write(self.dir / TIMESERIES_FILE)

    # ------------------------------------------------------------- checkpoints
    def checkpoint(self, counters: dict) -> None:
        """checkpoint.npz (atomic): model state, the schedules' positions (``counters``:
        :meth:`femchute.loop.TimeLoop.schedule_states`), the tables so far and the
        number of field steps written (:mod:`femchute.checkpoint`)."""
        m = self.model
        state = {"sim": m.state(),
                 "tables": {"profiles": self.profiles.data, "stations": self.stations.data,
                            "series": self.series.data}}
        write_checkpoint(self.dir / CHECKPOINT_NAME, state, m.case, t=float(m.t),
                         steps=int(m.steps), loop=dict(counters),
                         fields_written=(self.fields.count if self.fields is not None
                                         else self.fields_kept), run_id=self.run_id,
                         wall_time_s=self.elapsed())
        self.checkpoint_t = float(m.t)
        # a resumed run starts with fresh solver caches: forget them here too, so both runs
        # factorise alike after a checkpoint
        m.release_caches()

    def _restore(self, path: Path, meta: dict, state) -> int:
        """Load a verified checkpoint into the model and the tables (nothing is written);
        a CheckpointError when its structure does not fit; returns its field steps."""
        try:
            loop, fields = meta["loop"], meta["fields_written"]
            if not isinstance(loop, dict) or type(fields) is not int:
                raise ValueError("bad loop counters")
            if not isinstance(state, dict) or set(state) != {"sim", "tables"}:
                raise ValueError("not the state of a run")
            fresh = self.model.state()
            if not isinstance(state["sim"], dict) or set(state["sim"]) != set(fresh):
                raise ValueError(f"state keys {sorted(state['sim'])[:8]} are not the "
                                 "model's")
            _conforms(fresh, state["sim"])
            _check_position(meta, state, self.model.case)
            if self.loop is not None:
                self.loop.check_schedule_states(loop, float(meta["t"]))
            if fields < 0 or fields > _output_times(state["tables"]["profiles"]):
                raise ValueError(f"fields_written = {fields} is not a count of the "
                                 "checkpoint's output times")
            self.model.load_state(state["sim"])
            for name, table in (("profiles", self.profiles), ("stations", self.stations),
                                ("series", self.series)):
                data = np.asarray(state["tables"][name], dtype=float)
                if data.ndim != 2 or data.shape[1] != len(table.columns):
                    raise ValueError(f"table {name} of shape {data.shape}")
                if len(data):
                    table.add(**dict(zip(table.columns, data.T)))
        except SimulationError as exc:
            raise CheckpointError(f"{path}: {exc}") from None
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            what = " ".join(str(exc).split())[:160]
            raise CheckpointError(f"{path} does not fit this case ({type(exc).__name__}: "
                                  f"{what})") from None
        self.counters = dict(loop)
        self.checkpoint_t = float(self.model.t)
        self.fields_kept = fields
        if isinstance(meta.get("run_id"), str):
            self.run_id = meta["run_id"]
        wall = meta.get("wall_time_s", 0.0)
        self.wall_before = float(wall) if _finite_number(wall) and wall >= 0 else 0.0
        return fields

    def _check_identity(self, path: Path, meta: dict) -> None:
        """A CheckpointError when the checkpoint is not this directory's: its run id differs
        from the one of the directory's summary.json or fields.h5 (a checkpoint copied from
        another run, even of the same case)."""
        import json
        theirs = meta.get("run_id")
        if theirs is None:
            return
        found = []
        try:
            summary = json.loads((self.dir / SUMMARY_FILE).read_text())
            found.append((SUMMARY_FILE, summary.get("run_id")))
        except (OSError, ValueError, AttributeError):
            pass
        h5 = self.dir / FieldWriter.H5
        if self.model.case.output.fields and self.fields_kept and h5.is_file() \
                and not h5.is_symlink():
            found.append((FieldWriter.H5, FieldWriter.read_run_id(h5)))
        for name, ours in found:
            if ours is not None and ours != theirs:
                raise CheckpointError(f"{path} belongs to another run than {self.dir / name} "
                                      f"(run id {theirs[:12]}..., the directory's "
                                      f"{str(ours)[:12]}...); resume the run it was written "
                                      "by, or start again with --force")

    def _summary(self, summary: dict) -> dict:
        """A model's summary with the run's identity and whole wall time (the wall time of
        the segments before the checkpoint it resumed from added)."""
        summary["run_id"] = self.run_id
        summary["wall_time_s"] = self.wall_before + float(summary.get("wall_time_s") or 0.0)
        return summary

    def elapsed(self) -> float:
        """Wall time of the run so far (s): the segments before the checkpoint resumed from
        and this one."""
        return self.wall_before + time.perf_counter() - self.wall0

    def resume(self) -> None:
        """Start of a resumed run: the tables and summary.json of the checkpoint's state."""
        self._write_tables()
        write_json(self.dir / SUMMARY_FILE,
                   self._summary(make_summary(**self.model.summary("running", "", 0.0))))
        self.log("resume from checkpoint")

    def close(self, summary: dict | None, write_tables: bool = True) -> str | None:
        """Final tables (unless the state is that of a half-done step), fields and
        summary.json; the closing line of run.log; the lock released.  Returns the message of
        the first write that failed (None: all written); a summary.json "finished" then says
        "failed"."""
        errors = []
        steps = ([self._write_tables] if write_tables else []) + \
            ([self.fields.close] if self.fields is not None else [])
        for step in steps:
            try:
                step()
            except OSError as exc:
                errors.append(_os_message(exc))
        try:
            if summary is not None:
                if errors and summary["status"] in ("finished", "running"):
                    summary.update(status="failed", message=errors[0])
                self._summary(summary)
                try:
                    write_json(self.dir / SUMMARY_FILE, summary)
                except OSError as exc:
                    errors.append(_os_message(exc))
                self.log(summary["status"], wall_s=f"{summary['wall_time_s']:.2f}",
                         timings=" ".join(f"{k}:{v:.2f}" for k, v in
                                          summary["timings_s"].items()),
                         message=repr(summary["message"]) if summary["message"] else "")
        except OSError:
            pass
        finally:
            self.run_log.close()
            self.lock.release()
        return errors[0] if errors else None


#: deepest nesting of a model's state that a checkpoint may have
MAX_STATE_DEPTH = 32


def _conforms(fresh, loaded, path: str = "sim", depth: int = 0) -> None:
    """A ValueError naming the path where a checkpoint's state ``loaded`` is not of the
    kind of the model's own ``fresh`` state: dicts with the same keys, lists/tuples, arrays
    of the same dtype, rank and trailing shape (their length may differ: the markers' count
    changes; the model's ``load_state`` checks the unknowns' count), numbers of the same type
    (an int where a float is expected is accepted), strings; anything where the fresh state
    has None or an empty dict."""
    if depth > MAX_STATE_DEPTH:
        raise ValueError(f"state nested deeper than {MAX_STATE_DEPTH} at {path}")
    if fresh is None:
        return
    if isinstance(fresh, dict):
        if not isinstance(loaded, dict):
            raise ValueError(f"{path} is a {type(loaded).__name__}, not a dict")
        if not fresh:
            return                      # filled as the run goes (e.g. the assembly cache)
        missing = set(fresh) - set(loaded)
        extra = set(loaded) - set(fresh)
        if missing or extra:
            raise ValueError(f"{path}: keys {sorted(missing)} missing, {sorted(extra)} "
                             "not the model's")
        for k, v in loaded.items():
            _conforms(fresh[k], v, f"{path}/{k}", depth + 1)
        return
    if isinstance(fresh, (list, tuple)):
        if not isinstance(loaded, (list, tuple)):
            raise ValueError(f"{path} is a {type(loaded).__name__}, not a list")
        if len(fresh) == len(loaded):
            for i, (a, b) in enumerate(zip(fresh, loaded)):
                _conforms(a, b, f"{path}/{i}", depth + 1)
        elif fresh:
            for i, b in enumerate(loaded):
                _conforms(fresh[0], b, f"{path}/{i}", depth + 1)
        return
    if isinstance(fresh, (np.ndarray, np.generic)):
        a = np.asarray(fresh)
        if not isinstance(loaded, (np.ndarray, np.generic)):
            raise ValueError(f"{path} is a {type(loaded).__name__}, not an array")
        b = np.asarray(loaded)
        if b.dtype != a.dtype or b.ndim != a.ndim or b.shape[1:] != a.shape[1:]:
            raise ValueError(f"{path}: array {b.dtype}{list(b.shape)}, the model's "
                             f"{a.dtype}{list(a.shape)}")
        return
    if isinstance(fresh, bool):
        ok = isinstance(loaded, (bool, np.bool_))
    elif isinstance(fresh, (int, float)):
        ok = isinstance(loaded, (int, float)) and not isinstance(loaded, bool) and \
            (isinstance(fresh, float) or isinstance(loaded, int))
    elif isinstance(fresh, (str, bytes)):
        ok = isinstance(loaded, type(fresh))
    else:
        ok = True
    if not ok:
        raise ValueError(f"{path} is a {type(loaded).__name__}, the model's a "
                         f"{type(fresh).__name__}")


def _finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_position(meta: dict, state: dict, case) -> None:
    """A ValueError when a checkpoint's time or step count is out of range: a time that is
    not finite, negative or past the case's end (checked by verify), a step count that is not
    a non-negative int, times or counts of the state that differ from meta's (the schedules'
    positions: :meth:`femchute.loop.TimeLoop.check_schedule_states`)."""
    t, steps, sim = meta.get("t"), meta.get("steps"), state["sim"]
    if not _finite_number(t) or t < 0:
        raise ValueError(f"time t = {t!r} is not a finite time >= 0")
    if type(steps) is not int or steps < 0:
        raise ValueError(f"steps = {steps!r} is not a count")
    if isinstance(sim, dict) and "t" in sim and sim["t"] != t:
        raise ValueError(f"state time {sim['t']!r} differs from t = {t!r}")
    if isinstance(sim, dict) and "steps" in sim and sim["steps"] != steps:
        raise ValueError(f"state steps {sim['steps']!r} differs from steps = {steps!r}")


def _output_times(profiles) -> int:
    """The number of output times of a checkpoint's profiles table."""
    data = np.asarray(profiles, dtype=float)
    return len(np.unique(data[:, 0])) if data.ndim == 2 and data.shape[1] else 0


def _slots(case) -> int:
    """Field steps to make fields.h5 for at first: the case's output count, at most
    :data:`FIELD_SLOTS_MAX`."""
    from .estimate import output_count
    return max(1, min(output_count(case.time.end, case.output.every), FIELD_SLOTS_MAX))
