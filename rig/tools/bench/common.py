"""What the benchmarks share."""

from __future__ import annotations

import sys

from rig.profile.catalog import shipped

BENCH_PROFILE = shipped("paper/sine_025hz")


def say(msg: str, quiet: bool) -> None:
    """A benchmark's progress line on stderr, unless ``quiet``."""
    if not quiet:
        print(msg, file=sys.stderr, flush=True)
