"""The machine's latency floor at the loop's priority and CPU: cyclictest when installed, else the rig's own probe
(this module run as a process: ``python -m rig.tools.platform.probe CPU PRIORITY SECONDS``).

The own probe wakes every 1 ms on absolute deadlines (``time.sleep`` is clock_nanosleep to a deadline) at
SCHED_FIFO, pinned, with 1 ns timer slack, and records how late each wake-up was: what any Python loop on this
machine cannot beat. Both run as child processes bounded by a timeout, so a probe that cannot run (a competitor at
its priority) cannot hang ``rig doctor``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import os
import re
import shutil
import subprocess
import sys
import time
from typing import Any

PERIOD_NS = 1_000_000


def _own(cpu: int, priority: int, seconds: float) -> dict[str, Any]:
    """Run in the probe process: the wake-up lateness (µs) over ``seconds``."""
    notes = []
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError as e:
        notes.append(f"not pinned ({e.strerror})")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        fifo = True
    except OSError as e:
        fifo = False
        notes.append(f"SCHED_FIFO refused ({e.strerror}): measured at SCHED_OTHER")
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    libc.prctl(29, 1, 0, 0, 0)  # PR_SET_TIMERSLACK 1 ns
    n = max(1, int(seconds * 1e9 / PERIOD_NS))
    late = [0] * n  # preallocated: nothing allocates between wake-ups
    clock = time.perf_counter_ns
    target = clock() + PERIOD_NS
    for i in range(n):
        now = clock()
        if target > now:
            time.sleep((target - now) / 1e9)
        late[i] = clock() - target
        target += PERIOD_NS
    late.sort()
    us = [v / 1e3 for v in late]
    return {
        "tool": "rig probe (Python, clock_nanosleep to absolute 1 ms deadlines)",
        "sched_fifo": fifo,
        "samples": n,
        "late_max_us": round(us[-1], 1),
        "late_p99_us": round(us[int(0.99 * (n - 1))], 1),
        "late_p999_us": round(us[int(0.999 * (n - 1))], 1),
        "late_mean_us": round(sum(us) / n, 1),
        "notes": notes,
    }


def _cyclictest(exe: str, cpu: int, priority: int, seconds: float) -> dict[str, Any]:
    cmd = [exe, "--mlockall", "--quiet", "--threads=1", f"--affinity={cpu}", f"--priority={priority}",
           "--interval=1000", f"--duration={max(1, round(seconds))}"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 30)
    m = re.search(r"C:\s*(\d+)\s+Min:\s*(\d+)\s+Act:\s*\d+\s+Avg:\s*(\d+)\s+Max:\s*(\d+)", r.stdout)
    if r.returncode != 0 or m is None:
        raise RuntimeError(f"cyclictest failed (exit {r.returncode}): {(r.stderr or r.stdout).strip()[:200]}")
    return {
        "tool": f"cyclictest ({' '.join(cmd[1:])})",
        "sched_fifo": True,
        "samples": int(m.group(1)),
        "late_min_us": float(m.group(2)),
        "late_mean_us": float(m.group(3)),
        "late_max_us": float(m.group(4)),
        "notes": [],
    }


def measure_floor(cpu: int, priority: int, seconds: float, use_cyclictest: bool = True) -> dict[str, Any]:
    """The latency floor (µs) of ``cpu`` at ``priority`` over ``seconds``: cyclictest when installed (and
    ``use_cyclictest``), else the rig's own probe in a child process. Raises RuntimeError when neither ran."""
    exe = shutil.which("cyclictest") if use_cyclictest else None
    if exe:
        return _cyclictest(exe, cpu, priority, seconds)
    cmd = [sys.executable, "-m", "rig.tools.platform.probe", str(cpu), str(priority), repr(seconds)]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 3 + 30)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"the probe on CPU {cpu} did not finish (a real-time task there starves it?)") from None
    if r.returncode != 0:
        raise RuntimeError(f"the probe failed (exit {r.returncode}): {r.stderr.strip()[-200:]}")
    return json.loads(r.stdout)


if __name__ == "__main__":
    print(json.dumps(_own(int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]))))
