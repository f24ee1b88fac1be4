"""What the benchmarks share."""

from __future__ import annotations

import sys

from rig.profile.catalog import shipped

BENCH_PROFILE = shipped("paper/sine_025hz")
#: the real-time benches that compare configurations (CAN, Rerun, readout) measure the tail, they do not judge it:
#: the timing budget is the safety limits' (10 ms, 100 missed ticks, a run beyond them still stops), so that a
#: stall of a loaded machine costs a figure no more than it did before budgets; the soak keeps the strict default
BENCH_RT_SETS = ("timing_budget.late_max_us=10000", "timing_budget.missed_ticks=100")


def say(msg: str, quiet: bool) -> None:
    """A benchmark's progress line on stderr, unless ``quiet``."""
    if not quiet:
        print(msg, file=sys.stderr, flush=True)
