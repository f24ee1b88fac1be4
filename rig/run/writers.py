"""The files of a run's record, each written by one writer (as OpenHTF's output callbacks).

A writer may start something before the loop (:meth:`Writer.start`: the live telemetry sender) and writes its
files after it (:meth:`Writer.finish`, returning the artefacts it wrote). The supervisor calls every writer in
:data:`WRITERS` with the same :class:`RunContext`; backends contribute their own files and record sections through
the backend contract (``artifacts()``, ``record_sections()``), so nothing here names a backend.
"""

from __future__ import annotations

import errno
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from rig.controllers.base import Controller, learned_state_of
from rig.drivers.base import Backend
from rig.record import files as records
from rig.record.schema import Event, Outcome, RunRecord
from rig.run.buffers import Buffers
from rig.run.journal import FSYNC_EVERY_S as JOURNAL_FSYNC_EVERY_S
from rig.run.journal import INTERVAL_S as JOURNAL_INTERVAL_S
from rig.run.journal import JOURNAL_FILE, Journal
from rig.run.layout import SignalLayout
from rig.run.live_sender import LiveSender
from rig.run.loop import LoopResult
from rig.run.readout import Readout
from rig.run.telemetry import RRD_FILE, Mode, write_recording

if TYPE_CHECKING:
    from rig.run.plan import RunPlan

CONTROLLER_STATE_FILE = "controller_state.json"


@dataclass
class RunContext:
    """One run as it goes: the plan, the record being built, and what the session and the loop produced."""

    plan: RunPlan
    out_dir: Path
    record: RunRecord
    writers: list[Writer]
    events: list[Event] = field(default_factory=list)
    listeners: list[Callable[[Event], None]] = field(default_factory=list)
    backend: Backend | None = None
    controller: Controller | None = None
    buffers: Buffers | None = None
    result: LoopResult | None = None
    columns: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0
    cpu_s: float | None = None
    outcome: Outcome | None = None
    held_signals: list[str] = field(default_factory=list)
    #: the columns of the record (the plan's; the session's if the backend or controller instance names others)
    layout: SignalLayout = field(init=False)

    def __post_init__(self) -> None:
        self.layout = self.plan.layout

    def event(self, state: str, msg: str, t_s: float | None = None) -> None:
        """A supervisor event (state change, trip, fault) for the record and any live listener; ``t_s``: the run's
        time (s), None before the loop."""
        # the rig's own values, typed already: not validated again
        ev = Event.model_construct(t_s=t_s, state=state, message=msg)
        self.events.append(ev)
        for listener in self.listeners:
            listener(ev)

    def wants_shared_buffers(self) -> bool:
        """Whether some writer reads the buffers from another process while the loop runs."""
        return any(w.needs_shared_buffers(self) for w in self.writers)

    def columns_fn(self, a: int, b: int):
        """Signals and timing of rows [a, b) (for writers that send in batches)."""
        assert self.buffers is not None
        return self.layout.columns(self.buffers, a, b)


class Writer(Protocol):
    """One part of the record."""

    def needs_shared_buffers(self, ctx: RunContext) -> bool:
        """True if :meth:`start` hands the buffers to another process."""

    def start(self, ctx: RunContext) -> None:
        """Before the loop (the backend is created, not yet open)."""

    def finish(self, ctx: RunContext) -> list[str]:
        """After the loop and the safe state: write the files; return their names (relative to the run dir)."""


class _Base:
    def needs_shared_buffers(self, ctx: RunContext) -> bool:
        return False

    def start(self, ctx: RunContext) -> None:
        return None

    def finish(self, ctx: RunContext) -> list[str]:
        return []


class ReadoutWriter(_Base):
    """No file: the live readout of a real-time run (:mod:`rig.run.readout`), from before the loop until just after
    it, so that its last line comes before the run's report."""

    def __init__(self) -> None:
        self.readout: Readout | None = None

    def needs_shared_buffers(self, ctx: RunContext) -> bool:
        return ctx.plan.realtime and ctx.plan.readout != "off"

    def start(self, ctx: RunContext) -> None:
        if not self.needs_shared_buffers(ctx):
            return
        assert ctx.buffers is not None
        try:
            self.readout = Readout.start(ctx.buffers, ctx.layout)
        except RuntimeError as e:  # the run goes on; only its readout is lost
            ctx.plan.announce(f"live readout: {e}")

    def finish(self, ctx: RunContext) -> list[str]:
        if self.readout is not None:
            failed = self.readout.stop()
            self.readout = None
            if failed:
                ctx.plan.announce(f"live readout: {failed}")
        return []


class ControllerStateWriter(_Base):
    """``controller_state.json``: what a learning controller learned, for ``--warm-start``."""

    def finish(self, ctx: RunContext) -> list[str]:
        learned = learned_state_of(ctx.controller) if ctx.controller is not None else None
        if learned is None:
            return []
        rows = ctx.result.rows if ctx.result else 0
        learned["run"] = {"profile": ctx.plan.spec.name, "seed": ctx.plan.seed, "ticks": rows, "outcome": ctx.outcome}
        records.write_json(ctx.out_dir / CONTROLLER_STATE_FILE, learned)
        return [CONTROLLER_STATE_FILE]


class SignalsWriter(_Base):
    """``signals.parquet`` (every tick's signals) and ``timing.parquet`` (its wall-clock timing)."""

    def finish(self, ctx: RunContext) -> list[str]:
        if not ctx.columns or not ctx.plan.keep_signals:
            return []
        plan = ctx.plan
        meta = {"rig.profile": plan.spec.name, "rig.controller": plan.controller_name, "rig.seed": str(plan.seed)}
        safe = ctx.record.safe_stop or {}
        if safe.get("sent"):  # the command after the last row: the valve was centred when the run ended
            meta["rig.safe_command_v"] = repr(float(safe["command_v"]))
            meta["rig.safe_command_after_tick"] = str(safe["after_tick"])
        records.write_parquet(ctx.out_dir / records.SIGNALS_FILE, ctx.columns, meta)
        records.write_parquet(ctx.out_dir / records.TIMING_FILE, ctx.timing)
        return [records.SIGNALS_FILE, records.TIMING_FILE]


class JournalWriter(_Base):
    """``signals.journal.arrows`` while a real-time run goes (rig.run.journal): the rows reach the disk every 0.25 s, so
    a run killed outright keeps them. Deleted once ``signals.parquet`` is written."""

    def __init__(self) -> None:
        self.journal: Journal | None = None

    def needs_shared_buffers(self, ctx: RunContext) -> bool:
        return ctx.plan.realtime

    def start(self, ctx: RunContext) -> None:
        if not self.needs_shared_buffers(ctx):
            return
        plan = ctx.plan
        assert ctx.buffers is not None
        try:
            self.journal = Journal.start(ctx.out_dir / JOURNAL_FILE, ctx.buffers, ctx.layout)
            ctx.record.journal = {"file": JOURNAL_FILE, "interval_s": JOURNAL_INTERVAL_S,
                                  "fsync_every_s": JOURNAL_FSYNC_EVERY_S}  # fmt: skip
        except RuntimeError as e:  # the run goes on; only its crash safety is lost, and the record says so
            ctx.record.journal = {"error": str(e)}
            plan.announce(f"journal: {e}; this run's signals reach the disk only at its end")

    def finish(self, ctx: RunContext) -> list[str]:
        if self.journal is None:
            return []
        held = self.journal.stop(ctx.result.rows if ctx.result else 0)
        if isinstance(ctx.record.journal, dict):  # the bound it held, beside the one it promises (interval_s)
            ctx.record.journal.update(held)
        path = ctx.out_dir / JOURNAL_FILE
        if (ctx.out_dir / records.SIGNALS_FILE).exists():
            path.unlink(missing_ok=True)
            return []
        return [JOURNAL_FILE] if path.exists() else []  # signals.parquet could not be written: the journal stays


class TelemetryWriter(_Base):
    """``run.rrd`` and the live Rerun stream: a sender process during a real-time run, else sent after the loop."""

    def __init__(self) -> None:
        self.sender: LiveSender | None = None

    def _mode(self, ctx: RunContext) -> Mode:
        return ctx.plan.telemetry

    def needs_shared_buffers(self, ctx: RunContext) -> bool:
        return ctx.plan.realtime and self._mode(ctx).name != "off"

    def start(self, ctx: RunContext) -> None:
        if not self.needs_shared_buffers(ctx):
            return
        plan, buf = ctx.plan, ctx.buffers
        assert buf is not None
        sender = LiveSender(
            ctx.out_dir / RRD_FILE, self._mode(ctx), ctx.out_dir.name, buf, ctx.layout, **plan.telemetry_debug
        )
        if not sender.start(announce=plan.announce):
            ctx.record.telemetry_notes = sender.notes
            sender.finish(0, timeout_s=5.0)
            return
        self.sender = sender
        for ev in ctx.events:
            sender.event(ev)
        ctx.listeners.append(sender.event)

    def finish(self, ctx: RunContext) -> list[str]:
        mode = self._mode(ctx)
        if mode.name == "off" or ctx.buffers is None:
            return []
        ctx.record.telemetry = report = self._send(ctx, mode)
        rrd = ctx.out_dir / RRD_FILE
        if (report.get("error") or not report.get("rrd")) and _disk_full(ctx.out_dir):
            # telemetry never fails a run, but a disk that filled up loses part of the record: drop the cut-short
            # recording (it frees room for the rest) and let the outcome say what happened
            rrd.unlink(missing_ok=True)
            raise OSError(errno.ENOSPC, f"No space left on device for {RRD_FILE} (removed the partial recording)")
        return [RRD_FILE] if rrd.exists() else []

    def _send(self, ctx: RunContext, mode: Mode) -> dict:
        """Finish the live sender, or send the whole run now; never raises (telemetry must not fail a run)."""
        rows = ctx.result.rows if ctx.result else 0
        notes: list[str] = []
        try:
            if self.sender is not None:
                report = self.sender.finish(rows)
                if report is not None and report.get("rrd") and report["rows_sent"] + report["rows_dropped"] >= rows:
                    return report
                notes.append("the live sender did not finish; the recording was written again after the run")
                notes += (report or {}).get("notes", [])
            if _disk_full(ctx.out_dir):
                notes.append("no space left on the device: the recording was not written again")
                return {"mode": mode.name, "error": "no space left on device", "notes": notes}
            rep = write_recording(
                ctx.out_dir / RRD_FILE,
                mode if self.sender is None else Mode("save"),
                ctx.out_dir.name,
                rows,
                ctx.columns_fn,
                ctx.plan.period_s,
                ctx.events,
                ctx.plan.announce,
            )
            rep.notes = notes + rep.notes
            return rep.as_dict()
        except Exception as e:  # noqa: BLE001 - the run's record and signals are already safe on disk
            print(f"rig: telemetry: {type(e).__name__}: {e}", file=sys.stderr)
            return {"mode": mode.name, "error": f"{type(e).__name__}: {e}", "notes": notes}


def _disk_full(path: Path, min_free_bytes: int = 1 << 20) -> bool:
    try:
        return shutil.disk_usage(path).free < min_free_bytes
    except OSError:
        return False


#: the writers of every run, in the order they write
WRITERS: tuple[type[_Base], ...] = (ReadoutWriter, ControllerStateWriter, SignalsWriter, JournalWriter, TelemetryWriter)
