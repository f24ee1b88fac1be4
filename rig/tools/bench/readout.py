"""``rig bench --readout``: what the live readout costs the loop — the same real-time run with it off and on.

The readout is a process of its own that reads the loop's shared buffers a few times a second
(:mod:`rig.run.readout`); the loop should not notice it. The figure is the loop's work per tick (µs, p50 and p99)
and its lateness p99, the same ``--realtime`` ARNNC run on the sim backend with ``readout`` off and on, interleaved
(off, on, then on, off, …: neither mode always runs first), and the medians of each. The readout writes to this
process's stderr: on a terminal it rewrites one line, elsewhere a line a second, as ``rig run --realtime`` does.
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path
from typing import Any

from rig.profile.load import load_profile
from rig.record.schema import FINISHED
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, BENCH_RT_SETS, say

#: the readout modes compared, as RunRequest.readout takes them, and the names they are reported by
MODES = {"off": "off", "on": "auto"}
FIGURES = ("work_p50_us", "work_p99_us", "late_p99_us", "missed")


def readout_overhead(seconds: float = 10.0, repeats: int = 3, quiet: bool = False) -> dict[str, Any]:
    """``repeats`` pairs of ``seconds``-long ``--realtime`` runs with the readout off and on; per mode the medians
    of :data:`FIGURES` over the runs that finished (PASS or FAIL) and every such run's figures, the reasons of those
    that did not (``errors``: a machine that stalls the loop past its interlock ends a run ERROR, and its figures
    would describe the stall), and ``work_p99_ratio`` (on / off; None without runs of both)."""
    sets = [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}", *BENCH_RT_SETS]
    profile = load_profile(BENCH_PROFILE, sets)
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in MODES}
    errors: dict[str, list[str]] = {name: [] for name in MODES}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        for i in range(repeats):
            order = list(MODES) if i % 2 == 0 else list(reversed(MODES))
            for name in order:
                say(f"bench: {seconds:g} s --realtime, ARNNC, live readout {name} ({i + 1}/{repeats})", quiet)
                res = run(
                    RunRequest(
                        profile,
                        controller="arnnc",
                        realtime=True,
                        rerun="off",
                        readout=MODES[name],
                        out_dir=Path(tmp) / f"{name}_{i}",
                        announce=lambda m: None,
                    )
                )
                if res.outcome not in FINISHED:
                    errors[name].append(f"{res.outcome}: {res.reason}")
                    continue
                lp = res.record["loop"]
                runs[name].append({k: float(lp[k]) for k in FIGURES})
    out: dict[str, Any] = {"seconds": seconds, "repeats": repeats}
    for name, rows in runs.items():
        out[name] = {k: statistics.median(r[k] for r in rows) if rows else None for k in FIGURES}
        out[name].update(runs=rows, errors=errors[name])
    off_p99, on_p99 = out["off"]["work_p99_us"], out["on"]["work_p99_us"]
    out["work_p99_ratio"] = on_p99 / off_p99 if off_p99 and on_p99 is not None else None
    return out


def format_readout(r: dict[str, Any]) -> str:
    lines = [
        f"Live readout, the same {r['seconds']:g} s --realtime run (ARNNC, sim) with it off and on, "
        f"medians of {r['repeats']} interleaved repeats:"
    ]
    for name in MODES:
        m = r[name]
        if m["runs"]:
            each = " / ".join(f"{x['work_p99_us']:.1f}" for x in m["runs"])
            lines.append(
                f"  {name:3s}  work p50 {m['work_p50_us']:.1f} µs  p99 {m['work_p99_us']:.1f} µs ({each})   "
                f"late p99 {m['late_p99_us']:.1f} µs   missed {m['missed']:g}"
            )
        else:
            lines.append(f"  {name:3s}  no run finished")
        for reason in m["errors"]:
            lines.append(f"       not counted, ended {reason}")
    ratio = r["work_p99_ratio"]
    if ratio is not None:
        lines.append(f"  work p99 on / off: {ratio:.3f} ({(ratio - 1) * 100:+.1f} %; goal: within 5 %)")
    return "\n".join(lines)
