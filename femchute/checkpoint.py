"""checkpoint.npz: the state a run continues from, stored as data (docs/outputs.md).

A checkpoint is a zip of ``.npy`` arrays, read member by member with
``numpy.lib.format.read_array(..., allow_pickle=False)``: loading one executes nothing.  Its
member ``meta.json`` holds

* ``format`` (:data:`FORMAT`), ``femchute_version``;
* ``case`` (the resolved case as TOML, without its source line) and ``case_sha256`` (the
  SHA-256 of that text);
* ``t``, ``steps`` (where the run was), ``loop`` (every named callback's schedule position),
  ``fields_written`` (field steps of fields.h5 that belong to the checkpoint);
* ``tree``: the nested state (:meth:`Simulation.state` and the tables so far).  Dicts (string
  keys), lists and tuples are JSON objects ``{"dict": ...}``, ``{"list": [...]}``,
  ``{"tuple": [...]}``; ints, floats, strings, booleans and None are JSON values (non-finite
  floats ``{"float": "nan"}``), bytes ``{"bytes": base64}``; numpy arrays and scalars are
  ``{"array": name}`` / ``{"scalar": name}``, the member ``name.npy`` of the zip, named by
  the path of the value (``sim/surface/markers/positions``).

:func:`verify` checks a checkpoint against the case of ``--resume``: format, version, case
(only ``time.end`` and ``output.*`` may differ) and end time, with a one-line
:class:`CheckpointError` naming what differs.
"""
from __future__ import annotations

import base64
import dataclasses
import hashlib
import io
import json
import math
import tomllib
import zipfile
from pathlib import Path

import numpy as np

from . import __version__
from .rundir import CHECKPOINT_FILE, RunDirectoryError, atomic_write

__all__ = ["FORMAT", "CHECKPOINT_NAME", "CheckpointError", "write_checkpoint",
           "read_checkpoint", "verify", "case_text", "encode_tree", "decode_tree"]

#: version of the checkpoint layout; a checkpoint of another format is refused
FORMAT = 4
CHECKPOINT_NAME = CHECKPOINT_FILE
#: case keys a resume may change (a key equal to one or starting with one ending in '.')
RESUMABLE_KEYS = ("time.end", "output.")
_META = "meta.json"
#: largest meta.json read (bytes): a real one is a few kB (the tree and the case text)
MAX_META_BYTES = 4 << 20
#: deepest nesting of a checkpoint's tree (a real one: below 10)
MAX_DEPTH = 48
_TAGS = ("dict", "list", "tuple", "array", "scalar", "bytes", "float")


class CheckpointError(RunDirectoryError):
    """A checkpoint that cannot be read or does not belong to the run (one line)."""


# ----------------------------------------------------------------------------- the tree
def _escape(key: str) -> str:
    return key.replace("%", "%25").replace("/", "%2F")


def encode_tree(obj, arrays: dict, path: str = ""):
    """The JSON node of ``obj``; numpy arrays and scalars go into ``arrays`` under their
    path.  A TypeError names the path of a value that is not plain data."""
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else {"float": repr(obj)}
    if isinstance(obj, (np.ndarray, np.generic)):
        if np.asarray(obj).dtype.hasobject:
            raise TypeError(f"checkpoint: object array at {path or '/'}")
        arrays[path] = np.asarray(obj)
        return {"array" if isinstance(obj, np.ndarray) else "scalar": path}
    if isinstance(obj, bytes):
        return {"bytes": base64.b64encode(obj).decode("ascii")}
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError(f"checkpoint: non-string key in the dict at {path or '/'}")
        return {"dict": {k: encode_tree(v, arrays, f"{path}/{_escape(k)}".lstrip("/"))
                         for k, v in obj.items()}}
    if isinstance(obj, (list, tuple)):
        items = [encode_tree(v, arrays, f"{path}/{i}".lstrip("/")) for i, v in enumerate(obj)]
        return {"list" if isinstance(obj, list) else "tuple": items}
    raise TypeError(f"checkpoint: cannot store a {type(obj).__name__} at {path or '/'}")


def decode_tree(node, arrays: dict, path: str = "/", depth: int = 0):
    """The value of a JSON node of :func:`encode_tree`; a ValueError names a bad node (or a
    tree nested deeper than :data:`MAX_DEPTH`)."""
    if depth > MAX_DEPTH:
        raise ValueError(f"tree nested deeper than {MAX_DEPTH} levels (at {path[:80]})")
    depth += 1
    if node is None or isinstance(node, (bool, int, float, str)):
        return node
    if isinstance(node, dict) and len(node) == 1 and next(iter(node)) in _TAGS:
        tag, value = next(iter(node.items()))
        if tag == "dict" and isinstance(value, dict):
            return {k: decode_tree(v, arrays, f"{path}{k}/", depth) for k, v in value.items()}
        if tag in ("list", "tuple") and isinstance(value, list):
            items = [decode_tree(v, arrays, f"{path}{i}/", depth) for i, v in enumerate(value)]
            return items if tag == "list" else tuple(items)
        if tag in ("array", "scalar") and isinstance(value, str):
            if value not in arrays:
                raise ValueError(f"array {value!r} missing (at {path})")
            return arrays[value] if tag == "array" else arrays[value][()]
        if tag == "bytes" and isinstance(value, str):
            return base64.b64decode(value.encode("ascii"), validate=True)
        if tag == "float" and value in ("nan", "inf", "-inf"):
            return float(value)
    raise ValueError(f"bad node at {path}")


# ------------------------------------------------------------------------ write / read
def case_text(case) -> str:
    """The resolved case as TOML without the line naming its source (the identity of a run:
    the same case read from another file has the same text)."""
    from .cases import case_to_toml
    return case_to_toml(dataclasses.replace(case, source=""))


def write_checkpoint(path: str | Path, state: dict, case, **meta) -> None:
    """Write ``state`` (plain data) and ``meta`` (JSON values) as a checkpoint, atomically."""
    arrays: dict = {}
    text = case_text(case)
    head = {"format": FORMAT, "femchute_version": __version__, "case": text,
            "case_sha256": hashlib.sha256(text.encode()).hexdigest(), **meta,
            "tree": encode_tree(state, arrays)}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr(zipfile.ZipInfo(_META, (1980, 1, 1, 0, 0, 0)),
                    json.dumps(head, allow_nan=False, sort_keys=True))
        for name, arr in arrays.items():
            with zf.open(zipfile.ZipInfo(name + ".npy", (1980, 1, 1, 0, 0, 0)), "w") as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(arr), allow_pickle=False)
    atomic_write(path, buf.getvalue())


def read_checkpoint(path: str | Path) -> tuple[dict, object]:
    """(meta, state) of a checkpoint: nothing is executed; a CheckpointError (one line) for a
    file that is not a checkpoint of this format."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(_read_meta(zf, path.stat().st_size).decode("utf-8"))
            if not isinstance(meta, dict):
                raise ValueError(f"{_META} is not a JSON object")
            if meta.get("format") != FORMAT:
                raise CheckpointError(f"{path}: checkpoint format {meta.get('format')!r}, this "
                                      f"femchute reads format {FORMAT}; start the run again")
            size = path.stat().st_size
            arrays = {info.filename[:-4]: _read_member(zf, info, size)
                      for info in zf.infolist() if info.filename.endswith(".npy")}
            state = decode_tree(meta.get("tree"), arrays)
    except CheckpointError:
        raise
    except KeyError:
        raise CheckpointError(f"{path}: not a femchute checkpoint (no {_META})") from None
    except RecursionError:
        raise CheckpointError(f"{path}: not a readable femchute checkpoint ({_META} nested "
                              "too deeply)") from None
    except (OSError, ValueError, EOFError, UnicodeDecodeError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{path}: not a readable femchute checkpoint "
                              f"({_one_line(exc)})") from None
    return meta, state


def _check_stored(info: zipfile.ZipInfo, archive_size: int) -> None:
    """A ValueError unless a member is stored uncompressed with the size the archive can
    hold (its declared size is what reading it may allocate)."""
    if info.compress_type != zipfile.ZIP_STORED:
        raise ValueError(f"{info.filename} is compressed")
    if info.file_size != info.compress_size or info.file_size > archive_size:
        raise ValueError(f"{info.filename}: declared size {info.file_size} bytes is not what "
                         "the file holds")


def _read_meta(zf: zipfile.ZipFile, archive_size: int) -> bytes:
    """meta.json, refused (before it is read) when compressed or larger than
    :data:`MAX_META_BYTES`."""
    info = zf.getinfo(_META)
    _check_stored(info, archive_size)
    if info.file_size > MAX_META_BYTES:
        raise ValueError(f"{_META} of {info.file_size} bytes is larger than a checkpoint's "
                         f"({MAX_META_BYTES} at most)")
    with zf.open(info) as fh:
        return fh.read(MAX_META_BYTES + 1)


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo,
                 archive_size: int | None = None) -> np.ndarray:
    """One array of the zip, refused unless stored uncompressed with no more elements than
    its bytes hold (a crafted header cannot make it allocate more than the file's size)."""
    _check_stored(info, archive_size if archive_size is not None else info.file_size)
    fmt = np.lib.format
    with zf.open(info) as fh:
        version = fmt.read_magic(fh)
        header = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
        shape, _, dtype = header(fh)
        if dtype.hasobject or math.prod(shape) * dtype.itemsize > info.file_size:
            raise ValueError(f"{info.filename}: not a plain array of its size")
    with zf.open(info) as fh:
        return fmt.read_array(fh, allow_pickle=False)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:200] or type(exc).__name__


# ------------------------------------------------------------------------------ verify
def _flat(data: dict) -> dict:
    return {f"{sec}.{k}": v for sec, table in data.items() if isinstance(table, dict)
            for k, v in table.items()}


def _resumable(key: str) -> bool:
    return any(key == r or (r.endswith(".") and key.startswith(r)) for r in RESUMABLE_KEYS)


def case_differences(old_text: str, case) -> list[tuple[str, object, object]]:
    """(key, value in the checkpoint, value now) of every key that differs, resumable ones
    included; a ValueError when the checkpoint's case is not TOML."""
    old = _flat(tomllib.loads(old_text))
    new = _flat(tomllib.loads(case_text(case)))
    return [(k, old.get(k), new.get(k)) for k in sorted(set(old) | set(new))
            if old.get(k) != new.get(k)]


def verify(meta: dict, case, path: Path, case_path: Path) -> None:
    """Refuse (CheckpointError, one line naming what differs) a checkpoint of another
    femchute version, another case (``time.end`` and ``output.*`` may differ) or a later time
    than ``time.end``."""
    if meta.get("femchute_version") != __version__:
        raise CheckpointError(f"{path} was written by femchute {meta.get('femchute_version')}, "
                              f"this is femchute {__version__}; resume with that version or "
                              "start the run again")
    text = meta.get("case")
    if not isinstance(text, str) or \
            hashlib.sha256(text.encode()).hexdigest() != meta.get("case_sha256"):
        raise CheckpointError(f"{path}: damaged (its case does not match its case_sha256)")
    if text != case_text(case):
        try:
            diff = [d for d in case_differences(text, case) if not _resumable(d[0])]
        except ValueError as exc:
            raise CheckpointError(f"{path}: damaged case ({_one_line(exc)})") from None
        if diff:
            key, old, new = diff[0]
            more = f" (and {len(diff) - 1} more keys)" if len(diff) > 1 else ""
            raise CheckpointError(
                f"{path} belongs to another case: {key} = {old!r} in the checkpoint, {new!r} "
                f"in {case_path}{more}; only time.end and output.* may change on --resume")
    t = meta.get("t")
    if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t) or t < 0:
        raise CheckpointError(f"{path}: damaged (its time t = {t!r} is not a finite time "
                              ">= 0)")
    if case.time.end < t * (1 - 1e-12):
        raise CheckpointError(f"time.end = {case.time.end!r} s is before the checkpoint's time "
                              f"t = {t:.6g} s; give a later time.end")
