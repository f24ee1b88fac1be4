"""The live sender process of a real-time run: reads finished rows from the loop's shared buffers and sends them
to Rerun, never from inside a tick.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing as mp
import os
import queue
import signal
import time
import traceback
from pathlib import Path

from rig.run.buffers import Buffers, signal_columns
from rig.run.telemetry import (
    _SERVING,
    BATCH_ROWS,
    Mode,
    TelemetryReport,
    _recording,
    entity_groups,
    send_events,
    send_rows,
    viewer_reachable,
    warm_up,
)

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Ask Linux to send SIGTERM to this process when its parent dies (prctl PR_SET_PDEATHSIG); no-op elsewhere."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _sender_main(cfg: dict, ready_q, result_q, events_q, stop_evt, final_rows, release_evt) -> None:  # noqa: C901 - issue 17: to split
    """The sender process: attach the shared buffers, warm up, then send finished rows every ~25 ms."""
    report = TelemetryReport(cfg["mode"], live=True)
    buf = None
    # The rig process owns this one: a Ctrl-C at the terminal is the rig's to handle (it tells this process when to
    # stop), and if the rig dies outright the kernel ends this process too, so that no server outlives it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    try:
        cpus = os.sched_getaffinity(0)
        if len(cpus) > 1:  # keep off the CPU the real-time loop pins itself to (the last one)
            os.sched_setaffinity(0, cpus - {max(cpus)})
    except (AttributeError, OSError):
        pass
    try:
        mode = Mode(cfg["mode"], cfg["url"])
        buf = Buffers.attach(cfg["shm"], cfg["n"], cfg["n_diag"], cfg["n_truth"])
        refs, dist, load = cfg["refs"], cfg["dist"], cfg["load"]

        def columns_fn(a, b):
            return signal_columns(buf, a, b, cfg["period_s"], refs, dist, cfg["diag_names"], cfg["truth_names"], load)

        if cfg.get("debug_fail"):
            raise RuntimeError("debug_fail: the sender was told to fail at start")
        rec, address = _recording(
            cfg["recording_id"], Path(cfg["rrd"]), mode, lambda m: ready_q.put(("note", m)), report.notes
        )
        report.viewer = address
        probe = columns_fn(0, 0)[0]
        groups = entity_groups(list(probe) + ["late_us", "work_us", "missed_ticks"])
        warm_up(rec, groups)
        rec.flush(timeout_sec=5.0)
        reachable = viewer_reachable(address)
        ready_q.put(("ready", None))
        max_lag = int(cfg["max_lag_s"] / cfg["period_s"])
        sent = 0
        last_probe = time.monotonic()
        while True:
            done = stop_evt.is_set()
            avail = final_rows.value if done else buf.finished_rows(sent)
            if not done and avail - sent > max_lag:
                skip = avail - sent - max_lag
                report.rows_dropped += skip
                sent += skip
            while sent < avail:
                b = min(avail, sent + BATCH_ROWS)
                cols, timing = columns_fn(sent, b)
                tb = time.perf_counter()
                report.samples_sent += send_rows(rec, cols, timing, groups, cfg["period_s"], sent)
                dt = time.perf_counter() - tb
                report.max_batch_ms = max(report.max_batch_ms, dt * 1e3)
                report.batches += 1
                report.rows_sent += b - sent
                sent = b
                if cfg.get("debug_batch_delay_s"):
                    time.sleep(cfg["debug_batch_delay_s"])
                if not done:
                    break  # one batch per wake-up while live; catch up at the end
            if done and sent >= avail:
                break
            if address and time.monotonic() - last_probe > 1.0:
                last_probe = time.monotonic()
                now = viewer_reachable(address)
                if now != reachable:
                    report.notes.append(f"viewer at {address} {'came back' if now else 'went away'} at row {sent}")
                    reachable = now
            time.sleep(cfg["interval_s"])
        events = []
        while True:
            try:
                events.append(events_q.get_nowait())
            except queue.Empty:
                break
        send_events(rec, events)
        rec.flush(timeout_sec=10.0)
        report.rrd = Path(cfg["rrd"]).name
        if mode.serves:
            result_q.put(report.as_dict())
            report = None
            release_evt.wait()  # keep serving until the rig is told to stop
        rec.disconnect()
    except BaseException as e:  # noqa: BLE001 - reported to the supervisor, which falls back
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
        buf,
        refs,
        dist,
        period_s: float,
        diag_names,
        truth_names,
        load=None,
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
            "shm": buf.shm.name,
            "n": len(buf.tick),
            "n_diag": buf.diag.shape[1],
            "n_truth": 0 if buf.truth is None else buf.truth.shape[1],
            "refs": refs,
            "dist": dist,
            "load": load,
            "period_s": period_s,
            "diag_names": tuple(diag_names),
            "truth_names": tuple(truth_names),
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
        """Start the process and wait until every entity is warmed up; False if it did not get ready."""
        self.proc.start()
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

    def event(self, ev: dict) -> None:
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
            _SERVING.append(self)  # goes on serving until hold_open() returns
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
