"""``rig bench --can``: a real-time run over python-can's virtual bus with the DAQ emulator in-process."""

from __future__ import annotations

import tempfile
from pathlib import Path

from rig.profile.load import load_profile
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, BENCH_RT_SETS, say


def can_realtime(seconds: float = 20.0, quiet: bool = False) -> dict:
    """``seconds`` of --realtime over python-can's virtual bus with the DAQ emulator in this process."""

    sets = [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}", *BENCH_RT_SETS]
    profile = load_profile(BENCH_PROFILE, sets)
    say(f"bench: {seconds:g} s real time over the virtual CAN bus, emulator in-process", quiet)
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        res = run(
            RunRequest(
                profile,
                controller="arnnc",
                backend="can",
                realtime=True,
                out_dir=Path(tmp) / "run",
                announce=lambda m: say(f"bench: realtime: {m}", quiet),
                backend_options={"interface": "virtual", "channel": "rig-bench", "emulator": True},
            )
        )
    lp = res.record["loop"]
    keys = (
        "ticks",
        "missed",
        "late_p50_us",
        "late_p99_us",
        "late_p999_us",
        "late_max_us",
        "work_p50_us",
        "work_p99_us",
        "work_max_us",
    )
    out = {k: lp.get(k) for k in keys}
    out["outcome"] = res.outcome
    out["sched_fifo"] = (res.record.get("realtime_settings") or {}).get("sched_fifo")
    return out


def format_can(c: dict) -> str:
    return "\n".join(
        [
            f"CAN real time (virtual bus, emulator in-process, ARNNC, SCHED_FIFO {c['sched_fifo']}): "
            f"{c['ticks']} ticks, "
            f"{c['missed']} missed, outcome {c['outcome']}",
            f"  lateness µs  p50 {c['late_p50_us']:.1f}  p99 {c['late_p99_us']:.1f}  p99.9 {c['late_p999_us']:.1f}  "
            f"max {c['late_max_us']:.1f}",
            f"  work µs      p50 {c['work_p50_us']:.1f}  p99 {c['work_p99_us']:.1f}  max {c['work_max_us']:.1f}",
        ]
    )
