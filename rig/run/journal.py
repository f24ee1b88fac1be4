"""Crash-safe signals: a journal of every finished row, written while a real-time run goes, and recovery from it.

During a ``--realtime`` run a separate process (:func:`_journal_main`) attaches to the loop's shared buffers and
appends the rows finished since its last visit to ``signals.journal.arrows`` (an Arrow IPC stream: one record batch
per visit, every :data:`INTERVAL_S`), so nothing runs inside a tick and a ``kill -9`` of the rig at any moment leaves
the signals up to a fraction of a second before it. If the rig process dies, the kernel tells the journal process
(``PR_SET_PDEATHSIG``) and it writes the rows that were finished before it exits. When the run ends normally the
journal is deleted once ``signals.parquet`` is safely on disk.

A run directory left with a ``RUNNING`` record is completed by :func:`recover` (``rig recover DIR``, and the next
command that meets the directory): ``signals.parquet`` and ``timing.parquet`` from the journal, and the record with
outcome ``ABORTED`` and what survived. Lockstep runs are not journaled: they take seconds and a seeded run is
reproduced bit for bit by running it again.
"""

from __future__ import annotations

import errno
import multiprocessing as mp
import os
import platform
import queue
import re
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from rig.core.errors import InputError, RigError
from rig.core.metrics import percentile_us
from rig.record import files as records
from rig.record.schema import EndedBy, Event, Outcome, RunRecord
from rig.run.buffers import Buffers
from rig.run.children import report_failed, start_child, start_helper
from rig.run.layout import SignalLayout

JOURNAL_FILE = records.JOURNAL_FILE
INTERVAL_S = 0.25
FSYNC_EVERY_S = 2.0
TIMING_COLUMNS = ("late_us", "work_us")
#: what the journal process measures of itself, in a shared array the rig reads at the run's end (s): the longest
#: gap between two visits (rows reach the page cache: a crash of any process keeps them) and between two fsyncs
#: (rows reach the disk: a power cut keeps them)
STATS = ("max_append_gap_s", "max_fsync_gap_s")


# ---------------------------------------------------------------------------------------------------------------
# writing (the journal process)


class _Stop(Exception):
    pass


def _parent_died(signum, frame):
    raise _Stop


class _JournalStream:
    """The journal file: one Arrow record batch per append of the rows finished since the last one."""

    def __init__(self, path: Path, buf: Buffers, layout: SignalLayout, stats: Any = None) -> None:
        self.buf, self.layout = buf, layout
        self.f = open(path, "wb")
        self.written = 0
        # the schema and a first, empty batch go out before the rig is told the journal is ready: under load the
        # first batch's one-time costs (pyarrow's writer, its kernels) kept the file empty for 4-16 s into the loop
        empty = self._batch(0, 0)
        self.writer: Any = pa.ipc.new_stream(self.f, empty.schema)
        self.writer.write_batch(empty)
        self.f.flush()
        os.fsync(self.f.fileno())
        self.last_sync_s = self.last_append_s = time.monotonic()
        #: what the journal held (shared with the rig: :data:`STATS`): its longest gaps between appends and fsyncs
        self.stats = stats if stats is not None else [0.0] * len(STATS)

    def _batch(self, a: int, b: int) -> pa.RecordBatch:
        cols, timing = self.layout.columns(self.buf, a, b)
        cols.update({k: timing[k] for k in TIMING_COLUMNS})
        return pa.record_batch({k: pa.array(v) for k, v in cols.items()})

    def append(self, upto: int) -> None:
        """Rows [written, upto) onto the file, flushed into the page cache (survives the death of any process)
        and now and then fsync'ed onto the disk (survives a power cut too)."""
        now = time.monotonic()
        self.stats[0] = max(self.stats[0], now - self.last_append_s)
        self.last_append_s = now
        if upto <= self.written:
            return
        self.writer.write_batch(self._batch(self.written, upto))
        self.f.flush()
        self.written = upto
        if now - self.last_sync_s > FSYNC_EVERY_S:
            os.fsync(self.f.fileno())
            done = time.monotonic()
            self.stats[1] = max(self.stats[1], done - self.last_sync_s)
            self.last_sync_s = done

    def follow(self, stop_evt, final_rows) -> None:
        """Append the finished rows every INTERVAL_S until told to stop, then up to the run's last row; if the rig
        dies (SIGTERM from the kernel), what it finished."""
        try:
            while not stop_evt.is_set():
                self.append(self.buf.finished_rows(self.written))
                stop_evt.wait(INTERVAL_S)
            self.append(final_rows.value)
        except _Stop:
            self.append(self.buf.finished_rows(self.written))

    def close(self) -> None:
        try:
            if self.writer is not None:
                self.writer.close()
            self.f.flush()
            os.fsync(self.f.fileno())
            self.f.close()
        except OSError:
            pass


def _journal_main(cfg: dict, ready_q, stop_evt, final_rows, stats=None) -> None:
    """Attach the shared buffers, then append the finished rows every INTERVAL_S until told to stop."""
    signal.signal(signal.SIGTERM, _parent_died)
    start_child()
    buf = None
    stream = None
    try:
        layout = SignalLayout.from_plain(cfg["layout"])
        buf = Buffers.attach(cfg["shm"], layout)
        stream = _JournalStream(Path(cfg["path"]), buf, layout, stats)
        ready_q.put(("ready", None))
        stream.follow(stop_evt, final_rows)
    except Exception as e:  # noqa: BLE001 - reported to the rig, which keeps running without a journal
        report_failed(ready_q, e)
    finally:
        if stream is not None:
            stream.close()
        if buf is not None:
            buf.release()


@dataclass
class Journal:
    """The journal process of one real-time run, owned by the rig."""

    path: Path
    proc: Any
    stop_evt: Any
    final_rows: Any
    ready_q: Any
    stats: Any = None

    @classmethod
    def start(cls, path: Path, buf: Buffers, layout: SignalLayout, timeout_s: float = 30.0) -> Journal:
        """Start the journal process and wait until it has the buffers; raises RuntimeError if it cannot."""
        ctx = mp.get_context("spawn")
        ready_q, stop_evt, final_rows = ctx.Queue(), ctx.Event(), ctx.Value("q", 0)
        stats = ctx.Array("d", len(STATS), lock=False)  # written by the journal alone, read once it has stopped
        cfg = {"shm": buf.shared_name, "layout": layout.to_plain(), "path": str(path)}
        proc = ctx.Process(
            target=_journal_main, name="rig-journal", daemon=True, args=(cfg, ready_q, stop_evt, final_rows, stats)
        )
        start_helper(proc)
        j = cls(Path(path), proc, stop_evt, final_rows, ready_q, stats)
        try:
            kind, msg = ready_q.get(timeout=timeout_s)
        except queue.Empty:
            j.stop(0)
            raise RuntimeError(f"the journal process was not ready after {timeout_s:g} s") from None
        if kind != "ready":
            j.stop(0)
            raise RuntimeError(f"the journal process failed: {msg}")
        return j

    def stop(self, rows: int, timeout_s: float = 30.0) -> dict[str, float]:
        """Tell it the run ended with ``rows`` rows, and wait for it to write them; returns what it held
        (:data:`STATS`, s)."""
        self.final_rows.value = rows
        self.stop_evt.set()
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(2.0)
        return {k: round(float(v), 6) for k, v in zip(STATS, self.stats or [], strict=False)}


# ---------------------------------------------------------------------------------------------------------------
# reading and recovery


def _start_ticks(pid: int) -> int | None:
    """The start time of process ``pid`` since boot (clock ticks, /proc/PID/stat field 22); None if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return int(stat[stat.rindex(")") + 2 :].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def process_identity() -> dict[str, Any]:
    """This process as a RUNNING record names it: host, pid and start time (a pid alone can be reused)."""
    return {"node": platform.node(), "pid": os.getpid(), "start_ticks": _start_ticks(os.getpid())}


def still_running(process: dict[str, Any] | None) -> bool:
    """Whether the process a RUNNING record names (its ``process`` section) is alive on this host (unknowable
    elsewhere: False)."""
    proc = process or {}
    if not isinstance(proc, dict) or proc.get("node") != platform.node() or not isinstance(proc.get("pid"), int):
        return False
    start = _start_ticks(proc["pid"])
    return start is not None and start == proc.get("start_ticks")


#: what every message of an Arrow IPC stream starts with (its continuation marker)
_STREAM_MARK = b"\xff\xff\xff\xff"


def read_journal(path: Path) -> tuple[dict[str, np.ndarray], int]:
    """The columns of every complete batch of a journal (a batch cut short by a crash is dropped, and so is the
    schema that the writer writes with the first batch) and the count of batches read. Raises InputError if the
    file is not a journal at all."""
    batches = []
    if Path(path).stat().st_size == 0:  # the process died before the first batch
        return {}, 0
    try:
        with pa.OSFile(str(path), "rb") as f:
            reader = pa.ipc.open_stream(f)
            while True:
                try:
                    batches.append(reader.read_next_batch())
                except StopIteration:
                    break
                except (pa.ArrowInvalid, OSError):  # the last batch, cut short by the crash
                    break
    except (pa.ArrowInvalid, OSError) as e:
        with open(path, "rb") as f:
            head = f.read(len(_STREAM_MARK))
        if _STREAM_MARK.startswith(head):  # the stream's first message, cut short by the crash: no batch
            return {}, 0
        raise InputError(f"{path}: not a readable journal ({e})") from None
    if not batches:
        return {}, 0
    table = pa.Table.from_batches(batches)
    return {name: table.column(name).to_numpy() for name in table.column_names}, len(batches)


def recover(run_dir: Path) -> RunRecord | None:
    """Complete the record of a run whose process died (outcome ``RUNNING``): signals and timing from the journal
    if there is one, outcome ABORTED. A finished run whose ``signals.parquet`` could not be written (a full disk)
    but whose journal holds rows gets them back, its outcome kept (:func:`_recover_finished`). Returns the new
    record, or None when there was nothing to recover. On a full disk the record still goes, over the room the
    RUNNING record kept (:data:`rig.record.files.RECORD_RESERVE_BYTES`), and the journal stays for a later
    ``rig recover`` to write the signals from.

    Raises InputError when ``run_dir`` holds no readable record, or when its run is still going; RigError (one
    line: which file, what happened, what to do) when the signals or the record cannot be written — the signals
    after the record is completed ABORTED, the record with the run left RUNNING and its journal untouched.
    """
    run_dir = Path(run_dir)
    raw = records.read_record(run_dir)
    if raw.get("outcome") != Outcome.RUNNING:  # a finished run: its verdict is not recover's to change
        return _recover_finished(run_dir, raw)
    rec = RunRecord.from_json_dict(raw, run_dir / records.RECORD_FILE)
    if still_running(rec.process):
        raise InputError(f"{run_dir}: the run is still going (process {rec.process['pid']}); nothing to recover")
    journal = run_dir / JOURNAL_FILE
    cols: dict[str, np.ndarray] = {}
    n_batches = 0
    journal_bytes = journal.stat().st_size if journal.is_file() else None
    if journal_bytes:
        cols, n_batches = read_journal(journal)
    died = time.strftime(
        "%Y-%m-%dT%H:%M:%S",
        time.gmtime(os.path.getmtime(run_dir / records.RECORD_FILE if journal_bytes is None else journal)),
    )
    # whatever else the run wrote before it died (a recording, a backend's log) is listed as it is
    own = {records.RECORD_FILE, records.SIGNALS_FILE, records.TIMING_FILE, JOURNAL_FILE}
    artifacts = sorted(p.name for p in run_dir.iterdir() if p.is_file() and p.name not in own and p.name[0] != ".")
    rows = len(cols.get("tick", ()))
    unwritten = None
    if rows:
        period_s = float(rec.loaded_profile.get("period_s") or 1e-3)
        timing = _split_timing(cols)
        rec.loop = _loop_figures(timing)
        unwritten = _write_recovered_signals(run_dir, cols, timing)
        if unwritten is None:
            reason = _died_reason(cols, n_batches, period_s)
            artifacts += [records.SIGNALS_FILE, records.TIMING_FILE]
        else:  # the journal stays the one copy of the rows, and the reason says what to do with it
            reason = (
                f"{_died_when(cols, period_s)}; its {rows} rows are in its journal {JOURNAL_FILE} ({n_batches} "
                f"batches), not yet in {records.SIGNALS_FILE}: could not write it ({unwritten}); free space and run "
                f"rig recover {run_dir} again"
            )
            artifacts += [JOURNAL_FILE]
    else:
        reason = _no_rows_reason(rec, journal_bytes)
        rec.loop = {"ticks": 0}
        if journal_bytes:  # bytes but no complete batch: kept as it is, for whoever wants to look
            artifacts += [JOURNAL_FILE]
    rec.outcome = Outcome.ABORTED
    rec.outcome_reason = reason
    rec.ended_by = EndedBy.KILLED
    rec.ended_utc = None
    rec.recovered = {"at_utc": records.utc_now(), "journal_rows": rows, "process_died_by_utc": died + "Z"}
    if unwritten is not None:
        rec.recovered["unwritten"] = f"{records.SIGNALS_FILE}: {unwritten}"
    rec.metrics = rec.metrics  # kept as they were, or {}: every finished record has these sections
    rec.measurements = rec.measurements
    rec.events = [*rec.events, Event(t_s=None, state="fault", message=f"recovered: {reason}")]
    rec.artifacts = artifacts + [records.RECORD_FILE]
    kept = f" and its journal {JOURNAL_FILE} kept" if journal_bytes else ""
    _write_record(run_dir, rec, f"the run stays RUNNING{kept}")
    if unwritten is not None:
        raise RigError(
            f"{run_dir / records.SIGNALS_FILE}: cannot write it ({unwritten}); the record is completed ABORTED and "
            f"the journal {JOURNAL_FILE} kept: free space and run rig recover {run_dir} again"
        )
    if rows or journal_bytes == 0:  # an empty journal holds nothing the record does not say
        journal.unlink()
    return rec


def nothing_to_recover(run_dir: Path) -> str:
    """Why :func:`recover` had nothing to do for ``run_dir`` (a finished run), in a few words for the user."""
    run_dir = Path(run_dir)
    outcome = records.read_record(run_dir).get("outcome")
    if (run_dir / records.SIGNALS_FILE).exists():
        return f"the run finished ({outcome}) and its {records.SIGNALS_FILE} is there"
    journal = run_dir / JOURNAL_FILE
    if not journal.is_file():
        return f"the run finished ({outcome}) with no {records.SIGNALS_FILE} and no journal to rebuild it from"
    return (
        f"the run finished ({outcome}); its journal holds no row (the disk filled, or the run ended, before the "
        "journal's first write)"
    )


def _recover_finished(run_dir: Path, raw: dict[str, Any]) -> RunRecord | None:
    """The rows of a finished run's journal, written as its signals when ``signals.parquet`` is missing (the disk
    filled before it was written, and the journal stayed); the outcome, the reason, the metrics and the loop's
    figures (computed from the whole run in memory) stay the run's own — but for a killed run whose recovery could
    not write them (a full disk): its reason said the rows were not yet written, and now says they are. None when
    there is nothing to recover. Raises RigError when the signals or the record cannot be written."""
    journal = run_dir / JOURNAL_FILE
    if not journal.is_file() or (run_dir / records.SIGNALS_FILE).exists():
        return None
    rec = RunRecord.from_json_dict(raw, run_dir / records.RECORD_FILE)
    cols, n_batches = read_journal(journal)
    rows = len(cols.get("tick", ()))
    if not rows:
        return None
    earlier = dict(rec.recovered or {})
    if earlier.get("unwritten"):
        rec.outcome_reason = _died_reason(cols, n_batches, float(rec.loaded_profile.get("period_s") or 1e-3))
    timing = _split_timing(cols)
    unwritten = _write_recovered_signals(run_dir, cols, timing)
    if unwritten is not None:
        raise RigError(
            f"{run_dir / records.SIGNALS_FILE}: cannot write it ({unwritten}); the record is unchanged and the "
            f"journal {JOURNAL_FILE} kept: free space and run rig recover {run_dir} again"
        )
    ticks = rec.loop.get("ticks")
    of = f" of the run's {ticks}" if isinstance(ticks, int) and ticks != rows else ""
    note = (
        f"{rows}{of} rows recovered from the journal into {records.SIGNALS_FILE} ({n_batches} batches); the "
        "outcome is the run's own"
    )
    earlier.pop("unwritten", None)
    rec.recovered = {**earlier, "at_utc": records.utc_now(), "journal_rows": rows, "note": note}
    rec.events = [*rec.events, Event(t_s=None, state="done", message=f"recovered: {note}")]
    kept = [a for a in rec.artifacts if a not in (JOURNAL_FILE, records.RECORD_FILE)]
    new = [a for a in (records.SIGNALS_FILE, records.TIMING_FILE) if a not in kept]
    rec.artifacts = kept + new + [records.RECORD_FILE]
    _write_record(run_dir, rec, f"the record is as it was and the journal {JOURNAL_FILE} kept")
    journal.unlink()
    return rec


def _os_reason(e: OSError) -> str:
    """What the OS said, in its words (``No space left on device``): Arrow's errors carry the errno in their
    text only."""
    code = e.errno
    if code is None:
        m = re.search(r"\[errno (\d+)\]", str(e))
        code = int(m.group(1)) if m else None
    return os.strerror(code) if code else (e.strerror or str(e))


def _write_record(run_dir: Path, rec: RunRecord, otherwise: str) -> None:
    """``rec`` as the run's record.json: a new file, or on a full disk written over the room the RUNNING record
    kept. Raises RigError (what it could not write and ``otherwise``: the state it leaves) if neither goes."""
    path = run_dir / records.RECORD_FILE
    data = rec.to_json_dict()
    try:
        records.write_json(path, data)
    except OSError as e:
        try:
            if e.errno != errno.ENOSPC:
                raise
            records.write_json_over(path, data)
        except OSError:
            raise RigError(
                f"{path}: cannot write the record ({_os_reason(e)}); {otherwise}: free space and run rig recover "
                f"{run_dir} again"
            ) from None


def _split_timing(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The journal's timing columns, taken out of ``cols`` (what remains are the signals), with the tick."""
    return {"tick": cols["tick"], **{k: cols.pop(k) for k in TIMING_COLUMNS if k in cols}}


def _write_recovered_signals(run_dir: Path, cols: dict[str, np.ndarray], timing: dict[str, np.ndarray]) -> str | None:
    """signals.parquet and timing.parquet from the journal's columns; None, or what the OS said when they could
    not be written (a full disk) — then neither is left, so that the journal is the one copy a later recovery
    writes both from."""
    written = []
    try:
        for name, columns, meta in (
            (records.SIGNALS_FILE, cols, {"rig.recovered_from": JOURNAL_FILE}),
            (records.TIMING_FILE, timing, None),
        ):
            records.write_parquet(run_dir / name, columns, meta)
            written.append(name)
    except OSError as e:
        for name in written:
            (run_dir / name).unlink(missing_ok=True)
        return _os_reason(e)
    return None


def _loop_figures(timing: dict[str, np.ndarray]) -> dict[str, Any]:
    """The record's ``loop`` section from the journal's timing columns (µs)."""
    late = timing.get("late_us", np.zeros(0)) * 1e3
    work = timing.get("work_us", np.zeros(0)) * 1e3
    return {
        "ticks": len(timing["tick"]),
        "late_p99_us": percentile_us(late, 99),
        "work_p99_us": percentile_us(work, 99),
        "late_max_us": float(np.max(late)) / 1e3 if len(late) else None,
    }


def _died_when(cols: dict[str, np.ndarray], period_s: float) -> str:
    """When a killed run's process died, by the journal's last row (``period_s``: the tick's)."""
    last = int(cols["tick"][-1])
    return f"the rig process died during the run, after tick {last} (t = {last * period_s:.3f} s)"


def _died_reason(cols: dict[str, np.ndarray], n_batches: int, period_s: float) -> str:
    """The outcome's reason of a killed run whose journal's rows were recovered."""
    return f"{_died_when(cols, period_s)}; {len(cols['tick'])} rows recovered from the journal ({n_batches} batches)"


def _no_rows_reason(rec: RunRecord, journal_bytes: int | None) -> str:
    """The outcome's reason of a killed run with no row to recover: a lockstep run keeps its signals in memory; a
    real-time run's journal was empty, cut short before its first batch, or never there."""
    if not rec.realtime:
        return (
            "the rig process died before any signal reached the disk (a lockstep run keeps its signals in "
            "memory until the end: run it again, a seeded run is reproduced bit for bit)"
        )
    if journal_bytes == 0:
        return (
            f"the rig process died before any row reached its journal ({JOURNAL_FILE} was empty: the process "
            "died, or the disk filled, before the journal's first write); the run's signals are lost"
        )
    if journal_bytes is not None:
        return (
            f"the rig process died before a complete batch of rows reached its journal ({JOURNAL_FILE} holds "
            "none: its first write was cut short); the run's signals are lost"
        )
    return (
        f"the rig process died and left no journal ({JOURNAL_FILE}: the journal process did not start, or the "
        "process died before it did); the run's signals are lost"
    )
