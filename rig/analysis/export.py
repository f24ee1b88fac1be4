"""A run's signals for people who analyse elsewhere: CSV, MATLAB ``.mat``, one Parquet file, ASAM MDF 4 (``.mf4``).

* **CSV**: a header row of the column names (units are in them: ``y_x_m`` in m, ``u_v`` in V), then one row per
  tick; floats are written in their shortest round-trip form, always with a decimal point or an exponent, so
  reading the file back gives float columns and the same numbers bit for bit.
* **MF4** (asammdf, MDF 4.10, the format measurement tools read): one channel per signal with its unit, on the
  run's time base.
* **MAT** (``scipy.io.savemat``, MATLAB 5 format, compressed): one variable per signal (a column vector named as
  the column), ``units`` (a struct: signal -> unit), ``record`` (the record's metadata as a struct: profile,
  controller, seed, outcome, metrics, …) and ``record_json`` (the whole record as text, for what a struct cannot
  hold).
* **Parquet**: the signals (and with ``timing`` the loop's lateness and work per tick) in one file, the record in
  the schema metadata (``rig.record``).
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from rig.core.errors import InputError, RigError
from rig.record import files as records
from rig.record.read import RunDir, matlab_name
from rig.record.units import unit_of, words_of

FORMATS = ("csv", "mat", "parquet", "mf4")


def select_columns(run: RunDir, columns: list[str] | None, timing: bool) -> dict[str, np.ndarray]:
    """The signals to export (all, or ``columns`` in that order), with the timing columns when asked for."""
    sig = run.signals()
    if timing:
        tm = run.timing()
        if tm is None:
            raise InputError(f"{run.path}: no {records.TIMING_FILE} for --timing")
        if len(tm["tick"]) != len(sig["tick"]) or not np.array_equal(tm["tick"], sig["tick"]):
            raise InputError(f"{run.path}: {records.TIMING_FILE} does not hold the same ticks as the signals")
        sig.update({k: v for k, v in tm.items() if k != "tick"})
    if columns:
        unknown = [c for c in columns if c not in sig]
        if unknown:
            raise InputError(f"--columns: no column {unknown[0]!r} in {run.name}; its columns: {', '.join(sig)}"[:600])
        sig = {c: sig[c] for c in columns}
    return sig


def _jsonable_record(rec: dict) -> dict:
    return json.loads(json.dumps(rec, default=str))


def _float_text(v: np.ndarray) -> pa.Array:
    """Float values as CSV text that reads back as floats, bit for bit: the shortest round-trip form, with ``.0``
    added where that form is an integer (``0`` would read back as an int64 column)."""
    import pyarrow.compute as pc

    text = pc.cast(pa.array(v), pa.string())
    integral = pc.match_substring_regex(text, r"^-?[0-9]+$")
    return pc.if_else(integral, pc.binary_join_element_wise(text, ".0", ""), text)


def write_csv(path: Path, cols: dict[str, np.ndarray]) -> None:
    """The columns as CSV: the header is the column names (their units are in them: ``y_x_m`` is in m), every
    float column written so that it reads back as float (:func:`_float_text`)."""
    table = pa.table({k: _float_text(v) if np.asarray(v).dtype.kind == "f" else pa.array(v) for k, v in cols.items()})
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        pacsv.write_csv(table, tmp, pacsv.WriteOptions(quoting_style="needed"))
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A CSV written by :func:`write_csv`, back as columns (a header of rig 0.2's ``name [unit]`` form too: the
    unit is dropped, for tests and scripts)."""
    table = pacsv.read_csv(path)
    return {name.split(" [", 1)[0]: table.column(name).to_numpy() for name in table.column_names}


def _mat_value(v: Any) -> Any:
    """A JSON value as savemat can store it: None as an empty array, NaN strings as NaN, dicts as structs."""
    if v is None:
        return np.zeros((0, 0))
    if isinstance(v, bool):
        return bool(v)
    if isinstance(v, dict):
        return {matlab_name(str(k)): _mat_value(x) for k, x in v.items()} or np.zeros((0, 0))
    if isinstance(v, list):
        if v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            return np.asarray(v, dtype=float)
        return np.array([_mat_value(x) for x in v], dtype=object) if v else np.zeros((0, 0))
    if isinstance(v, str) and v in ("nan", "inf", "-inf"):
        return float(v)
    return v


def mat_metadata(rec: dict) -> dict[str, Any]:
    """The record's metadata for the ``record`` struct: what a MATLAB user reaches for first."""
    keys = ("outcome", "outcome_reason", "profile", "controller", "backend", "seed", "started_utc", "ended_utc",
            "realtime", "versions", "metrics", "measurements", "loop", "replay")  # fmt: skip
    return {k: _mat_value(rec[k]) for k in keys if k in rec}


def write_mat(path: Path, cols: dict[str, np.ndarray], rec: dict) -> None:
    import scipy.io  # here, not at the top: 0.17 s that every other rig command would pay at start-up

    data: dict[str, Any] = {}
    names: dict[str, str] = {}
    for k, v in cols.items():
        n = matlab_name(k)
        if n in data or n in ("units", "descriptions", "record", "record_json"):
            raise InputError(f"--format mat: column {k!r} would overwrite MATLAB variable {n}")
        names[k] = n
        data[n] = np.asarray(v).reshape(-1, 1)  # column vectors, as MATLAB users expect signals
    data["units"] = {names[k]: unit_of(k) for k in cols}
    data["descriptions"] = {names[k]: words_of(k) for k in cols}
    data["record"] = mat_metadata(_jsonable_record(rec))
    data["record_json"] = json.dumps(rec, default=str)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            scipy.io.savemat(f, data, do_compression=True, long_field_names=True, oned_as="column")
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_parquet(path: Path, cols: dict[str, np.ndarray], rec: dict) -> None:
    records.write_parquet(
        path,
        cols,
        {
            "rig.record": json.dumps(rec, default=str),
            "rig.units": json.dumps({k: unit_of(k) for k in cols}),
        },
    )


def _utc(text: object) -> datetime | None:
    """A record's ``…_utc`` time as an aware datetime (None for none, or one that does not parse)."""
    if not isinstance(text, str):
        return None
    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None
    return t if t.tzinfo else t.replace(tzinfo=UTC)


def write_mf4(path: Path, cols: dict[str, np.ndarray], rec: dict) -> None:
    """ASAM MDF 4.10 (asammdf): one channel per signal on the run's time base ``t_s``, each with its unit, and the
    record's identity (profile, controller, seed, outcome, versions) in the file comment, the run's start as the
    file's start time; raises :class:`InputError`
    when asammdf is not installed (``pip install 'rig[mdf]'``)."""
    try:
        from asammdf import MDF, Signal
    except ImportError:
        raise InputError("--format mf4 needs asammdf: pip install 'rig[mdf]' (or pip install asammdf)") from None
    t_s = np.asarray(cols.get("t_s", np.arange(len(next(iter(cols.values()), ())), dtype=float) * 1e-3))
    mdf = MDF(version="4.10")
    signals = [
        Signal(samples=np.asarray(v), timestamps=t_s, name=k, unit=unit_of(k), comment=words_of(k) or k)
        for k, v in cols.items()
        if k != "t_s"
    ]
    ident = {k: rec.get(k) for k in ("outcome", "outcome_reason", "seed", "started_utc", "versions")}
    ident["profile"] = (rec.get("profile") or {}).get("name")
    ident["controller"] = (rec.get("controller") or {}).get("name")
    mdf.header.comment = json.dumps(ident, default=str)
    started = _utc(rec.get("started_utc"))
    if started is not None:  # the measurement's start, as MDF readers show it: the run's, not the export's
        mdf.header.start_time = started
    if signals:
        mdf.append(signals, comment="rig signals", common_timebase=True)
    tmp = path.with_name(f".{path.stem}.tmp.mf4")
    try:
        mdf.save(tmp, overwrite=True, compression=2)
        tmp.replace(path)
    finally:
        mdf.close()
        if tmp.exists():
            tmp.unlink()


def default_path(run: RunDir, fmt: str) -> Path:
    return run.path / f"{run.name}.{fmt}"


def export_run(
    run: RunDir, fmt: str, out: Path | None = None, columns: list[str] | None = None, timing: bool = False
) -> tuple[Path, int, int]:
    """Write the run's signals as ``fmt``; returns (path, columns, rows). Raises InputError for bad choices."""
    if fmt not in FORMATS:
        raise InputError(f"--format {fmt}: expected one of {', '.join(FORMATS)}")
    cols = select_columns(run, columns, timing)
    path = Path(out) if out is not None else default_path(run, fmt)
    if path.is_dir():
        path = path / default_path(run, fmt).name
    if not path.parent.is_dir():
        raise InputError(f"--out {path}: no such directory {path.parent}")
    if path.suffix.lower() != f".{fmt}":
        raise InputError(f"--out {path}: expected a .{fmt} file for --format {fmt}")
    try:
        if fmt == "csv":
            write_csv(path, cols)
        elif fmt == "mat":
            write_mat(path, cols, run.raw)
        elif fmt == "mf4":
            write_mf4(path, cols, run.raw)
        else:
            write_parquet(path, cols, run.raw)
    except (PermissionError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as e:
        raise InputError(f"--out {path}: cannot write it ({e.strerror or e})") from None
    except OSError as e:  # a full disk, an I/O error: not the user's input
        raise RigError(f"{path}: writing the export failed: {e.strerror or e}") from None
    rows = len(next(iter(cols.values()))) if cols else 0
    return path, len(cols), rows
