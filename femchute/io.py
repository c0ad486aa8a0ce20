"""Output files of a run (DESIGN.md §6), shared by the FEM solver and the FD reference.

Every file is written through a temporary name in the same directory and renamed, so a
reader (or a crash) never sees half a file.  Tables are kept in memory and rewritten whole at
each output time; they are small (one row per output time and x column).
"""
from __future__ import annotations

import csv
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


class RunDirectoryError(RuntimeError):
    """The output directory cannot be used (e.g. it holds a finished run)."""


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory + rename."""
    path = Path(path)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def prepare_run_directory(path: str | Path, force: bool = False) -> Path:
    """Create the output directory; refuse one that holds a finished run unless ``force``."""
    path = Path(path)
    summary = path / "summary.json"
    if summary.exists() and not force:
        try:
            status = json.loads(summary.read_text()).get("status", "?")
        except (OSError, ValueError):
            status = "?"
        raise RunDirectoryError(f"{path} already holds a run (status '{status}'); "
                                "use --force to overwrite or --out to choose another directory")
    path.mkdir(parents=True, exist_ok=True)
    return path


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
    """Read one of the run's CSV tables into a dict of column arrays."""
    with open(path) as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    arr = np.array(body, dtype=float).reshape(len(body), len(header))
    return {c: arr[:, j] for j, c in enumerate(header)}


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
    """XDMF time series (fields.xdmf + fields.h5 in the run directory) via meshio.

    meshio's writer opens its .h5 in the current working directory; this subclass opens it
    beside the .xdmf instead.  Data are written on the quad mesh of the grid vertices:
    point data (u, w, p, nu_eff) and cell data (fluid).  The .h5 grows step by step (flushed
    after each); the .xdmf is rewritten atomically after each step and lists only complete
    steps, so it can be opened during a run (ParaView: 'Xdmf3 Reader').
    """

    def __init__(self, directory: str | Path, points: np.ndarray, quads: np.ndarray):
        import meshio
        from meshio.xdmf import TimeSeriesWriter

        class _Writer(TimeSeriesWriter):
            def __enter__(self):
                import h5py
                self.h5_filename = str(self.filename.with_suffix(".h5"))
                self.h5_file = h5py.File(self.h5_filename, "w")
                return self

            def write_xml_atomic(self):
                from meshio.xdmf.time_series import write_xml
                tmp = self.filename.with_name(f".{self.filename.name}.tmp")
                write_xml(tmp, self.xdmf_file)
                os.replace(tmp, self.filename)

            def __exit__(self, *_):
                self.write_xml_atomic()
                self.h5_file.close()

        self.path = Path(directory) / "fields.xdmf"
        self._w = _Writer(self.path)
        self._w.__enter__()
        pts = np.column_stack([points, np.zeros(len(points))])
        self._w.write_points_cells(pts, [meshio.CellBlock("quad", np.asarray(quads))])
        self.count = 0

    def write(self, t: float, point_data: dict, cell_data: dict) -> None:
        self._w.write_data(float(t), point_data=point_data,
                           cell_data={k: [np.asarray(v, dtype=float)] for k, v in
                                      cell_data.items()})
        self._w.h5_file.flush()
        self._w.write_xml_atomic()
        self.count += 1

    def close(self) -> None:
        if self._w is not None:
            self._w.__exit__(None, None, None)
            self._w = None
