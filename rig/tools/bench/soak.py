"""``rig bench --soak``: a long real-time run with the memory of the process sampled from outside."""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import sys
import time
from pathlib import Path

from rig.profile.load import load_profile
from rig.run.children import start_child, start_helper
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, say


def _rss_sampler(pid: int, interval_s: float, out_q, stop_evt, total_s: float = 0.0, report_s: float = 0.0) -> None:
    """In its own process (never a thread beside the loop): the RSS of ``pid`` every ``interval_s`` (kB); with
    ``report_s`` also a progress line on stderr that often (a soak is an hour of silence otherwise). A Ctrl-C is
    the bench's to handle: it stops the run, whose end stops this."""
    start_child()
    t0 = time.monotonic()
    last_report = t0
    while not stop_evt.wait(interval_s):
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    kb = int(line.split()[1])
                    now = time.monotonic()
                    out_q.put((now, kb))
                    if report_s and now - last_report >= report_s:
                        last_report = now
                        print(
                            f"bench: soak {now - t0:.0f} / {total_s:g} s, control process RSS {kb / 1024:.1f} MB",
                            file=sys.stderr,
                            flush=True,
                        )
        except OSError:
            return


def soak(
    seconds: float,
    quiet: bool = False,
    controller: str = "arnnc",
    rerun: str = "off",
    out_dir: Path | None = None,
    report_s: float = 300.0,
) -> dict:
    """``seconds`` of ``--realtime`` on the sim backend with ``controller``: missed ticks, lateness, and the control
    process's RSS sampled every 10 s from another process (the first sample after the loop began, the last).

    The run is kept (``out_dir``, default a new directory under ``logs/``): an hour's record is worth keeping.
    """
    profile = load_profile(BENCH_PROFILE, [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}"])
    ctx = mp.get_context("spawn")
    q, stop = ctx.Queue(), ctx.Event()
    sampler = ctx.Process(
        target=_rss_sampler,
        args=(os.getpid(), 10.0, q, stop, seconds, 0.0 if quiet else report_s),
        daemon=True,
    )
    start_helper(sampler)
    say(f"bench: soak, {seconds:g} s --realtime, {controller}, --rerun {rerun}", quiet)
    t0 = time.monotonic()
    try:
        res = run(
            RunRequest(
                profile,
                controller=controller,
                realtime=True,
                rerun=rerun,
                out_dir=out_dir,
                announce=lambda m: say(f"bench: realtime: {m}", quiet),
            )
        )
    finally:
        t1 = time.monotonic()
        stop.set()
        sampler.join(15)
    samples = []
    while True:
        try:
            samples.append(q.get_nowait())
        except queue.Empty:
            break
    during = [kb for t, kb in samples if t0 + 5 < t < t1]  # after the set-up, before the records
    lp = res.record.get("loop") or {}
    return {
        "seconds": seconds,
        "controller": controller,
        "outcome": res.outcome,
        "reason": res.reason,
        "run_dir": str(res.out_dir),
        "ticks": lp.get("ticks"),
        "missed": lp.get("missed"),
        "late_p99_us": lp.get("late_p99_us"),
        "late_p999_us": lp.get("late_p999_us"),
        "late_max_us": lp.get("late_max_us"),
        "work_p99_us": lp.get("work_p99_us"),
        "rss_start_mb": during[0] / 1024 if during else None,
        "rss_end_mb": during[-1] / 1024 if during else None,
        "rss_samples": len(during),
        "sched_fifo": (res.record.get("realtime_settings") or {}).get("sched_fifo"),
    }


def format_soak(r: dict) -> str:
    def us(key: str) -> str:
        return "-" if r.get(key) is None else f"{r[key]:.1f}"

    rss = (
        f"RSS {r['rss_start_mb']:.1f} MB after set-up, {r['rss_end_mb']:.1f} MB at the end ({r['rss_samples']} samples)"
        if r.get("rss_start_mb") is not None
        else "RSS not sampled (run too short: one sample every 10 s)"
    )
    return "\n".join(
        [
            f"soak: {r['seconds']:g} s --realtime, sim, {r['controller']}, SCHED_FIFO {r.get('sched_fifo')}: outcome "
            f"{r['outcome']} ({r.get('reason')}), {r.get('ticks')} ticks, {r.get('missed')} missed",
            f"  lateness µs  p99 {us('late_p99_us')}  p99.9 {us('late_p999_us')}  max {us('late_max_us')};"
            f"  work p99 {us('work_p99_us')} µs",
            f"  {rss}",
            f"  record: {r.get('run_dir')}",
        ]
    )
