"""What the rig's helper processes (the journal, the telemetry sender) do first, so that none disturbs the loop or
outlives the rig.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal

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


def start_child() -> None:
    """A helper process's first steps: Ctrl-C at the terminal is the rig's to handle (it tells this process when to
    stop), the kernel ends this process if the rig dies outright, and it keeps off the loop's CPU."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    keep_off_loop_cpu()
