"""The live readout of a real-time run: one line of what the loop is doing, from outside the loop.

A separate process (as the journal and the Rerun sender, :mod:`rig.run.children`: off the loop's CPU, dies with the
rig) attaches to the loop's shared buffers and, a few times a second, formats the last finished row — t, the
reference, the measured position, s1, the valve command, both chamber pressures — with the missed ticks (the
row's tick against its index), the backend's stale ticks (its live counters) and the lateness p99 of the last
second. On a terminal it rewrites one line (:data:`TTY_INTERVAL_S`); otherwise it writes a line a second
(:data:`LINE_INTERVAL_S`), which a log file or a CI job keeps, and the last row's line when the run ends.
Nothing of it runs inside a tick, and no Python thread of the rig's process competes with the loop for the GIL.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import signal
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.drivers.base import LIVE_STALE_TICKS
from rig.run.buffers import Buffers
from rig.run.children import report_failed, start_child, start_helper
from rig.run.layout import SignalLayout

#: how often the line is rewritten on a terminal (s)
TTY_INTERVAL_S = 0.25
#: how often a line is written when stderr is not a terminal (s)
LINE_INTERVAL_S = 1.0
#: the lateness percentile is taken over this many of the last rows (1 s at 1 kHz)
LATE_WINDOW_ROWS = 1000


class LateTail:
    """The worst start lateness (ns) and the count of starts later than one period over every finished row so far,
    taken incrementally (a line a second must not rescan an hour of rows)."""

    def __init__(self, period_s: float) -> None:
        self.period_ns = period_s * 1e9
        self.rows = 0
        self.max_ns = 0.0
        self.over_period = 0

    def update(self, buf: Buffers, rows: int) -> LateTail:
        if rows > self.rows:
            late = buf.late_ns[self.rows : rows]
            self.max_ns = max(self.max_ns, float(np.max(late)))
            self.over_period += int(np.count_nonzero(late > self.period_ns))
            self.rows = rows
        return self


def format_row(buf: Buffers, layout: SignalLayout, rows: int, tail: LateTail | None = None) -> str:
    """The readout line of the last of ``rows`` finished rows (units in the text): it leads the timing with the
    run's worst tick and the ticks later than a period (``tail``, kept across lines; a new one when None), then the
    last second's p99, which hides a stall."""
    if rows <= 0:
        return "waiting for the first tick"
    i = rows - 1
    k = int(buf.tick[i])
    ref_m = float(layout.refs[k, 0])
    x_m, pa, pb = (float(v) for v in buf.meas[i])
    tail = (tail or LateTail(layout.period_s)).update(buf, rows)
    late = buf.late_ns[max(0, rows - LATE_WINDOW_ROWS) : rows]
    late_p99_us = float(np.percentile(late, 99)) / 1e3 if len(late) else 0.0
    return (
        f"t {k * layout.period_s:8.3f} s  ref {ref_m * 1e3:+8.3f} mm  x {x_m * 1e3:+8.3f} mm  "
        f"s1 {(x_m - ref_m) * 1e3:+7.3f} mm  u {float(buf.u_v[i]):6.3f} V  pa {pa / 1e3:6.1f} pb {pb / 1e3:6.1f} kPa  "
        f"missed {k - i}  stale {int(buf.counters[LIVE_STALE_TICKS])}  worst late {tail.max_ns / 1e3:7.1f} µs  "
        f"> period {tail.over_period}  late p99 {late_p99_us:6.1f} µs"
    )


def _stderr_is_tty() -> bool:
    try:
        return os.isatty(sys.stderr.fileno())
    except (OSError, ValueError, AttributeError):
        return False


def _write(fd: int, text: str) -> None:
    try:
        os.write(fd, text.encode("utf-8", "replace"))
    except OSError:
        pass


class _Stop(Exception):
    """SIGTERM: the rig ended this process (or died: PR_SET_PDEATHSIG)."""


def _stopped(signum: int, frame: object) -> None:
    # not stop_evt.set(): the handler runs in the thread that sleeps in stop_evt.wait, and an Event's set() waits
    # for its sleepers to wake — itself here: the process hung for ever, an orphan holding the run's shared memory
    raise _Stop


def _readout_main(cfg: dict[str, Any], ready_q, stop_evt) -> None:
    """Attach the buffers and write the line until told to stop; then the last row's line, and a newline. SIGTERM,
    or the rig's death, ends it at once."""
    signal.signal(signal.SIGTERM, _stopped)
    start_child()
    buf = None
    try:
        layout = SignalLayout.from_plain(cfg["layout"])
        buf = Buffers.attach(cfg["shm"], layout)
        ready_q.put(("ready", None))
        tty = cfg["tty"]
        fd = os.open(cfg["path"], os.O_WRONLY | os.O_APPEND) if cfg["path"] else 2
        rows = logged = 0
        tail = LateTail(layout.period_s)
        while not stop_evt.wait(TTY_INTERVAL_S if tty else LINE_INTERVAL_S):
            rows = buf.finished_rows(rows)
            if tty:
                _write(fd, f"\r{format_row(buf, layout, rows, tail)}\x1b[K")
            elif rows:  # a log gets no "waiting" lines while the run sets up
                _write(fd, f"rig: live: {format_row(buf, layout, rows, tail)}\n")
                logged = rows
        # where the run ended, on a terminal and in a log alike: a run shorter than a line's interval (or one that
        # ended before this process was up) still leaves its line; a log gets no line twice
        rows = buf.finished_rows(rows)
        if tty:
            _write(fd, f"\r{format_row(buf, layout, rows, tail)}\x1b[K\n")
        elif rows != logged:
            _write(fd, f"rig: live: {format_row(buf, layout, rows, tail)}\n")
    except _Stop:
        pass
    except Exception as e:  # noqa: BLE001 - reported to the rig, which runs on without a readout
        report_failed(ready_q, e)
    finally:
        if buf is not None:
            buf.release()


@dataclass
class Readout:
    """The readout process of one real-time run, owned by the rig."""

    proc: Any
    stop_evt: Any
    ready_q: Any = None

    @classmethod
    def start(
        cls, buf: Buffers, layout: SignalLayout, path: str | None = None, tty: bool | None = None,
        wait: bool = False, timeout_s: float = 30.0,
    ) -> Readout:  # fmt: skip
        """Start the readout on stderr (or on the file ``path``); ``tty``: rewrite one line a few times a second
        (default: whether stderr is a terminal) or write a line a second. ``wait``: until it has the buffers (raises
        RuntimeError if it cannot); otherwise the run goes on at once and :meth:`stop` says what went wrong."""
        if tty is None:
            tty = path is None and _stderr_is_tty()
        ctx = mp.get_context("spawn")
        ready_q, stop_evt = ctx.Queue(), ctx.Event()
        cfg = {"shm": buf.shared_name, "layout": layout.to_plain(), "tty": bool(tty), "path": path}
        proc = ctx.Process(target=_readout_main, name="rig-readout", daemon=True, args=(cfg, ready_q, stop_evt))
        start_helper(proc)
        if not wait:  # a display only: the run does not wait for it to come up
            return cls(proc, stop_evt, ready_q)
        r = cls(proc, stop_evt, ready_q)
        try:
            kind, msg = ready_q.get(timeout=timeout_s)
        except queue.Empty:
            r.stop()
            raise RuntimeError(f"the readout process was not ready after {timeout_s:g} s") from None
        if kind != "ready":
            r.stop()
            raise RuntimeError(f"the readout process failed: {msg}")
        return r

    def stop(self, timeout_s: float = 5.0) -> str | None:
        """Stop it (its last line written first); returns what went wrong in it, if anything. Never raises."""
        self.stop_evt.set()
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(2.0)
        failed = None
        try:
            while self.ready_q is not None:
                kind, msg = self.ready_q.get_nowait()
                if kind == "failed":
                    failed = msg
        except (queue.Empty, OSError, ValueError, EOFError):
            pass
        return failed
