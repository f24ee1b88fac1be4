"""Run records on disk: every file written to a temporary name, then renamed, so none is ever half-written."""

from __future__ import annotations

import errno
import json
import math
import os
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from rig.core.errors import InputError
from rig.record.units import field_metadata

RECORD_FILE = "record.json"
SIGNALS_FILE = "signals.parquet"
TIMING_FILE = "timing.parquet"
#: a real-time run's rows while it goes (rig.run.journal), kept when signals.parquet could not be written
JOURNAL_FILE = "signals.journal.arrows"


def utc_now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else repr(f)  # JSON has no NaN/inf: keep them readable as strings
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def _atomic_target(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, _FILE_MODE)  # mkstemp makes 0600; records are meant to be shared like any other file
    return Path(tmp)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (write, fsync, rename)."""
    path = Path(path)
    tmp = _atomic_target(path)
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


#: room kept for a run's final record.json: the RUNNING record is padded to this size (JSON allows trailing
#: whitespace), so that a disk that fills during the run still takes the final record, written over it in place
RECORD_RESERVE_BYTES = 64 * 1024


def write_json(path: Path, obj: Any, reserve_bytes: int = 0) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically; NaN and infinities become strings.

    ``reserve_bytes`` pads the file with spaces to that size (see :func:`write_json_over`). Raises OSError.
    """
    text = json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n"
    write_text(path, text + " " * max(0, reserve_bytes - len(text.encode("utf-8"))))


def write_json_over(path: Path, obj: Any) -> None:
    """Write ``obj`` over the existing file in place, within its current size (no new disk blocks: what a full
    disk still allows). Raises OSError if the file is too small or cannot be written."""
    data = (json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n").encode("utf-8")
    size = Path(path).stat().st_size
    if len(data) > size:
        raise OSError(errno.ENOSPC, f"the record ({len(data)} bytes) exceeds the {size} bytes reserved for it")
    with open(path, "r+b") as f:
        f.write(data + b" " * (size - len(data)))
        f.flush()
        os.fsync(f.fileno())


def write_parquet(path: Path, columns: dict[str, np.ndarray], metadata: dict[str, str] | None = None) -> None:
    """Write named columns as one Parquet file atomically; the same columns give the same bytes. Each column's
    unit (:func:`rig.record.units.unit_of`, where its name says one) and what it is (``description``, where the
    rig knows) are in its Arrow field metadata, so pandas, DuckDB and Arrow readers see them without the rig."""
    path = Path(path)
    arrays = {k: pa.array(v) for k, v in columns.items()}
    fields = [pa.field(k, a.type, metadata=field_metadata(k)) for k, a in arrays.items()]
    table = pa.Table.from_arrays(list(arrays.values()), schema=pa.schema(fields))
    if metadata:
        table = table.replace_schema_metadata({k.encode(): v.encode() for k, v in metadata.items()})
    tmp = _atomic_target(path)
    try:
        # byte-stream split without dictionaries: 8.4 -> 5.3 MB for a 40 s run, and faster to write
        floats = [k for k, v in columns.items() if np.asarray(v).dtype.kind == "f"]
        pq.write_table(table, tmp, compression="zstd", use_dictionary=False, use_byte_stream_split=floats or False)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_table(path: Path, table: pa.Table) -> None:
    """Write an Arrow table as one Parquet file atomically (zstd), for tables of rows such as a campaign's."""
    path = Path(path)
    tmp = _atomic_target(path)
    try:
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def read_record(run_dir: Path, need: tuple[str, ...] = ()) -> dict:
    """The ``record.json`` of a run directory; ``need`` lists dotted keys it must have (``profile.loaded``).

    Raises InputError (one line) if it is missing, unreadable, not a JSON object or lacks a needed key.
    """
    path = Path(run_dir) / RECORD_FILE
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{run_dir}: not a run directory (no {RECORD_FILE})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read it ({getattr(e, 'strerror', None) or e})") from None
    except ValueError as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(rec, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(rec).__name__}")
    for key in need:
        node: Any = rec
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if node is None:
            raise InputError(f"{path}: no {key} (not a record this rig wrote, or a damaged one)")
    return rec
