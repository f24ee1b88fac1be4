"""The live sender process of a real-time run: reads finished rows from the loop's shared buffers and sends them
to Rerun, never from inside a tick.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import time
import traceback
from pathlib import Path
from typing import Any

from rig.record.schema import Event
from rig.run.buffers import Buffers
from rig.run.children import start_child, start_helper
from rig.run.layout import SignalLayout
from rig.run.telemetry import (
    BATCH_ROWS,
    Mode,
    TelemetryReport,
    entity_groups,
    keep_serving,
    open_recording,
    prime_recording,
    send_events,
    send_rows,
    viewer_reachable,
)

#: columns the sender adds to the layout's: the loop's timing (µs) and the cumulative count of missed ticks
TIMING_SERIES = ["late_us", "work_us", "missed_ticks"]


class _Stream:
    """The sending side of the sender process: one recording, the rows sent so far, and what it reports."""

    def __init__(self, cfg: dict[str, Any], buf: Buffers, layout: SignalLayout, report: TelemetryReport) -> None:
        self.cfg, self.buf, self.layout, self.report = cfg, buf, layout, report
        self.period_s = layout.period_s
        self.sent = 0
        self.rec: Any = None
        self.address: str | None = None
        self.reachable: bool | None = None
        self.last_probe_s = time.monotonic()
        self.groups = entity_groups([*layout.names, *TIMING_SERIES])

    def open(self, ready_q) -> None:
        """The recording with the mode's sinks, every entity primed, and whether a viewer is there."""
        self.rec, self.address = open_recording(
            self.cfg["recording_id"],
            Path(self.cfg["rrd"]),
            Mode(self.cfg["mode"], self.cfg["url"]),
            lambda m: ready_q.put(("note", m)),
            self.report.notes,
        )
        self.report.viewer = self.address
        prime_recording(self.rec, self.groups)
        self.rec.flush(timeout_sec=5.0)
        self.reachable = viewer_reachable(self.address)

    def follow(self, stop_evt, final_rows) -> None:
        """One batch of finished rows per wake-up while the loop runs (the oldest dropped beyond ``max_lag_s``),
        then every row up to the run's last."""
        max_lag = int(self.cfg["max_lag_s"] / self.period_s)
        while True:
            done = stop_evt.is_set()
            avail = final_rows.value if done else self.buf.finished_rows(self.sent)
            if not done and avail - self.sent > max_lag:
                skip = avail - self.sent - max_lag
                self.report.rows_dropped += skip
                self.sent += skip
            while self.sent < avail:
                self._send(min(avail, self.sent + BATCH_ROWS))
                if not done:
                    break  # one batch per wake-up while live; catch up at the end
            if done and self.sent >= avail:
                return
            self._probe_viewer()
            time.sleep(self.cfg["interval_s"])

    def _send(self, upto: int) -> None:
        cols, timing = self.layout.columns(self.buf, self.sent, upto)
        t0 = time.perf_counter()
        self.report.samples_sent += send_rows(self.rec, cols, timing, self.groups, self.period_s, self.sent)
        self.report.max_batch_ms = max(self.report.max_batch_ms, (time.perf_counter() - t0) * 1e3)
        self.report.batches += 1
        self.report.rows_sent += upto - self.sent
        self.sent = upto
        if self.cfg.get("debug_batch_delay_s"):
            time.sleep(self.cfg["debug_batch_delay_s"])

    def _probe_viewer(self) -> None:
        """Note, once a second at most, a viewer that went away or came back."""
        if not self.address or time.monotonic() - self.last_probe_s <= 1.0:
            return
        self.last_probe_s = time.monotonic()
        now = viewer_reachable(self.address)
        if now != self.reachable:
            self.report.notes.append(
                f"viewer at {self.address} {'came back' if now else 'went away'} at row {self.sent}"
            )
            self.reachable = now

    def close(self, events_q) -> None:
        """The supervisor's events, then everything flushed into run.rrd (and to the viewer)."""
        events = []
        while True:
            try:
                events.append(events_q.get_nowait())
            except queue.Empty:
                break
        send_events(self.rec, events)
        self.rec.flush(timeout_sec=10.0)
        self.report.rrd = Path(self.cfg["rrd"]).name


def _sender_main(cfg: dict, ready_q, result_q, events_q, stop_evt, final_rows, release_evt) -> None:
    """The sender process: attach the shared buffers, prime the recording, then send finished rows every ~25 ms."""
    report: TelemetryReport | None = TelemetryReport(cfg["mode"], live=True)
    buf = None
    # The rig process owns this one: if the rig dies outright the kernel ends this process too, so that no server
    # outlives it.
    start_child()
    try:
        layout = SignalLayout.from_plain(cfg["layout"])
        buf = Buffers.attach(cfg["shm"], layout)
        if cfg.get("debug_fail"):
            raise RuntimeError("debug_fail: the sender was told to fail at start")
        assert report is not None
        stream = _Stream(cfg, buf, layout, report)
        stream.open(ready_q)
        ready_q.put(("ready", None))
        stream.follow(stop_evt, final_rows)
        stream.close(events_q)
        if Mode(cfg["mode"], cfg["url"]).serves:
            result_q.put(report.as_dict())
            report = None
            release_evt.wait()  # keep serving until the rig is told to stop
        stream.rec.disconnect()
    except BaseException as e:  # noqa: BLE001 - reported to the supervisor, which falls back
        if report is not None:
            report.notes.append(f"sender failed: {type(e).__name__}: {e}")
            report.notes.append(traceback.format_exc(limit=3))
        try:
            ready_q.put(("failed", repr(e)))
        except Exception:  # noqa: BLE001
            pass
    finally:
        if buf is not None:
            buf.release()
        if report is not None:
            result_q.put(report.as_dict())


class LiveSender:
    """Owns the sender process of a real-time run."""

    def __init__(
        self,
        rrd: Path,
        mode: Mode,
        recording_id: str,
        buf: Buffers,
        layout: SignalLayout,
        max_lag_s: float = 1.0,
        interval_s: float = 0.025,
        debug_batch_delay_s: float = 0.0,
        debug_fail: bool = False,
    ) -> None:
        ctx = mp.get_context("spawn")
        self.ready_q, self.result_q, self.events_q = ctx.Queue(), ctx.Queue(), ctx.Queue()
        self.stop_evt = ctx.Event()
        self.release_evt = ctx.Event()
        self.final_rows = ctx.Value("q", 0)
        self.serving = mode.serves
        cfg = {
            "shm": buf.shared_name,
            "layout": layout.to_plain(),
            "mode": mode.name,
            "url": mode.url,
            "rrd": str(rrd),
            "recording_id": recording_id,
            "max_lag_s": max_lag_s,
            "interval_s": interval_s,
            "debug_batch_delay_s": debug_batch_delay_s,
            "debug_fail": debug_fail,
        }
        self.proc = ctx.Process(
            target=_sender_main,
            name="rig-telemetry",
            daemon=True,
            args=(cfg, self.ready_q, self.result_q, self.events_q, self.stop_evt, self.final_rows, self.release_evt),
        )
        self.notes: list[str] = []

    def start(self, timeout_s: float = 30.0, announce=None) -> bool:
        """Start the process and wait until every entity is primed; False if it did not get ready."""
        start_helper(self.proc)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                kind, msg = self.ready_q.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                break
            if kind == "note" and announce:
                announce(msg)
            elif kind == "ready":
                return True
            elif kind == "failed":
                self.notes.append(f"telemetry sender failed to start: {msg}")
                return False
        self.notes.append(f"telemetry sender not ready after {timeout_s:g} s")
        return False

    def event(self, ev: Event) -> None:
        try:
            self.events_q.put_nowait(ev)
        except Exception:  # noqa: BLE001 - events are telemetry, never a reason to fail the run
            pass

    def finish(self, rows: int, timeout_s: float = 120.0) -> dict | None:
        """Tell the sender the run has ended with ``rows`` rows; wait for it to send the rest and report."""
        self.final_rows.value = rows
        self.stop_evt.set()
        try:
            report = self.result_q.get(timeout=timeout_s)
        except queue.Empty:
            report = None
        if self.serving and report is not None and self.proc.is_alive():
            keep_serving(self)  # goes on serving until hold_open() returns
            return report
        self.disconnect()
        return report

    def disconnect(self, timeout_s: float = 3.0) -> None:
        """Stop the sender process (it stops serving): asked, then terminated, then killed."""
        self.release_evt.set()
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(1.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(1.0)
