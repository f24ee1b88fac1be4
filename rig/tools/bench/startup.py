"""``rig bench --startup``: how long a command takes before it does anything, the durable figure being the ratio
of one command's imports to every command's (what each command line paid before a command imported only its own
module)."""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rig.core.errors import RigError
from rig.tools.bench.common import say

#: every command module imported, as any command line did before it imported only its own
_IMPORT_EVERY_MODULE = (
    "import importlib\nfrom rig.cli import COMMANDS\nfor m, _ in COMMANDS:\n    importlib.import_module('rig.cli.' + m)"
)


#: a 0.5 s run of a shipped profile (its metric windows shortened to fit)
_SHORT_RUN = (
    "run", "paper/step", "--set", "duration_s=0.5", "--set", "metrics.window_s=0.25",
    "--set", "metrics.convergence_window_s=0.25", "--rerun", "off",
)  # fmt: skip


def _cases(out: Path) -> dict[str, list[str]]:
    """The command lines, the run's writing its record to ``out`` (a directory of its own each round: a run refuses
    one that holds a record)."""
    rig = [sys.executable, "-m", "rig"]
    return {
        "python -c pass": [sys.executable, "-c", "pass"],
        "rig --version": [*rig, "--version"],
        "rig show --help": [*rig, "show", "--help"],
        "rig run --help": [*rig, "run", "--help"],
        "rig run (0.5 s sim)": [*rig, *_SHORT_RUN, "--out", str(out)],
        "every command module": [sys.executable, "-c", _IMPORT_EVERY_MODULE],
    }


def startup_bench(repeats: int = 5, quiet: bool = False) -> dict[str, Any]:
    """Wall seconds of each case, ``repeats`` rounds interleaved (one of each per round, so a change in the
    machine's load falls on every case alike); medians, and the ratio of every module's imports to one
    command's. Raises RigError naming the case whose process failed."""
    walls: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="rig-bench-startup-") as tmp:
        for i in range(repeats):
            say(f"bench --startup: round {i + 1} of {repeats}", quiet)
            for name, argv in _cases(Path(tmp) / f"run-{i}").items():
                t0 = time.perf_counter()
                r = subprocess.run(argv, capture_output=True, text=True, timeout=600)
                wall_s = time.perf_counter() - t0
                if r.returncode != 0:
                    tail = (r.stderr.strip().splitlines() or ["(no output)"])[-1]
                    raise RigError(f"bench --startup: {name!r} exited {r.returncode}: {tail}")
                walls.setdefault(name, []).append(wall_s)
    median_s = {name: statistics.median(w) for name, w in walls.items()}
    return {
        "repeats": repeats,
        "median_s": median_s,
        "every_module_over_show_help": median_s["every command module"] / median_s["rig show --help"],
    }


def format_startup(r: dict[str, Any]) -> str:
    lines = [f"command start-up, wall time, median of {r['repeats']} interleaved rounds:"]
    lines += [f"  {name:<22} {s:6.2f} s" for name, s in r["median_s"].items()]
    lines.append(
        f"  every command module / rig show --help: {r['every_module_over_show_help']:.1f}x "
        "(what any command line imported before it imported only its own module)"
    )
    return "\n".join(lines)
