"""What the rig's helper processes (the journal, the telemetry sender, the live readout) do first, so that none
disturbs the loop or outlives the rig.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import threading
from collections.abc import Iterator

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Ask Linux to send SIGTERM to this process when its parent dies (prctl PR_SET_PDEATHSIG); no-op elsewhere."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def keep_off_loop_cpu() -> None:
    """Leave the real-time loop's CPU and priority: SCHED_OTHER (a process started from the loop thread, or under
    an outside ``chrt``, would be real-time), and every CPU this process may use but the loop's (``RIG_LOOP_CPU``,
    set by the run; else the last one). Computed from the machine's CPUs, not this process's inherited affinity,
    which is the loop's CPU alone when it was started from the pinned loop thread (or under ``taskset``)."""
    from rig.core import host

    with contextlib.suppress(AttributeError, OSError):
        if os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        cpus = os.sched_getaffinity(0)
        named = os.environ.get("RIG_LOOP_CPU", "")
        loop = int(named) if named.isdigit() else max(cpus)
        for pool in (host.default_cpus(), host.allowed_cpus(), cpus):
            if pool - {loop}:
                if pool - {loop} != cpus:
                    os.sched_setaffinity(0, pool - {loop})
                return
    except (AttributeError, OSError, ValueError):
        pass


_STOP = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_ignored_by_children() -> Iterator[None]:
    """Processes started within the block (spawned: a new interpreter) begin with Ctrl-C (SIGINT) blocked, until
    their first steps say how they handle it and unblock it (:func:`start_child`, :func:`take_ctrl_c`: a pool
    worker's initializer); this process defers SIGINT and SIGTERM until the block ends, then acts on the first.

    Why: a handler does not survive exec, a blocked signal does (the signal mask is inherited through fork and
    exec), and a spawned child imports for seconds before its own code runs; a Ctrl-C to the process group
    meanwhile printed its KeyboardInterrupt traceback and ended the child (a pool worker: the pool broke). A Ctrl-C
    that reaches a child while it is blocked waits there, and is acted on (a pool worker) or dropped (a helper, which
    ignores it) once the child unblocks it. SIGINT is blocked in this process's main thread only for each child's
    fork and exec (multiprocessing's ``spawnv_passfds``), and never ignored: a SIGINT sent to this process then is
    taken by another of its threads, or waits until the main thread unblocks it, and is deferred like any other.
    (It was ignored in that window once: under load the fork and exec of two pool workers took long enough for a
    suite to lose the one SIGINT it was sent and run all its cases.) SIGTERM is neither blocked nor ignored:
    multiprocessing ends a child with it (``terminate()``, a daemon at exit), and one that ignored it would be
    waited for forever. Both are deferred, not raised, until the block ends, so that a signal cannot cut the start
    data short (the child's "pickle data was truncated" traceback). Main thread only: a no-op elsewhere.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from multiprocessing import util

    real = util.spawnv_passfds
    deferred: list[int] = []

    def defer(signum: int, frame: object) -> None:
        deferred.append(signum)

    def spawn_ignoring(path, args, passfds):
        if threading.current_thread() is not threading.main_thread():
            return real(path, args, passfds)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return real(path, args, passfds)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    old = {s: signal.signal(s, defer) for s in _STOP}
    util.spawnv_passfds = spawn_ignoring
    try:
        yield
    finally:
        util.spawnv_passfds = real
        for s, handler in old.items():
            signal.signal(s, handler)
        if deferred:  # acted on now by this process's own handling (a run stops, a suite notes it)
            signal.raise_signal(deferred[0])


def start_helper(proc) -> None:
    """Start ``proc``, a spawned helper process, inside :func:`signals_ignored_by_children`. A Ctrl-C deferred
    meanwhile is acted on as the block ends; if that raises (the default KeyboardInterrupt), the child is ended
    first — its owner never learns of it, and would unlink the buffers under it — and the interrupt goes on."""
    try:
        with signals_ignored_by_children():  # until its first steps: no traceback, no death on Ctrl-C
            proc.start()
    except BaseException:
        if proc.pid is not None:
            proc.terminate()
            proc.join(5.0)
        raise


def take_ctrl_c(handler) -> None:
    """A spawned child's own handling of Ctrl-C (SIGINT): ``handler`` (or ``signal.SIG_IGN``) installed, then the
    signal unblocked (it began blocked: :func:`signals_ignored_by_children`); a Ctrl-C that came meanwhile is acted
    on now. Main thread only."""
    signal.signal(signal.SIGINT, handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def start_child() -> None:
    """A helper process's first steps: Ctrl-C at the terminal is the rig's to handle (it tells this process when to
    stop; it began blocked: :func:`signals_ignored_by_children`), the kernel ends this process if the rig dies
    outright, and it keeps off the loop's CPU."""
    take_ctrl_c(signal.SIG_IGN)
    die_with_parent()
    keep_off_loop_cpu()


def report_failed(ready_q, error: BaseException) -> None:
    """Tell the rig, over the child's start queue, that the child failed (``("failed", "Type: message")``); the rig
    runs on without it. A queue that is gone already (the rig ended) is no error of the child's."""
    try:
        ready_q.put(("failed", f"{type(error).__name__}: {error}"))
    except Exception:  # noqa: BLE001
        pass
