"""``rig bench --realtime``: the rig's real-time loop against the machine's latency floor, side by side in one run.

Each of ``repeats`` rounds runs, for ``seconds`` each, the platform probe (:mod:`rig.tools.platform.probe`: the rig's
own Python probe, and cyclictest too when installed), a ``--realtime`` ARNNC run on the sim backend and the same
over python-can's virtual bus with the DAQ emulator in-process (``rig bench --can``'s set-up), the order rotated
from round to round so that a drift of the machine's load hits every source alike. The probe runs on the CPU and at
the priority the runs' loop took (their record's ``realtime_settings``; before the first run, the CPU a run would
choose). Per source the wake-up lateness p99.9 and max (µs), the medians over the rounds and the ratios rig / probe;
per run path the work per tick p99.9 and max (µs, from ``timing.parquet``: the record's loop section has no p99.9).

The runs' subject is the bench, not a verdict on their timing: they carry timing budgets and safety limits wide
enough that a loaded machine's stall does not end them ERROR (:data:`MARGINS`) — the figures report the tail.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from rig.core import host
from rig.profile.load import load_profile
from rig.record.read import open_run
from rig.record.schema import FINISHED
from rig.run.cpus import DEFAULT_PRIORITY, choose_loop_cpu
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, say
from rig.tools.platform.probe import measure_floor

#: the lateness and the stalls a loaded machine imposes must not end the bench's runs: it reports them
MARGINS = [
    "safety.max_late_s=5",
    "safety.max_missed_ticks=1000000",
    "timing_budget.late_max_us=5000000",
    "timing_budget.missed_ticks=1000000",
]
#: the run paths compared with the probe, and their backend and its options
RUN_PATHS: dict[str, tuple[str, dict[str, Any] | None]] = {
    "sim": ("sim", None),
    "can": ("can", {"interface": "virtual", "channel": "rig-bench-rt", "emulator": True}),
}
#: the figures of a source per round (µs); the run paths add WORK
LATE = ("late_p999_us", "late_max_us")
WORK = ("work_p999_us", "work_max_us")
#: what the done-when of issue 26 item 5 asks: the rig's lateness p99.9 and max within this factor of the probe's
GOAL_RATIO = 1.2


def _probe(cpu: int, priority: int, seconds: float, cyclictest: bool) -> dict[str, Any]:
    """One probe segment: the figures of :func:`measure_floor`, or its error."""
    try:
        r = measure_floor(cpu, priority, seconds, use_cyclictest=cyclictest)
    except (RuntimeError, OSError, ValueError) as e:
        return {"error": str(e)}
    return {k: r.get(k) for k in (*LATE, "samples", "sched_fifo")} | {"cpu": cpu, "priority": priority}


def _run(path: str, out_dir: Path, profile, channel: str) -> dict[str, Any]:
    """One ``--realtime`` ARNNC run on ``path`` (a CAN run on the virtual ``channel``): its lateness and work
    figures (µs) and the CPU and priority its loop took."""
    backend, options = RUN_PATHS[path]
    if options is not None:
        options = {**options, "channel": channel}
    res = run(
        RunRequest(
            profile,
            controller="arnnc",
            backend=backend,
            realtime=True,
            rerun="off",
            readout="off",
            out_dir=out_dir,
            announce=lambda m: None,
            backend_options=options or {},
        )
    )
    lp = res.record.get("loop") or {}
    rt = res.record.get("realtime_settings") or {}
    out: dict[str, Any] = {
        "outcome": str(res.outcome),
        "reason": res.reason,
        "ticks": lp.get("ticks"),
        "missed": lp.get("missed"),
        "late_p999_us": lp.get("late_p999_us"),
        "late_max_us": lp.get("late_max_us"),
        "work_max_us": lp.get("work_max_us"),
        "work_p999_us": None,
        "cpu": rt.get("affinity_cpu"),
        "priority": rt.get("priority"),
        "sched_fifo": rt.get("sched_fifo"),
    }
    timing = open_run(res.out_dir).timing() if res.out_dir is not None else None
    if timing is not None and len(timing["work_us"]):
        out["work_p999_us"] = float(np.percentile(timing["work_us"], 99.9))
    if res.outcome not in FINISHED:
        out["error"] = f"{res.outcome}: {res.reason}"
    return out


def _median(rows: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key] for r in rows if "error" not in r and r.get(key) is not None]
    return statistics.median(vals) if vals else None


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def _paired(runs: list[dict[str, Any]], probes: list[dict[str, Any]], key: str) -> float | None:
    """The median over the rounds of the run's figure over the probe's of the same round (a round's sources run
    back to back: the pair saw the same load, where the medians of each may come from different rounds)."""
    vals = [
        q
        for a, b in zip(runs, probes, strict=True)
        if "error" not in a and "error" not in b and (q := _ratio(a.get(key), b.get(key))) is not None
    ]
    return statistics.median(vals) if vals else None


def realtime_bench(seconds: float = 5.0, repeats: int = 3, quiet: bool = False) -> dict[str, Any]:
    """``repeats`` rounds of the probe, the sim run and the CAN run, ``seconds`` each, interleaved: per source
    every round's figures (``rounds``), the medians of :data:`LATE` (and for the runs :data:`WORK`) over the
    rounds without an error (µs), and ``ratios``: each run path's median lateness p99.9 and max over the probe's
    (``vs_probe``), the median of the same ratios taken round by round (``vs_probe_paired``) and its max over
    cyclictest's (``vs_cyclictest``, when cyclictest is installed)."""
    sources = ["probe", *(["cyclictest"] if shutil.which("cyclictest") else []), *RUN_PATHS]
    profile = load_profile(
        BENCH_PROFILE, [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}", *MARGINS]
    )
    # the probe runs where the loop would: the CPU a run chooses (as rig doctor asks), then the one the runs took
    priority = DEFAULT_PRIORITY
    cpu, _, _ = choose_loop_cpu(host.default_cpus(), priority, {os.getpid()})
    if cpu is None:
        cpu = max(host.default_cpus())
    rounds: dict[str, list[dict[str, Any]]] = {s: [] for s in sources}
    before = host.cpu_times()
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        for i in range(repeats):
            order = sources[i % len(sources) :] + sources[: i % len(sources)]
            for src in order:
                say(f"bench: realtime round {i + 1}/{repeats}: {src}, {seconds:g} s", quiet)
                if src in RUN_PATHS:
                    r = _run(src, Path(tmp) / f"{src}_{i}", profile, f"rig-bench-rt-{os.getpid()}-{i}")
                    if r["cpu"] is not None:
                        cpu = r["cpu"]
                    if r["priority"] is not None:
                        priority = r["priority"]
                else:
                    r = _probe(cpu, priority, seconds, cyclictest=src == "cyclictest")
                rounds[src].append(r)
    medians = {s: {k: _median(rows, k) for k in (*LATE, *(WORK if s in RUN_PATHS else ()))} for s, rows in
               rounds.items()}  # fmt: skip
    ratios: dict[str, Any] = {}
    for path in RUN_PATHS:
        ratios[path] = {
            "vs_probe": {k: _ratio(medians[path][k], medians["probe"][k]) for k in LATE},
            "vs_probe_paired": {k: _paired(rounds[path], rounds["probe"], k) for k in LATE},
        }
        if "cyclictest" in medians:
            ratios[path]["vs_cyclictest"] = {
                "late_max_us": _ratio(medians[path]["late_max_us"], medians["cyclictest"]["late_max_us"])
            }
    return {
        "seconds": seconds,
        "repeats": repeats,
        "sources": sources,
        "rounds": rounds,
        "medians": medians,
        "ratios": ratios,
        "goal_ratio": GOAL_RATIO,
        #: the hypervisor's steal on the loop CPU over the whole bench (a KVM guest's neighbours show here)
        "steal_fraction": host.steal_fraction(before, host.cpu_times(), cpu),
    }


def _us(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def _x(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}×"


NAMES = {
    "probe": "probe (rig's own, Python)",
    "cyclictest": "probe (cyclictest)",
    "sim": "rig loop, sim",
    "can": "rig loop, virtual CAN",
}


def format_realtime(r: dict[str, Any]) -> str:
    first: dict[str, Any] = next((x for x in r["rounds"].get("sim", []) if x.get("cpu") is not None), {})
    lines = [
        f"Real time: the platform probe and the rig's loop (--realtime, ARNNC), {r['seconds']:g} s each, "
        f"{r['repeats']} interleaved rounds, CPU {first.get('cpu', '-')} at priority {first.get('priority', '-')} "
        f"(SCHED_FIFO {first.get('sched_fifo', '-')}); medians over the rounds, µs (each round's in brackets):",
    ]
    for src in r["sources"]:
        rows, m = r["rounds"][src], r["medians"][src]
        each = "  ".join(
            f"({_us(x.get('late_p999_us'))} / {_us(x.get('late_max_us'))})" for x in rows if "error" not in x
        )
        line = f"  {NAMES[src]:<26} late p99.9 {_us(m['late_p999_us']):>7}  max {_us(m['late_max_us']):>7}   {each}"
        if src in RUN_PATHS:
            line += f"\n  {'':<26} work p99.9 {_us(m['work_p999_us']):>7}  max {_us(m['work_max_us']):>7}"
            missed = [x.get("missed") for x in rows if "error" not in x]
            line += f"   missed per round {missed}"
        lines.append(line)
        for x in rows:
            if "error" in x:
                lines.append(f"  {'':<26} not counted: {x['error']}")
    for path, rr in r["ratios"].items():
        vp = rr["vs_probe"]
        pp = rr["vs_probe_paired"]
        text = (
            f"  {NAMES[path]} / probe: late p99.9 {_x(vp['late_p999_us'])}, max {_x(vp['late_max_us'])}"
            f" (round by round, median: {_x(pp['late_p999_us'])}, {_x(pp['late_max_us'])})"
        )
        if "vs_cyclictest" in rr:
            text += f"; max / cyclictest's {_x(rr['vs_cyclictest']['late_max_us'])}"
        lines.append(text + f" (goal ≤ {r['goal_ratio']:g}× the probe's)")
    return "\n".join(lines)
