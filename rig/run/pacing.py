"""Pacing policies for the 1 kHz loop and the OS settings real-time pacing asks for.

``Lockstep`` advances simulated time instantly (as fast as the machine goes). ``Realtime`` keeps absolute
deadlines ``t0 + k·period`` on the monotonic clock: it sleeps to ``spin_s`` before the deadline, spins the rest,
and whenever a whole period has already gone — the tick before overran, or the sleep itself overshot — it skips to
the current tick and counts the ticks skipped instead of bursting to catch up (ros2_control's policy; the loop's
:class:`~rig.run.loop._Deadlines` applies it). :func:`realtime_setup` asks for SCHED_FIFO, CPU affinity and 1 ns
timer slack and says once, clearly, what it could not get.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

PR_SET_TIMERSLACK = 29


class Pacer(Protocol):
    """What the loop needs of a pacing policy: whether to wait, the period, the first deadline, and the clock."""

    realtime: bool
    period_ns: int
    #: spin (busy-wait) this long before each deadline instead of sleeping (ns)
    spin_ns: int
    #: the deadline of tick 0 on :attr:`clock_ns`, set by :meth:`start`
    t0_ns: int
    #: the clock of the deadlines and of each tick's timing (ns; ``time.perf_counter_ns``, a fake one in tests)
    clock_ns: Callable[[], int]
    #: how the loop sleeps towards a deadline (s; ``time.sleep``)
    sleep_s: Callable[[float], None]

    def start(self) -> None:
        """Called once, just before tick 0."""


class Lockstep:
    """Simulated time: every tick runs at once, none is late or missed."""

    realtime = False
    spin_ns = 0
    t0_ns = 0

    def __init__(self, period_s: float) -> None:
        self.period_ns = int(round(period_s * 1e9))
        self.clock_ns: Callable[[], int] = time.perf_counter_ns
        self.sleep_s: Callable[[float], None] = time.sleep

    def start(self) -> None:
        return None


class Realtime:
    """Absolute deadlines on ``time.perf_counter_ns``; hybrid sleep, then spin the last ``spin_s``."""

    realtime = True

    def __init__(self, period_s: float, spin_s: float = 200e-6, lead_s: float = 2e-3) -> None:
        self.period_ns = int(round(period_s * 1e9))
        self.spin_ns = int(spin_s * 1e9)
        self.lead_ns = int(lead_s * 1e9)
        self.t0_ns = 0
        self.clock_ns: Callable[[], int] = time.perf_counter_ns
        self.sleep_s: Callable[[float], None] = time.sleep

    def start(self) -> None:
        self.t0_ns = self.clock_ns() + self.lead_ns


@dataclass
class RealtimeSettings:
    """What :func:`realtime_setup` obtained, for the record and for undoing it."""

    sched_fifo: bool = False
    affinity_cpu: int | None = None
    timer_slack_ns: int | None = None
    gc_frozen: bool = False
    notes: list[str] = field(default_factory=list)
    _old_policy: int | None = None
    _old_affinity: set[int] | None = None


def _libc():
    name = ctypes.util.find_library("c")
    return ctypes.CDLL(name, use_errno=True) if name else None


def realtime_setup(priority: int = 50, announce=None) -> RealtimeSettings:
    """Ask for SCHED_FIFO at ``priority``, pin to the last CPU, set 1 ns timer slack, freeze the GC.

    Never raises: each refusal becomes a note, passed once to ``announce`` (default: print to stderr).
    """
    announce = announce or (lambda msg: print(f"rig: realtime: {msg}", file=sys.stderr))
    s = RealtimeSettings()
    try:
        cpus = os.sched_getaffinity(0)
        s._old_affinity = set(cpus)
        cpu = max(cpus)
        os.sched_setaffinity(0, {cpu})
        s.affinity_cpu = cpu
    except (AttributeError, OSError) as e:
        s.notes.append(f"CPU affinity not set ({e})")
    try:
        s._old_policy = os.sched_getscheduler(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        s.sched_fifo = True
    except (AttributeError, OSError) as e:
        s.notes.append(
            f"SCHED_FIFO not permitted ({e}); running at normal priority, expect more missed ticks "
            "under load (run as root or grant CAP_SYS_NICE / rtprio in limits.conf)"
        )
    try:
        libc = _libc()
        if libc is not None and libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0:
            s.timer_slack_ns = 1
        else:
            s.notes.append("timer slack not reduced (prctl unavailable)")
    except (AttributeError, OSError) as e:
        s.notes.append(f"timer slack not reduced ({e})")
    gc.collect()
    gc.freeze()
    gc.disable()
    s.gc_frozen = True
    for note in s.notes:
        announce(note)
    return s


def realtime_teardown(s: RealtimeSettings) -> None:
    """Undo :func:`realtime_setup`; never raises."""
    if s.gc_frozen:
        gc.enable()
        gc.unfreeze()
    if s.sched_fifo:
        try:
            os.sched_setscheduler(0, s._old_policy if s._old_policy is not None else os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if s._old_affinity is not None:
        try:
            os.sched_setaffinity(0, s._old_affinity)
        except OSError:
            pass
    if s.timer_slack_ns is not None:
        try:
            libc = _libc()
            if libc is not None:
                libc.prctl(PR_SET_TIMERSLACK, 50_000, 0, 0, 0)
        except (AttributeError, OSError):
            pass
