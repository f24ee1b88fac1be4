"""Pacing policies for the 1 kHz loop and the OS settings real-time pacing asks for.

``Lockstep`` advances simulated time instantly (as fast as the machine goes). ``Realtime`` keeps absolute
deadlines ``t0 + k·period`` on the monotonic clock: it sleeps to ``spin_s`` before the deadline, spins the rest,
and whenever a whole period has already gone — the tick before overran, or the sleep itself overshot — it skips to
the current tick and counts the ticks skipped instead of bursting to catch up (ros2_control's policy; the loop's
:class:`~rig.run.loop._Deadlines` applies it). :func:`realtime_setup` asks for SCHED_FIFO (on the loop thread
alone), its CPU, 1 ns timer slack, locked memory and /dev/cpu_dma_latency, and says once, clearly, what it could
not get.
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

    sched_fifo: bool = False  # a real-time policy (SCHED_FIFO, or SCHED_RR when asked for) on the loop thread
    policy: str | None = None
    priority: int | None = None
    affinity_cpu: int | None = None
    timer_slack_ns: int | None = None
    gc_frozen: bool = False
    mlockall: str | None = None  # the flags locked with, None: not locked
    cpu_dma_latency_us: int | None = None  # held at this target (0: the shallowest idle state) for the run
    notes: list[str] = field(default_factory=list)
    _old_policy: int | None = None
    _old_affinity: set[int] | None = None
    _dma_fd: int | None = None


def _libc():
    name = ctypes.util.find_library("c")
    return ctypes.CDLL(name, use_errno=True) if name else None


MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4


def _lock_memory(s: RealtimeSettings, may_lock: bool) -> None:
    """mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT): no page of the process is paged out during the loop.
    ONFAULT: only pages touched are locked — the process maps ~0.5 GB it never touches (libraries, allocator
    reserves) that locking would commit; the loop's buffers are prefaulted by the caller. Only where the lock
    cannot fail a later allocation (``may_lock``: CAP_IPC_LOCK or an unlimited memlock limit)."""
    if not may_lock:
        s.notes.append(
            "memory not locked: the memlock limit is finite and CAP_IPC_LOCK is missing (a bench sets memlock "
            "unlimited in /etc/security/limits.d, docs/host.md)"
        )
        return
    libc = _libc()
    if libc is None:
        s.notes.append("memory not locked (no libc)")
        return
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0:
        s.mlockall = "MCL_CURRENT|MCL_FUTURE|MCL_ONFAULT"
    else:
        s.notes.append(f"memory not locked (mlockall: {os.strerror(ctypes.get_errno())})")


def _hold_cpu_dma_latency(s: RealtimeSettings) -> None:
    """Keep the CPUs out of deep idle states for the run (PM QoS: the target is held while the file is open)."""
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
    except OSError as e:
        s.notes.append(f"/dev/cpu_dma_latency not held ({e.strerror or e})")
        return
    try:
        os.write(fd, (0).to_bytes(4, sys.byteorder))
    except OSError as e:
        os.close(fd)
        s.notes.append(f"/dev/cpu_dma_latency not held ({e.strerror or e})")
        return
    s._dma_fd, s.cpu_dma_latency_us = fd, 0


def realtime_setup(
    priority: int = 50,
    announce=None,
    cpu: int | None = -1,
    policy: str = "fifo",
    may_lock: bool = False,
) -> RealtimeSettings:
    """The calling thread (the loop's) alone takes ``policy`` (fifo, rr) at ``priority`` with SCHED_RESET_ON_FORK
    (nothing it starts inherits it) and the CPU ``cpu`` (-1: the last one it may run on; None: neither priority
    nor pin — a real-time task would starve it there, :mod:`rig.run.cpus`); 1 ns timer slack, the GC frozen,
    memory locked (``may_lock``), /dev/cpu_dma_latency held.

    Never raises: each refusal becomes a note, passed once to ``announce`` (default: print to stderr).
    """
    announce = announce or (lambda msg: print(f"rig: realtime: {msg}", file=sys.stderr))
    s = RealtimeSettings()
    if cpu is not None:
        try:
            cpus = os.sched_getaffinity(0)
            s._old_affinity = set(cpus)
            target = max(cpus) if cpu == -1 else cpu
            os.sched_setaffinity(0, {target})  # pid 0: the calling thread only, on Linux
            s.affinity_cpu = target
        except (AttributeError, OSError) as e:
            s.notes.append(f"CPU affinity not set ({e})")
        name = "SCHED_RR" if policy == "rr" else "SCHED_FIFO"
        try:
            s._old_policy = os.sched_getscheduler(0)
            kind = os.SCHED_RR if policy == "rr" else os.SCHED_FIFO
            os.sched_setscheduler(0, kind | getattr(os, "SCHED_RESET_ON_FORK", 0), os.sched_param(priority))
            s.sched_fifo, s.policy, s.priority = True, name, priority
        except (AttributeError, OSError) as e:
            s.notes.append(
                f"{name} not permitted ({e}); running at normal priority, expect more missed ticks "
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
    _lock_memory(s, may_lock)
    _hold_cpu_dma_latency(s)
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
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if s._old_affinity is not None:
        try:
            os.sched_setaffinity(0, s._old_affinity)
        except OSError:
            pass
    if s.mlockall is not None:
        libc = _libc()
        if libc is not None:
            libc.munlockall()
        s.mlockall = None
    if s._dma_fd is not None:
        try:
            os.close(s._dma_fd)
        except OSError:
            pass
        s._dma_fd = None
    if s.timer_slack_ns is not None:
        try:
            libc = _libc()
            if libc is not None:
                libc.prctl(PR_SET_TIMERSLACK, 50_000, 0, 0, 0)
        except (AttributeError, OSError):
            pass
