"""A campaign's rows on disk: ``rows.jsonl`` appended per run, ``campaign.parquet`` at the end."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Optional

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from rig.batch.campaign.spec import METRIC_COLUMNS, PARQUET, ROWS_LOG
from rig.core.uut import UUT_KEYS
from rig.record.units import unit_of


def read_rows(out_dir: Path) -> dict[str, dict[str, Any]]:
    """The rows already in ``out_dir`` by run key: the row log (``rows.jsonl``, one row per finished run), and the
    Parquet table for rows the log lacks. A torn last line (a killed process) is ignored."""
    out: dict[str, dict[str, Any]] = {}
    pq_path = out_dir / PARQUET
    if pq_path.is_file():
        table = pq.read_table(pq_path)
        aliases = json.loads((table.schema.metadata or {}).get(ALIASES_KEY, b"{}"))
        for r in table.to_pylist():
            for alias, path in aliases.items():  # the rows keep the swept paths as their names; the SQL names are
                if alias in r:  # the table's (a table from before issue 29 had the dotted column too: one wins)
                    r[path] = r.pop(alias)
            if isinstance(r.get("finished_utc"), datetime):
                r["finished_utc"] = r["finished_utc"].strftime("%Y-%m-%dT%H:%M:%S.%fZ")
            out[r["key"]] = r
    log = out_dir / ROWS_LOG
    if log.is_file():
        with open(log, encoding="utf-8") as f:
            for line in f:
                try:
                    r = json.loads(line)
                except ValueError:
                    continue
                if isinstance(r, dict) and "key" in r:
                    out[r["key"]] = r
    return out


#: the Parquet schema's metadata key of {SQL name: swept path} (campaign.parquet's columns named for SQL)
ALIASES_KEY = b"rig.column_aliases"


def sql_name(column: str) -> str:
    """A swept column's name in ``campaign.parquet``, usable in SQL without quotes: ``plant.params.fc_ext_n`` is
    ``plant_params_fc_ext_n``; the schema's metadata maps it back to the path (:data:`ALIASES_KEY`)."""
    return column.replace(".", "_")


_INT_COLUMNS = ("point", "seed", "ticks", "missed_ticks", "worker_seq", "jit_compiles")
_STR_COLUMNS = ("key", "profile", "controller", "outcome", "reason", "ended_by", "worker", "run_dir", *UUT_KEYS)


def column_order(swept: list[str], rows: list[dict[str, Any]]) -> list[str]:
    head = ["key", "point", "profile", *swept, "controller", "seed", "outcome", "reason", "ended_by", *METRIC_COLUMNS]
    tail = ["ticks", "missed_ticks", "speed_factor", "wall_s", "worker", "worker_seq", "jit_compiles"]
    if any(k in r for r in rows for k in UUT_KEYS):  # rows of a campaign run before the rig recorded them lack them
        tail += list(UUT_KEYS)
    extra = []
    for r in rows:
        for k in r:
            if k not in head and k not in tail and k not in extra and k not in ("run_dir", "finished_utc"):
                extra.append(k)
    return head + extra + tail + ["run_dir", "finished_utc"]


def _utc(v: Any) -> Optional[datetime]:
    if not isinstance(v, str):
        return None
    try:
        t = datetime.fromisoformat(v.replace("Z", "+00:00"))
    except ValueError:
        return None
    return t if t.tzinfo else t.replace(tzinfo=UTC)


def rows_table(swept: list[str], rows: list[dict[str, Any]]) -> pa.Table:
    """The rows as an Arrow table with a fixed column order and types (metrics float64 even when all null;
    ``finished_utc`` a UTC timestamp). A swept path with dots is its :func:`sql_name`, one name per column (the dotted
    duplicates of earlier releases are gone); the schema's metadata maps the one to the other."""
    cols = column_order(swept, rows)
    arrays = {}
    for c in cols:
        if c == "finished_utc":
            arrays[c] = pa.array([_utc(r.get(c)) for r in rows], type=pa.timestamp("us", tz="UTC"))
            continue
        vals = [r.get(c) for r in rows]
        if c in _INT_COLUMNS:
            typ: Optional[pa.DataType] = pa.int64()
        elif c in _STR_COLUMNS:
            typ = pa.string()
        elif c in METRIC_COLUMNS or c in ("speed_factor", "wall_s"):
            typ = pa.float64()
            vals = [None if v is None else float(v) for v in vals]
        else:
            typ = None
        try:
            arrays[c] = pa.array(vals, type=typ)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[c] = pa.array([None if v is None else str(v) for v in vals], type=pa.string())
    aliases = {sql_name(c): c for c in swept if "." in c and sql_name(c) not in arrays}
    named = {sql_name(c) if c in aliases.values() else c: a for c, a in arrays.items()}
    fields = [pa.field(name, a.type, metadata=_field_metadata(aliases.get(name, name))) for name, a in named.items()]
    return pa.Table.from_arrays(
        list(named.values()), schema=pa.schema(fields, {ALIASES_KEY: json.dumps(aliases).encode()})
    )


#: what the fixed columns of ``campaign.parquet`` hold, in the Parquet field metadata (``description``)
COLUMN_WORDS = {
    "key": "the run's key: its point, profile, controller and seed hashed (a resumed campaign runs the missing ones)",
    "point": "the sweep point's index",
    "profile": "the profile's name",
    "controller": "the controller's name",
    "seed": "the run's seed",
    "outcome": "PASS, FAIL, ERROR or ABORTED",
    "reason": "why the run ended as it did",
    "ended_by": "what ended it: criteria, interlock, bench, rig or a signal",
    "s1rms_mm": "rms of the sliding surface s1 over the metrics window, measured position (docs/experiments.md)",
    "s1m_mm": "maximum |s1| over the metrics window, measured position",
    "s1r_pct": "s1rms over the reference's rms, measured position",
    "du_rms_v": "rms of the command's change per tick over the metrics window",
    "convergence_s": "when the rolling rms of s1 settled within 1.2x the window's",
    "ticks": "control ticks run",
    "missed_ticks": "ticks missed (real time)",
    "speed_factor": "simulated seconds per wall-clock second",
    "wall_s": "the run's wall-clock time",
    "worker": "the Dask worker that ran it",
    "run_dir": "the run's record directory",
    "finished_utc": "when the run finished (UTC)",
    "dut": "the unit under test's serial (--dut or the station's dut:)",
    "operator": "who ran it (--operator)",
    "station": "the station file's name",
}


def _field_metadata(column: str) -> dict[bytes, bytes] | None:
    """A column's unit (as signals.parquet's, from its name: ``s1rms_mm`` in mm, a swept ``…_fc_ext_n`` in N) and
    its words, where they are known."""
    meta = {}
    if unit_of(column):
        meta[b"unit"] = unit_of(column).encode()
    words = COLUMN_WORDS.get(column) or (f"the true position's {column[5:]}" if column.startswith("true_") else None)
    if words is None and "." in column:
        words = f"swept: {column}"
    if words:
        meta[b"description"] = words.encode()
    return meta or None


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


class RowLog:
    """``rows.jsonl`` (a tune's ``runs.jsonl``): each finished row appended and flushed at once, so a killed
    campaign loses none. A last line torn by a kill is mended first, so the file stays valid JSON Lines."""

    def __init__(self, path: Path) -> None:
        self.path = path
        _mend_last_line(path)
        self.f = open(path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def add(self, row: dict[str, Any]) -> None:
        self.f.write(json.dumps(row, default=_json_default) + "\n")
        self.f.flush()

    def close(self) -> None:
        self.f.close()


def _mend_last_line(path: Path) -> None:
    """End the file with a whole line: a last line without its newline is a row cut short by a kill (dropped:
    :func:`read_rows` never counted it) or, if it parses, a whole row whose newline was lost (the newline added)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            size = f.tell()
            if size == 0:
                return
            f.seek(max(0, size - (1 << 20)))  # a row is a few kB: its start is within the last MB
            tail = f.read()
            if b"\n" not in tail and len(tail) < size:  # a longer one: its start is further back
                f.seek(0)
                tail = f.read()
    except FileNotFoundError:
        return
    if tail.endswith(b"\n"):
        return
    cut = tail.rfind(b"\n") + 1  # 0 when the whole tail is one line
    try:
        whole = isinstance(json.loads(tail[cut:]), dict)
    except ValueError:
        whole = False
    with open(path, "r+b") as f:
        if whole:
            f.seek(0, 2)
            f.write(b"\n")
        else:
            f.truncate(size - (len(tail) - cut))
