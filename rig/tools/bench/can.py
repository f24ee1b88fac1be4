"""``rig bench --can``: real-time runs over python-can's virtual bus with each DAQ protocol's emulator in-process,
side by side: the rig's own protocol (``can``), CANopen (``canopen_demo.yaml``) and a DBC-mapped device
(``dbc_demo.yaml``), and each one's work per tick as a ratio to the rig's protocol's in the same invocation."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from rig.profile.catalog import shipped_root
from rig.profile.load import load_profile
from rig.profile.stations import station_of
from rig.run.plan import RunRequest
from rig.run.station import station_options
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, BENCH_RT_SETS, say

#: the paths benched, in order: name, backend, options (None: the demo station's)
PATHS: tuple[tuple[str, str, str | None], ...] = (
    ("can", "can", None),
    ("canopen", "canopen", "canopen_demo.yaml"),
    ("dbc", "dbc", "dbc_demo.yaml"),
)
_KEYS = ("ticks", "missed", "late_p50_us", "late_p99_us", "late_p999_us", "late_max_us", "work_p50_us",
         "work_p99_us", "work_max_us")  # fmt: skip


def _options(station: str | None, channel: str) -> dict[str, Any]:
    if station is None:
        return {"interface": "virtual", "channel": channel, "emulator": True}
    return {**station_options(station_of(shipped_root() / "stations" / station)), "channel": channel}


def can_realtime(seconds: float = 20.0, quiet: bool = False) -> dict:
    """``seconds`` of --realtime over python-can's virtual bus per protocol path, its emulator in this process; the
    work ratios to the ``can`` path's (p50 and p99) under ``ratios``."""
    sets = [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}", *BENCH_RT_SETS]
    profile = load_profile(BENCH_PROFILE, sets)
    out: dict[str, Any] = {}
    for name, backend, station in PATHS:
        say(f"bench: {seconds:g} s real time over the virtual CAN bus, {name} path, emulator in-process", quiet)

        def announce(m: str, name: str = name) -> None:
            say(f"bench: realtime {name}: {m}", quiet)

        with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
            res = run(
                RunRequest(
                    profile,
                    controller="arnnc",
                    backend=backend,
                    realtime=True,
                    out_dir=Path(tmp) / "run",
                    announce=announce,
                    backend_options=_options(station, f"rig-bench-{name}"),
                )
            )
        lp = res.record["loop"]
        row = {k: lp.get(k) for k in _KEYS}
        row["outcome"] = res.outcome
        row["outcome_reason"] = res.record.get("outcome_reason")
        row["sched_fifo"] = (res.record.get("realtime_settings") or {}).get("sched_fifo")
        out[name] = row
    base = out["can"]
    out["ratios"] = {
        name: {q: (out[name][f"work_{q}_us"] / base[f"work_{q}_us"]) if base[f"work_{q}_us"] else None
               for q in ("p50", "p99")}
        for name, _, _ in PATHS[1:]
    }  # fmt: skip
    return out


def format_can(c: dict) -> str:
    lines = []
    for name, _, _ in PATHS:
        r = c[name]
        lines += [
            f"CAN real time, {name} path (virtual bus, emulator in-process, ARNNC, SCHED_FIFO {r['sched_fifo']}): "
            f"{r['ticks']} ticks, {r['missed']} missed, outcome {r['outcome']}"
            + (f" ({r['outcome_reason']})" if r.get("outcome_reason") and r["outcome"] != "PASS" else ""),
            f"  lateness µs  p50 {r['late_p50_us']:.1f}  p99 {r['late_p99_us']:.1f}  p99.9 {r['late_p999_us']:.1f}  "
            f"max {r['late_max_us']:.1f}",
            f"  work µs      p50 {r['work_p50_us']:.1f}  p99 {r['work_p99_us']:.1f}  max {r['work_max_us']:.1f}",
        ]
    for name, q in c["ratios"].items():
        shown = "  ".join(f"{k} {v:.2f}×" if v is not None else f"{k} n/a" for k, v in q.items())
        lines.append(f"work per tick, {name} / can (side by side, this invocation): {shown}")
    return "\n".join(lines)
