"""What the rig's helper processes (the journal, the telemetry sender) do first, so that none disturbs the loop or
outlives the rig.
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
    """Leave the CPU the real-time loop pins itself to (the last one), when there is another."""
    try:
        cpus = os.sched_getaffinity(0)
        if len(cpus) > 1:
            os.sched_setaffinity(0, cpus - {max(cpus)})
    except (AttributeError, OSError):
        pass


_STOP = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_ignored_by_children() -> Iterator[None]:
    """Processes started within the block (spawned: a new interpreter) begin with SIGINT and SIGTERM ignored,
    until their first steps say how they handle them (:func:`start_child`, a pool worker's initializer).

    Why: a handler does not survive exec, an ignored signal does, and a spawned child imports for seconds before
    its own code runs; a Ctrl-C to the process group meanwhile printed its KeyboardInterrupt traceback, and a
    SIGTERM killed it (a pool worker: the pool broke). Blocking the signals does not help: the spawned interpreter
    starts with none blocked. This process blocks both in its main thread meanwhile, so that one meant for it
    waits for its handler; only one that another of its threads takes in these few milliseconds is lost.
    Main thread only (elsewhere handlers cannot change): a no-op there.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP)
    old = {s: signal.signal(s, signal.SIG_IGN) for s in _STOP}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def start_child() -> None:
    """A helper process's first steps: Ctrl-C at the terminal is the rig's to handle (it tells this process when to
    stop), SIGTERM ends it (unless it handles it already; it began ignored: :func:`signals_ignored_by_children`),
    the kernel ends this process if the rig dies outright, and it keeps off the loop's CPU."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if signal.getsignal(signal.SIGTERM) == signal.SIG_IGN:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()
    keep_off_loop_cpu()
