"""Output files of a run (docs/outputs.md), shared by the FEM solver and the FD reference.

Writing: every file is written through a temporary name in the same directory and renamed,
so a reader (or a crash) never sees half a file.  Tables are kept in memory and rewritten
whole at each output time; they are small (one row per output time and x column).

summary.json: one schema for both solvers, :data:`SUMMARY_KEYS` (every summary has them),
:data:`SUMMARY_OPTIONAL_KEYS` and :data:`MASS_BALANCE_KEYS`; :func:`make_summary` builds (and
checks) the dict a solver writes.  Solver-specific information goes under ``details``.

The names of the files in a run directory are defined here and nowhere else
(:data:`CASE_FILE`, :data:`SUMMARY_FILE`, ...).

Reading: :class:`RunDirectory` (or :func:`read_run`) is the one reader of a run directory
(case, summary, tables, fields: :meth:`RunDirectory.fields_reader`), used by the figures,
the sweeps, the convergence study, the FEM-FD comparison and ``--resume``.  The times of
the tables can be scaled by the paper's scales (29), :mod:`femchute.scales`
(docs/theory-model.md).
"""
from __future__ import annotations

import contextlib
import csv
import errno
import functools
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

PROFILE_COLUMNS = ("t", "x", "h", "u_mean", "u_surf", "u_base", "gamma_mean", "tau_base",
                   "p_base")
STATION_COLUMNS = ("t", "x", "z", "u", "w", "p", "p_dyn", "nu_eff", "froude")
TIMESERIES_COLUMNS = ("t", "dt", "volume", "flux_in", "flux_out", "inflow_volume",
                      "outflow_volume", "mass_error", "h_mid", "u_mean_mid", "u_base_mid",
                      "steps")

# ------------------------------------------------------------ the files of a run directory
#: the resolved case of the run
CASE_FILE = "case.toml"
#: the run's summary (:func:`make_summary`)
SUMMARY_FILE = "summary.json"
#: the tables (:class:`Table`)
PROFILES_FILE = "profiles.csv"
STATIONS_FILE = "stations.csv"
TIMESERIES_FILE = "timeseries.csv"
#: the fields: the XDMF time series and its HDF5 data (:class:`FieldWriter`)
FIELDS_XDMF = "fields.xdmf"
FIELDS_H5 = "fields.h5"
#: the state a run continues from (:mod:`femchute.checkpoint`)
CHECKPOINT_FILE = "checkpoint.npz"
#: the run's log
RUN_LOG_FILE = "run.log"
#: the directory's lock (:mod:`femchute.rundir_lock`)
LOCK_FILE = "run.lock"


class RunDirectoryError(RuntimeError):
    """The output directory cannot be used (e.g. it holds a finished run), or a run directory
    cannot be read (a one-line message naming the file)."""


class NotARunError(RunDirectoryError, FileNotFoundError):
    """A directory that is not a run directory, or a run file that is not there."""


class SummaryError(ValueError):
    """A summary that does not follow the schema (the message names the key)."""


_FILE_MODE: int | None = None


def _new_file_mode() -> int:
    """0o666 less this process's umask: the mode ``open()`` gives a new file, which the files
    written through :func:`atomic_write` get too (a temporary file is created 0o600)."""
    global _FILE_MODE
    if _FILE_MODE is None:
        try:
            with open("/proc/self/status") as fh:
                umask = next(int(line.split()[1], 8) for line in fh if line.startswith("Umask:"))
        except (OSError, StopIteration, ValueError, IndexError):
            umask = os.umask(0o022)
            os.umask(umask)
        _FILE_MODE = 0o666 & ~umask
    return _FILE_MODE


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory + rename
    (the file gets the mode a plain ``open()`` would give it; text is UTF-8)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _new_file_mode())
        if isinstance(data, bytes):
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
        else:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def open_append(path: str | Path):
    """A text file (UTF-8) opened for appending, created if missing, without following a
    symbolic link planted under its name (``O_NOFOLLOW``); an OSError names the file when it
    is a link or not a regular file."""
    import stat
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(path, flags, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OSError(exc.errno, "a symbolic link (not written through)", str(path)) \
                from None
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OSError(errno.EINVAL, "not a regular file (not written)", str(path))
    return os.fdopen(fd, "a", encoding="utf-8")


def check_regular(path: str | Path) -> None:
    """An OSError naming ``path`` when it exists as something other than a regular file (a
    symbolic link, a FIFO, a directory): a file femchute would open for writing in place."""
    import stat
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISLNK(mode):
        raise OSError(errno.ELOOP, "a symbolic link (not written through)", str(path))
    if not stat.S_ISREG(mode):
        raise OSError(errno.EINVAL, "not a regular file (not written)", str(path))


#: the files a run writes into its directory (``--force`` removes these and nothing else,
#: with the temporary files ``.NAME.*.tmp`` of an interrupted write)
RUN_FILES = (CASE_FILE, SUMMARY_FILE, PROFILES_FILE, STATIONS_FILE, TIMESERIES_FILE,
             FIELDS_XDMF, FIELDS_H5, CHECKPOINT_FILE, RUN_LOG_FILE)
#: files whose presence means the directory holds a run (refused without ``--force``)
RUN_MARKERS = (SUMMARY_FILE, CHECKPOINT_FILE)


def make_output_directory(path: str | Path) -> Path:
    """Create the output directory (and its parents); a RunDirectoryError (one line) when it
    cannot be: a file of that name, a parent that is a file, no permission."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise RunDirectoryError(f"{path}: exists and is not a directory; choose another "
                                "--out") from None
    except NotADirectoryError:
        raise RunDirectoryError(f"{path}: cannot create the output directory (a part of the "
                                "path is a file, not a directory)") from None
    except OSError as exc:
        raise RunDirectoryError(f"{path}: cannot create the output directory "
                                f"({exc.strerror})") from None
    if not path.is_dir():
        raise RunDirectoryError(f"{path}: exists and is not a directory; choose another --out")
    return path


def _status(path: Path) -> str:
    try:
        return str(json.loads((path / SUMMARY_FILE).read_text()).get("status", "?"))
    except (OSError, ValueError, AttributeError):
        return "?"


def prepare_run_directory(path: str | Path, force: bool = False) -> Path:
    """Create the output directory; refuse one that holds a run (a summary.json or a
    checkpoint) unless ``force``; remove what an earlier run wrote (:func:`remove_run_files`).
    The caller holds the directory's lock (:class:`femchute.rundir_lock.RunLock`)."""
    path = make_output_directory(path)
    held = [name for name in RUN_MARKERS if (path / name).exists()]
    if held and not force:
        status = _status(path)
        hint = (f", --resume {path} to continue it" if status != "finished" and
                (path / CHECKPOINT_FILE).exists() else "")
        raise RunDirectoryError(f"{path} already holds a run (status '{status}'); use --force "
                                f"to overwrite{hint} or --out to choose another directory")
    taken = [name for name in RUN_FILES if os.path.lexists(path / name)]
    if taken and not force:
        raise RunDirectoryError(f"{path} holds {', '.join(taken[:3])}"
                                f"{' and more' if len(taken) > 3 else ''}, which a run would "
                                "replace (no run of femchute's is there); use --force to "
                                "replace them or --out to choose another directory")
    remove_run_files(path)
    return path


def remove_run_files(path: str | Path, temporary_only: bool = False) -> list[str]:
    """Remove the files of :data:`RUN_FILES` and their temporary files ``.NAME.*.tmp`` (only
    these with ``temporary_only``: what a killed writer left) from a directory, nothing else
    (not the lock, not a symlink); returns the names removed."""
    path = Path(path)
    try:
        names = sorted(p.name for p in path.iterdir())
    except OSError as exc:
        raise RunDirectoryError(f"{path}: cannot list the directory ({exc.strerror})") from None
    removed = []
    for name in names:
        temporary = name.startswith(".") and name.endswith(".tmp") and any(
            name.startswith(f".{f}.") for f in RUN_FILES)
        ours = temporary or (name in RUN_FILES and not temporary_only)
        p = path / name
        if not ours or p.is_symlink() or not p.is_file():
            continue
        try:
            p.unlink()
        except OSError as exc:
            raise RunDirectoryError(f"{p}: cannot remove ({exc.strerror})") from None
        removed.append(name)
    return removed


class Table:
    """Rows with fixed columns, written whole as CSV."""

    def __init__(self, columns):
        self.columns = tuple(columns)
        self._blocks: list[np.ndarray] = []

    def add(self, **cols) -> None:
        """Append rows; each column is a scalar or an array (all arrays of one length)."""
        missing = set(self.columns) - set(cols)
        extra = set(cols) - set(self.columns)
        if missing or extra:
            raise KeyError(f"table columns: missing {sorted(missing)}, extra {sorted(extra)}")
        n = max((np.size(v) for v in cols.values()), default=1)
        block = np.empty((n, len(self.columns)))
        for j, c in enumerate(self.columns):
            block[:, j] = np.broadcast_to(np.asarray(cols[c], dtype=float), (n,))
        self._blocks.append(block)

    @property
    def data(self) -> np.ndarray:
        if not self._blocks:
            return np.empty((0, len(self.columns)))
        return np.vstack(self._blocks)

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for row in self.data:
            w.writerow([_fmt(v) for v in row])
        return buf.getvalue()

    def write(self, path: str | Path) -> None:
        atomic_write(path, self.to_csv())


def _fmt(v: float) -> str:
    """Shortest round-trip representation (deterministic across runs)."""
    if v != v:
        return "nan"
    if float(v).is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(float(v))


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read one of the run's CSV tables into a dict of column arrays (a header line of
    column names, then rows of numbers; no rows is a table without rows).  A file that is not
    such a table — empty, not UTF-8, a row with another number of fields or a field that is
    not a number, a last line without its newline (cut short) — is a
    :class:`RunDirectoryError` naming the file and the line; a missing one a
    FileNotFoundError."""
    path = Path(path)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RunDirectoryError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} "
                                f"at offset {exc.start}): a damaged table") from None
    if not text.strip():
        raise RunDirectoryError(f"{path}: empty (no header line): a damaged table")
    if not text.endswith("\n"):
        raise RunDirectoryError(f"{path}: its last line (line {text.count(chr(10)) + 1}) does "
                                "not end: the table was cut short")
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as exc:
        raise RunDirectoryError(f"{path}: not a CSV table ({exc})") from None
    header, body = rows[0], rows[1:]
    if not header or any(not c.strip() or _is_number(c) for c in header) or \
            len(set(header)) != len(header):
        raise RunDirectoryError(f"{path}: line 1 is not a header of column names: a damaged "
                                "table")
    arr = np.empty((len(body), len(header)))
    for i, row in enumerate(body):
        if len(row) != len(header):
            raise RunDirectoryError(f"{path}: line {i + 2} has {len(row)} fields, the header "
                                    f"{len(header)}: a damaged or cut table")
        try:
            arr[i] = [float(v) for v in row]
        except ValueError:
            bad = next(v for v in row if not _is_number(v))
            raise RunDirectoryError(f"{path}: line {i + 2}: {bad[:40]!r} is not a number: a "
                                    "damaged table") from None
    return {c: arr[:, j] for j, c in enumerate(header)}


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_json(path: str | Path, obj: dict) -> None:
    atomic_write(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


class FieldWriter:
    """XDMF time series: fields.xdmf + fields.h5 in the run directory (docs/outputs.md).

    Data are written on the quad mesh of the grid vertices: point data (u, w, p, nu_eff, ...)
    and cell data (fluid, ...).  fields.h5 holds the mesh (``data0``, ``data1``), ``times``
    and, for each of ``slots`` output steps, one dataset per field, all created (allocated,
    not written) with the file, so that a step only writes array values into space no listed
    step uses: the file's structure never changes while a run writes into it, and a kill at
    any moment leaves every listed step intact.  More steps than slots: a larger file is
    written beside it (the listed steps copied) and renamed over it.  The .xdmf (meshio's
    layout, ParaView: 'Xdmf3 Reader') is rewritten atomically after each step and lists only
    complete steps.

    ``keep``: continue the files of a run (``--resume``) after its first ``keep`` steps, which
    stay untouched; later ones are dropped from the .xdmf (their slots are written again).

    The writer holds no HDF5 file lock on fields.h5 (:func:`_open_h5_unlocked`): a reader
    (meshio, ParaView, ``femchute plot``) may open it while the run writes, with its own
    shared lock, and a reader that holds it open never makes ``--resume`` refuse.  That is
    safe because the structure never changes while the file is written into and the .xdmf
    lists only steps that were flushed; a file grown beyond its slots replaces the old one
    by a rename (a reader keeps the old file it opened).
    """

    H5 = FIELDS_H5
    XDMF = FIELDS_XDMF

    def __init__(self, directory: str | Path, points: np.ndarray, quads: np.ndarray,
                 slots: int = 16, keep: int | None = None, run_id: str | None = None,
                 until: float | None = None):
        self.dir = Path(directory)
        self.path = self.dir / self.XDMF
        self.h5_path = self.dir / self.H5
        self.points = np.column_stack([np.asarray(points, dtype=float), np.zeros(len(points))])
        self.quads = np.asarray(quads)
        self.slots_hint = max(int(slots), 1)
        self.run_id = run_id
        self.until = until                      # (resume: the checkpoint's time)
        self.slots = 0
        self.layout: list | None = None          # [(name, center, shape, dtype str)]
        self.times: list[float] = []
        self._h5 = None
        if keep:
            self._continue(keep)
        elif keep == 0:
            self.path.unlink(missing_ok=True)

    @property
    def count(self) -> int:
        """Steps written (listed in the .xdmf)."""
        return len(self.times)

    def _continue(self, keep: int) -> None:
        try:
            check_regular(self.h5_path)
            self._h5 = _open_h5_unlocked(self.h5_path, "r+")
            self.layout = [(n, c, tuple(shape), d) for n, c, shape, d in
                           json.loads(self._h5.attrs["femchute_layout"])]
            self.slots = int(self._h5.attrs["femchute_slots"])
            self.times = [float(t) for t in self._h5["times"][:keep]]
        except (OSError, KeyError, ValueError, TypeError) as exc:
            self.close()
            raise RunDirectoryError(f"{self.h5_path}: cannot continue its fields ("
                                    f"{' '.join(str(exc).split())[:120]})") from None
        times = np.asarray(self.times)
        if len(self.times) < keep or not np.all(np.isfinite(times)) or \
                np.any(np.diff(times) <= 0) or (self.until is not None and len(times) and
                                                times[-1] > self.until * (1 + 1e-12)):
            self.close()
            raise RunDirectoryError(f"{self.h5_path}: does not hold the checkpoint's "
                                    f"fields_written = {keep} field steps (it has "
                                    f"{self.slots} slots; the times of the first {keep} are "
                                    "not those of a run up to the checkpoint)")
        self._write_xdmf()

    @staticmethod
    def read_run_id(h5_path) -> str | None:
        """The run id a fields.h5 was written with (None: none, or not readable)."""
        import h5py
        try:
            with h5py.File(h5_path, "r") as f:
                value = f.attrs.get("femchute_run_id")
        except (OSError, KeyError, ValueError):
            return None
        return value.decode() if isinstance(value, bytes) else (
            str(value) if value is not None else None)

    def _names(self, k: int) -> list[str]:
        n = len(self.layout)
        return [f"data{2 + k * n + j}" for j in range(n)]

    def _build(self, slots: int) -> None:
        """Write fields.h5 with ``slots`` step slots (the steps so far copied) through a
        temporary file renamed over the old one."""
        tmp = self.dir / f".{self.H5}.{os.getpid()}.tmp"
        tmp.unlink(missing_ok=True)          # (a link planted there is removed, not followed)
        try:
            # "x": created exclusively (O_EXCL), so a link planted meanwhile is never followed
            with _open_h5_unlocked(tmp, "x") as f:
                f.attrs["femchute_layout"] = json.dumps([[n, c, list(shape), d] for n, c, shape, d
                                                         in self.layout])
                f.attrs["femchute_slots"] = slots
                if self.run_id is not None:
                    f.attrs["femchute_run_id"] = self.run_id
                f.create_dataset("data0", data=self.points, track_times=False)
                f.create_dataset("data1", data=self.quads, track_times=False)
                _allocate(f, "times", (slots,), "<f8")[:len(self.times)] = self.times
                for k in range(slots):
                    for name, (_, _, shape, dtype) in zip(self._names(k), self.layout):
                        ds = _allocate(f, name, tuple(shape), dtype)
                        if k < self.count:
                            ds[...] = self._h5[name][()]
            if self._h5 is not None:
                self._h5.close()
            os.replace(tmp, self.h5_path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._h5 = _open_h5_unlocked(self.h5_path, "r+")
        self.slots = slots

    def write(self, t: float, point_data: dict, cell_data: dict) -> None:
        """Add one output step (flushed; then the .xdmf lists it)."""
        items = [(k, "Node", np.asarray(v, dtype=float)) for k, v in point_data.items()] + \
                [(k, "Cell", np.asarray(v, dtype=float)) for k, v in cell_data.items()]
        layout = [(k, c, tuple(a.shape), a.dtype.str) for k, c, a in items]
        if self.layout is None:
            self.layout = layout
        elif layout != self.layout:
            raise ValueError(f"{self.h5_path}: fields {layout} differ from the file's "
                             f"{self.layout}")
        if self._h5 is None or self.count >= self.slots:
            self._build(max(self.slots_hint, 2 * self.slots, self.count + 1))
        for name, (_, _, a) in zip(self._names(self.count), items):
            self._h5[name][...] = a
        self._h5["times"][self.count] = float(t)
        self._h5.flush()
        self.times.append(float(t))
        self._write_xdmf()

    def _write_xdmf(self) -> None:
        """fields.xdmf listing the steps written, in meshio's layout (atomic)."""
        import xml.etree.ElementTree as ET

        from meshio.xdmf.common import attribute_type, numpy_to_xdmf_dtype

        def item(parent, shape, dtype, name):
            dt, prec = numpy_to_xdmf_dtype[np.dtype(dtype).name]
            el = ET.SubElement(parent, "DataItem", DataType=dt,
                               Dimensions=" ".join(str(s) for s in shape), Format="HDF",
                               Precision=prec)
            el.text = f"{self.H5}:/{name}"

        root = ET.Element("Xdmf", Version="3.0")
        domain = ET.SubElement(root, "Domain")
        series = ET.SubElement(domain, "Grid", Name="TimeSeries_meshio", GridType="Collection",
                               CollectionType="Temporal")
        ptr = 'xpointer(//Grid[@Name="mesh"]/*[self::Topology or self::Geometry])'
        for k, t in enumerate(self.times):
            grid = ET.SubElement(series, "Grid")
            ET.SubElement(grid, "{http://www.w3.org/2003/XInclude}include", xpointer=ptr)
            ET.SubElement(grid, "Time", Value=str(t))
            for name, (field, center, shape, dtype) in zip(self._names(k), self.layout):
                att = ET.SubElement(grid, "Attribute", Name=field,
                                    AttributeType=attribute_type(np.empty(shape)),
                                    Center=center)
                item(att, shape, dtype, name)
        mesh = ET.SubElement(domain, "Grid", Name="mesh", GridType="Uniform")
        item(ET.SubElement(mesh, "Geometry", GeometryType="XYZ"), self.points.shape,
             self.points.dtype, "data0")
        topo = ET.SubElement(mesh, "Topology", TopologyType="Quadrilateral",
                             NumberOfElements=str(len(self.quads)))
        item(topo, self.quads.shape, self.quads.dtype, "data1")
        atomic_write(self.path, ET.tostring(root, encoding="unicode"))

    def close(self) -> None:
        """Close fields.h5 (the .xdmf is current after every step)."""
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None


def _open_h5_unlocked(path: Path, mode: str):
    """An HDF5 file opened for writing (meshio's libver "earliest") that holds no file lock
    while it stays open: HDF5 takes its exclusive lock on opening and it is released at once
    (readers in other processes take their shared locks; one in this process opens it with
    the same flags, as before); when a reader holds the file (the exclusive lock cannot be
    taken) it is opened without locking."""
    import fcntl

    import h5py
    try:
        f = h5py.File(path, mode, libver="earliest")
    except OSError as exc:
        if not isinstance(exc, BlockingIOError) and "lock" not in str(exc):
            raise
        return h5py.File(path, mode, libver="earliest", locking=False)
    try:
        fcntl.flock(f.id.get_vfd_handle(), fcntl.LOCK_UN)
    except (OSError, ValueError, TypeError, AttributeError):
        pass
    return f


def _allocate(f, name: str, shape: tuple, dtype: str):
    """A contiguous dataset whose space is allocated now and never filled: writing values
    into it later changes no structure of the file."""
    import h5py
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)
    return f.create_dataset(name, shape=shape, dtype=dtype, dcpl=dcpl, track_times=False)


# ------------------------------------------------------------------------- summary.json
#: keys of every summary.json (both solvers; docs/outputs.md has their meaning)
SUMMARY_KEYS = ("status", "message", "solver", "scheme", "time_scheme", "linear_solver",
                "version", "case", "kind", "bed_law", "t_end", "t_end_hat", "steps", "solves",
                "dofs", "active_dofs", "cells", "dt_min", "dt_max", "wall_time_s",
                "timings_s", "mass_balance")
#: keys a summary may have besides: ``markers`` (chutes), ``active_set_unconverged_steps``
#: (the stick bed law), ``x_front`` (the flow front), ``details`` (a dict of what only one
#: solver has), ``walls`` (a list, one dict per wall across the flow: femchute.walls),
#: ``time_scale_s`` and ``t_end_scaled`` (the case's own time scale and t over it:
#: femchute.scales.case_time_scale)
SUMMARY_OPTIONAL_KEYS = ("markers", "active_set_unconverged_steps", "x_front", "h_max",
                         "details", "run_id", "walls", "time_scale_s", "t_end_scaled")
#: keys of every summary's ``mass_balance`` (m² per unit width; more are allowed, e.g. the
#: FEM's ``injected`` and ``bound_injection``, the FD's ``pending``)
MASS_BALANCE_KEYS = ("inflow", "outflow", "escaped", "in_domain", "initial", "error",
                     "relative_error")
#: values of ``status`` and ``solver``
SUMMARY_STATUSES = ("running", "finished", "failed", "interrupted")
SUMMARY_SOLVERS = ("femchute-fem", "fd-mac")


def check_summary(summary: dict) -> dict:
    """Raise :class:`SummaryError` naming the first missing or unknown key (or bad value) of a
    summary dict; return it unchanged otherwise."""
    missing = [k for k in SUMMARY_KEYS if k not in summary]
    if missing:
        raise SummaryError(f"summary: missing key '{missing[0]}'"
                           + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    unknown = [k for k in summary if k not in SUMMARY_KEYS + SUMMARY_OPTIONAL_KEYS]
    if unknown:
        raise SummaryError(f"summary: unknown key '{unknown[0]}' (solver-specific "
                           "information goes under 'details')")
    if summary["status"] not in SUMMARY_STATUSES:
        raise SummaryError(f"summary: status {summary['status']!r} is not one of "
                           f"{', '.join(SUMMARY_STATUSES)}")
    if summary["solver"] not in SUMMARY_SOLVERS:
        raise SummaryError(f"summary: solver {summary['solver']!r} is not one of "
                           f"{', '.join(SUMMARY_SOLVERS)}")
    if not isinstance(summary["scheme"], str):
        raise SummaryError("summary: scheme must be a string (details go under 'details')")
    for key in ("timings_s", "mass_balance") + (("details",) if "details" in summary else ()):
        if not isinstance(summary[key], dict):
            raise SummaryError(f"summary: {key} must be a dict")
    mb_missing = [k for k in MASS_BALANCE_KEYS if k not in summary["mass_balance"]]
    if mb_missing:
        raise SummaryError(f"summary: missing key 'mass_balance.{mb_missing[0]}'")
    return summary


def make_summary(**fields) -> dict:
    """The summary.json dict of a run from its fields: every key of :data:`SUMMARY_KEYS`,
    any of :data:`SUMMARY_OPTIONAL_KEYS`, nothing else (a :class:`SummaryError` names the
    first key missing or unknown).  The values are kept as given (no conversion)."""
    check_summary(fields)
    return {k: fields[k] for k in SUMMARY_KEYS + SUMMARY_OPTIONAL_KEYS if k in fields}


# ------------------------------------------------------------------------ run directory
#: the tables of a run directory: attribute name -> file name
RUN_TABLES = {"profiles": PROFILES_FILE, "stations": STATIONS_FILE,
              "timeseries": TIMESERIES_FILE}


class RunDirectory:
    """A run directory written by ``femchute run`` or ``python -m verification fd``.

    Only case.toml must exist when it is opened; everything else is read on first use (and
    kept): ``case`` (:func:`femchute.cases.load_case` of case.toml), ``summary`` (the dict of
    summary.json, as written: not checked against the schema), ``profiles``, ``stations``,
    ``timeseries`` (dicts of column arrays, :func:`read_csv`).  A file that is missing raises
    :class:`NotARunError` (also a FileNotFoundError), one that cannot be parsed a
    :class:`RunDirectoryError`; the message is one line naming the file.
    """

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.is_dir():
            raise NotARunError(f"{self.path}: not a run directory (no such directory)")
        if not (self.path / CASE_FILE).is_file():
            raise NotARunError(f"{self.path}: not a run directory (no case.toml)")

    @property
    def dir(self) -> Path:
        """The directory (same as ``path``)."""
        return self.path

    def __repr__(self):
        return f"{type(self).__name__}({str(self.path)!r})"

    def file(self, name: str) -> Path:
        """The path of the run file ``name``; :class:`NotARunError` if it is not there."""
        p = self.path / name
        if not p.is_file():
            raise NotARunError(f"{p}: missing (no such file in the run directory)")
        return p

    @functools.cached_property
    def case(self):
        """The resolved case of the run (:class:`femchute.cases.Case`)."""
        return self.load_case()

    def load_case(self, overrides: list[str] | None = None):
        """case.toml with ``section.key=value`` overrides applied (e.g. ``--resume --set``);
        a bad case.toml is a :class:`RunDirectoryError`, a bad override a CaseError."""
        from .cases import CaseError, load_case
        path = self.file(CASE_FILE)
        try:
            check_utf8(path)
        except CaseError as exc:
            raise RunDirectoryError(str(exc)) from None
        try:
            case = load_case(path)
        except CaseError as exc:
            raise RunDirectoryError(f"{path}: {exc}") from None
        return load_case(path, overrides) if overrides else case

    @functools.cached_property
    def summary(self) -> dict:
        """summary.json as a dict."""
        p = self.file(SUMMARY_FILE)
        try:
            return json.loads(p.read_text())
        except ValueError as exc:
            raise RunDirectoryError(f"{p}: not valid JSON ({exc})") from None

    @property
    def status(self) -> str | None:
        """summary.json's status, None when there is no readable summary."""
        try:
            return self.summary.get("status")
        except (RunDirectoryError, AttributeError):
            return None

    @property
    def finished(self) -> bool:
        """The run finished (its summary.json says so)."""
        return self.status == "finished"

    @functools.cached_property
    def profiles(self) -> dict[str, np.ndarray]:
        """profiles.csv as column arrays."""
        return self._table("profiles")

    @functools.cached_property
    def stations(self) -> dict[str, np.ndarray]:
        """stations.csv as column arrays."""
        return self._table("stations")

    @functools.cached_property
    def timeseries(self) -> dict[str, np.ndarray]:
        """timeseries.csv as column arrays."""
        return self._table("timeseries")

    def _table(self, name: str) -> dict[str, np.ndarray]:
        """A table (:func:`read_csv`); a :class:`RunDirectoryError` when it has no ``t``
        column, or when the run finished (summary.json) and the table (but stations.csv,
        whose rows stop when its stations are dry) does not reach its ``t_end`` (cut short at
        a line: its last rows are missing)."""
        path = self.file(RUN_TABLES[name])
        data = read_csv(path)
        if "t" not in data:
            raise RunDirectoryError(f"{path}: no column t: not a table of a run")
        t_end = self._finished_end()
        if t_end is not None and not len(data["t"]) and name != "stations":
            raise RunDirectoryError(f"{path}: no rows below its header, its finished run "
                                    f"ends at t_end = {t_end:.6g} s (summary.json): the table "
                                    "was cut short")
        # stations.csv has rows only while a station holds material, so it may end before
        # t_end (a release that came to rest off its stations): not checked
        if t_end is not None and len(data["t"]) and name != "stations" and \
                abs(data["t"][-1] - t_end) > 1e-9 * max(1.0, abs(t_end)):
            raise RunDirectoryError(f"{path}: ends at t = {data['t'][-1]:.6g} s, its finished "
                                    f"run at t_end = {t_end:.6g} s (summary.json): the table "
                                    "was cut short")
        return data

    def _finished_end(self) -> float | None:
        """t_end of summary.json when it says the run finished (else None)."""
        try:
            summary = self.summary
        except (RunDirectoryError, OSError):
            return None
        if not isinstance(summary, dict):
            return None
        t_end = summary.get("t_end")
        if summary.get("status") != "finished" or not isinstance(t_end, (int, float)) or \
                isinstance(t_end, bool):
            return None
        return float(t_end)

    def rows_at(self, table: str, time: float | None = None) -> dict[str, np.ndarray]:
        """The rows of ``table`` ("profiles" or "stations") at the output time nearest
        ``time`` (s; default the last); a :class:`RunDirectoryError` if the table has no
        rows (a run writes those of t = 0 first)."""
        data = getattr(self, table)
        times = np.unique(data["t"])
        if len(times) == 0:
            raise RunDirectoryError(f"{self.path / RUN_TABLES[table]}: no output times (no "
                                    "rows below its header): a damaged table")
        t = times[-1] if time is None else times[np.argmin(np.abs(times - time))]
        sel = data["t"] == t
        return {k: v[sel] for k, v in data.items()}

    @property
    def fields_path(self) -> Path:
        """fields.xdmf (its data are in fields.h5 beside it); it may not exist."""
        return self.path / FIELDS_XDMF

    @property
    def has_fields(self) -> bool:
        """fields.xdmf and fields.h5 exist (output.fields = true)."""
        return self.fields_path.is_file() and (self.path / FIELDS_H5).is_file()

    @property
    def checkpoint_path(self) -> Path:
        """checkpoint.npz (what ``--resume`` continues from); it may not exist."""
        return self.path / CHECKPOINT_FILE

    # ---------------------------------------------------------------------- fields
    @contextlib.contextmanager
    def fields_reader(self):
        """meshio's TimeSeriesReader of fields.xdmf; a file that cannot be read (a damaged
        or cut .xdmf, a fields.h5 that is not HDF5 or lacks a listed step) is a one-line
        :class:`RunDirectoryError` naming it; a missing one a FileNotFoundError."""
        import xml.etree.ElementTree as ET

        import meshio
        h5 = self.path / FIELDS_H5
        for path in (self.fields_path, h5):
            if not path.is_file():
                raise NotARunError(f"{path}: missing (no such file in the run directory)")
        try:
            with meshio.xdmf.TimeSeriesReader(str(self.fields_path)) as r:
                yield r
        except ET.ParseError as exc:
            raise RunDirectoryError(f"{self.fields_path}: not a readable XDMF file ({exc}): "
                                    "damaged or cut short") from None
        except (OSError, KeyError, ValueError, IndexError, TypeError, AttributeError,
                meshio.ReadError) as exc:
            text = " ".join(str(exc).split())[:160]
            name = h5 if isinstance(exc, OSError) or "h5" in text.lower() else \
                f"{self.fields_path} (with {h5.name})"
            raise RunDirectoryError(f"{name}: cannot read the fields ({type(exc).__name__}: "
                                    f"{text}): damaged or cut short") from None

    def read_fields(self) -> tuple[np.ndarray, list, list]:
        """(points, cells, [(t, point data, cell data) of every step]) of fields.xdmf
        (:func:`read_field_step`)."""
        with self.fields_reader() as r:
            points, cells = r.read_points_cells()
            steps = [read_field_step(r, k) for k in range(r.num_steps)]
        return points, cells, steps

    @property
    def field_count(self) -> int:
        """The number of output times in fields.xdmf (0 without fields)."""
        if not self.has_fields:
            return 0
        with self.fields_reader() as r:
            return r.num_steps


def read_field_step(reader, k: int) -> tuple[float, dict, dict]:
    """Step ``k`` of a :meth:`RunDirectory.fields_reader`: (t, point data, cell data), the
    arrays as numpy arrays (cell data of the one quad block)."""
    t, point_data, cell_data = reader.read_data(k)
    return (float(t), {n: np.asarray(v) for n, v in point_data.items()},
            {n: np.asarray(v[0]) for n, v in cell_data.items()})


def check_utf8(path: str | Path) -> None:
    """A CaseError (one line) when a text file is not UTF-8 (one that cannot be read is left
    to the reader to report)."""
    from .cases import CaseError
    try:
        Path(path).read_bytes().decode("utf-8")
    except OSError:
        return
    except UnicodeDecodeError as exc:
        raise CaseError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
                        f"offset {exc.start})") from None


def read_run(path) -> RunDirectory:
    """Open a run directory (:class:`RunDirectory`)."""
    return RunDirectory(path)
