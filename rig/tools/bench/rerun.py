"""``rig bench --rerun``: the cost of Rerun telemetry, the same run with it off and on."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from rig.batch.suite import load_suite, run_suite
from rig.profile.catalog import shipped
from rig.profile.load import load_profile
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, BENCH_RT_SETS, say


def rerun_overhead(seconds: float = 20.0, quiet: bool = False) -> dict:
    """The same --realtime run with --rerun off and --rerun save, and the paper suite both ways (lockstep)."""

    sets = [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}", *BENCH_RT_SETS]
    profile = load_profile(BENCH_PROFILE, sets)
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        for mode in ("off", "save"):
            say(f"bench: {seconds:g} s --realtime, ARNNC, --rerun {mode}", quiet)
            res = run(
                RunRequest(
                    profile,
                    controller="arnnc",
                    realtime=True,
                    rerun=mode,
                    out_dir=Path(tmp) / mode,
                    announce=lambda m: None,
                )
            )
            lp = res.record["loop"]
            tel = res.record.get("telemetry") or {}
            out[mode] = {
                "missed": lp["missed"],
                "late_p99_us": lp["late_p99_us"],
                "work_p99_us": lp["work_p99_us"],
                "work_p50_us": lp["work_p50_us"],
                "cpu_s": lp["cpu_s"],
                "samples_sent": tel.get("samples_sent", 0),
                "rows_dropped": tel.get("rows_dropped", 0),
                "outcome": res.outcome,
            }
        suite = load_suite(shipped("paper/suite"))
        for mode in ("off", "save"):
            say(f"bench: paper suite, lockstep, --rerun {mode}", quiet)
            t0 = time.perf_counter()
            run_suite(
                suite, list(suite.spec.controllers), Path(tmp) / f"suite_{mode}", jobs=1, progress=False, rerun=mode
            )
            out[f"suite_{mode}_s"] = time.perf_counter() - t0
        out["suite_runs"] = len(suite.profiles) * len(suite.spec.controllers)
    n = out["save"]["samples_sent"]
    out["cpu_per_sample_us"] = (out["save"]["cpu_s"] - out["off"]["cpu_s"]) / n * 1e6 if n else None
    out["suite_ratio"] = out["suite_save_s"] / out["suite_off_s"]
    return out


def format_rerun(r: dict) -> str:
    lines = ["Rerun telemetry, same --realtime run (ARNNC, sim) with --rerun off and save:"]
    for mode in ("off", "save"):
        m = r[mode]
        lines.append(
            f"  {mode:5s} missed {m['missed']}   late p99 {m['late_p99_us']:.1f} µs   work p50 "
            f"{m['work_p50_us']:.1f} / p99 {m['work_p99_us']:.1f} µs   control-process CPU {m['cpu_s']:.2f} s"
            + (f"   samples {m['samples_sent']}, dropped rows {m['rows_dropped']}" if mode == "save" else "")
        )
    lines.append(f"  control-process CPU per sample sent: {r['cpu_per_sample_us']:.3f} µs (amortised)")
    lines.append(
        f"  paper suite ({r['suite_runs']} runs, lockstep, 1 job): off {r['suite_off_s']:.1f} s, "
        f"save {r['suite_save_s']:.1f} s ({r['suite_ratio']:.2f}×)"
    )
    return "\n".join(lines)
