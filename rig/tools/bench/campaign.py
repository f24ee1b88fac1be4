"""``rig bench --campaign``: throughput on 1 and 2 workers, the overhead of the campaign path, a fresh worker's
first run.
"""

from __future__ import annotations

import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rig.core.errors import Aborted
from rig.profile.catalog import shipped
from rig.record.schema import Outcome
from rig.run.children import signals_ignored_by_children, take_ctrl_c
from rig.run.interrupts import first_signal
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, say

CAMPAIGN_BENCH = """
schema_version: 1
name: bench40
profiles: [{profile}]
controllers: [arc, arnnc]
seeds: [1, 2]
keep: {keep}
sweep:
  grid:
    plant.params.fc_ext_n: {{start: 30, stop: 48, step: 2}}
"""


def _bare_one(task: dict, out_dir: str) -> float:
    """One campaign task as a plain `rig run --rerun off` would do it, in a worker process of a process pool (the
    machine's own scaling, without Dask); returns its wall time."""
    import shutil

    from rig.profile.load import profile_from_data

    t0 = time.perf_counter()
    prof = profile_from_data(task["data"], task["source"], task["sha256"], tuple(task["overrides"]))
    run(RunRequest(prof, controller=task["controller"], seed=task["seed"], out_dir=Path(out_dir), rerun="off"))
    shutil.rmtree(out_dir, ignore_errors=True)
    return time.perf_counter() - t0


def _load_kernels_in_pool(_: int) -> int:
    import os

    from rig.batch.campaign.worker import load_kernels

    load_kernels(["arc", "arnnc"], ["sim"])
    time.sleep(0.5)  # long enough that every process of the pool takes one
    return os.getpid()


def _bench_campaign(tmp: Path, keep: str, tag: str):
    from rig.batch.campaign.sweep import load_campaign

    p = tmp / f"{tag}.yaml"
    p.write_text(CAMPAIGN_BENCH.format(profile=BENCH_PROFILE, keep=keep))
    return load_campaign(p)


def campaign_bench(quiet: bool = False, robustness: bool = False, repeats: int = 3) -> dict:
    """The 40-run campaign (sine_025hz 40 s, ARC and ARNNC, 10 friction values × 2 seeds) on 1 and 2 LocalCluster
    workers; the same 40 runs as a bare in-process loop of supervisor.run and as `rig run` processes (a few); the
    first run of each fresh worker against its later runs. With ``robustness`` also the shipped
    robustness campaign (3000 runs)."""
    import subprocess

    from rig.batch.campaign.runner import run_campaign
    from rig.batch.campaign.sweep import load_campaign
    from rig.batch.campaign.worker import load_kernels

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmpd:
        tmp = Path(tmpd)
        camp = _bench_campaign(tmp, "metrics", "c")
        load_kernels(["arc", "arnnc"], ["sim"])  # the numba cache is warm (the claim is about a warm cache)
        from rig.profile.load import profile_from_data

        def bare(tag: str) -> float:
            # what `rig run --rerun off` does per run, in one process, no Dask
            t0 = time.perf_counter()
            for i, t in enumerate(camp.tasks):
                prof = profile_from_data(t["data"], t["source"], t["sha256"], tuple(t["overrides"]))
                run(
                    RunRequest(
                        prof, controller=t["controller"], seed=t["seed"], out_dir=tmp / tag / str(i), rerun="off"
                    )
                )
            wall = time.perf_counter() - t0
            shutil_rm(tmp / tag)
            return wall

        def on_cluster(workers: int, keep: str, tag: str) -> dict:
            import pyarrow.parquet as pq2

            c = _bench_campaign(tmp, keep, tag)
            t0 = time.perf_counter()
            s = run_campaign(c, tmp / tag, workers=workers, progress=False, figures=False, announce=lambda m: None)
            _stop_if_interrupted(s)
            total = time.perf_counter() - t0
            rows = pq2.read_table(tmp / tag / "campaign.parquet").to_pylist()
            shutil_rm(tmp / tag)
            return {
                "run_wall_s": s["run_wall_s"],
                "total_s": total,
                "pass": s["counts"][Outcome.PASS],
                "first_runs_s": [r["wall_s"] for r in rows if r["worker_seq"] == 1],
                "later_runs_s": [r["wall_s"] for r in rows if r["worker_seq"] > 1],
                "first_run_jit_compiles": sum(r["jit_compiles"] or 0 for r in rows if r["worker_seq"] == 1),
                "warm_up_s": max(w["warm_up_s"] for w in s["workers"]),
                "warm_up_compiled": sum(w["compiled"] for w in s["workers"]),
                "in_runs_s": sum(r["wall_s"] for r in rows),
            }

        def pool(workers: int, tag: str) -> float:
            import concurrent.futures as cf
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_quiet_worker)
            try:
                with signals_ignored_by_children():  # the workers start on the first submits
                    warm = [ex.submit(_load_kernels_in_pool, i) for i in range(workers)]
                for f in warm:
                    f.result()
                t0 = time.perf_counter()
                futs = [ex.submit(_bare_one, t, str(tmp / tag / str(i))) for i, t in enumerate(camp.tasks)]
                for fut in futs:
                    fut.result()
                return time.perf_counter() - t0
            finally:  # on a Ctrl-C: the queued runs are dropped, the runs under way end, and no worker is left
                ex.shutdown(wait=True, cancel_futures=True)

        configs: dict[str, Any] = {
            "bare": None,
            "w1_metrics": (1, "metrics"),
            "w1_signals": (1, "signals"),
            "w2_metrics": (2, "metrics"),
            "pool1": 1,
            "pool2": 2,
        }
        out["repeats_planned"] = repeats
        samples, repeats, out["interrupted_by"] = _interleaved(configs, repeats, bare, pool, on_cluster, quiet)
        if not repeats:
            out["repeats"] = 0
            return out
        for name in ("pool1", "pool2"):
            out[name] = {"run_wall_s": statistics.median(samples[name]), "run_wall_samples_s": samples[name]}
        out["bare_loop_s"] = statistics.median(samples["bare"])
        out["bare_loop_samples_s"] = samples["bare"]
        for name in ("w1_metrics", "w1_signals", "w2_metrics"):
            xs = samples[name]
            out[name] = {
                "run_wall_s": statistics.median(x["run_wall_s"] for x in xs),
                "run_wall_samples_s": [x["run_wall_s"] for x in xs],
                "total_s": statistics.median(x["total_s"] for x in xs),
                "pass": xs[0]["pass"],
                "first_run_s": statistics.median(v for x in xs for v in x["first_runs_s"]),
                "later_run_median_s": statistics.median(v for x in xs for v in x["later_runs_s"]),
                "first_run_jit_compiles": sum(x["first_run_jit_compiles"] for x in xs),
                "warm_up_s": statistics.median(x["warm_up_s"] for x in xs),
                "warm_up_compiled": sum(x["warm_up_compiled"] for x in xs),
                "fresh_workers": sum(len(x["first_runs_s"]) for x in xs),
                # the campaign's own cost per run, measured inside one campaign (immune to the machine's load
                # drifting between configurations): wall time of the runs minus the time inside run_point
                "dispatch_per_run_s": statistics.median(
                    (x["run_wall_s"] * workers_of(name) - x["in_runs_s"]) / len(camp.tasks) for x in xs
                ),
            }
        out["repeats"] = repeats
        if out.get("interrupted_by"):
            out["runs"] = len(camp.tasks)
            return out
        # `rig run` processes: interpreter start, imports and the numba cache load every time
        n_proc = 4
        say(f"bench: {n_proc} `rig run` processes (rerun off)", quiet)
        t0 = time.perf_counter()
        for i, t in enumerate(camp.tasks[:n_proc]):
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "rig",
                    "run",
                    t["source"],
                    "--controller",
                    t["controller"],
                    "--seed",
                    str(t["seed"]),
                    "--rerun",
                    "off",
                    "--out",
                    str(tmp / "proc" / str(i)),
                    *sum((["--set", o] for o in t["overrides"]), []),
                ],
                check=False,
                capture_output=True,
            )
        out["rig_run_process_s"] = (time.perf_counter() - t0) / n_proc
        out["runs"] = len(camp.tasks)
        if robustness:
            rc = load_campaign(shipped("campaigns/robustness"))
            say(f"bench: the robustness campaign ({len(rc.tasks)} runs), LocalCluster with one worker per core", quiet)
            t0 = time.perf_counter()
            s = run_campaign(rc, tmp / "robustness", progress=not quiet, announce=lambda m: say(f"bench: {m}", quiet))
            _stop_if_interrupted(s)
            import pyarrow.parquet as pq3

            rows = pq3.read_table(tmp / "robustness" / "campaign.parquet").to_pylist()
            out["robustness"] = {
                "runs": len(rows),
                "workers": s["cluster"]["workers"],
                "wall_s": time.perf_counter() - t0,
                "run_wall_s": s["run_wall_s"],
                "per_run_median_s": statistics.median(r["wall_s"] for r in rows),
                "per_run_mean_s": statistics.fmean(r["wall_s"] for r in rows),
                "pass_fraction": {x["controller"]: x["pass_fraction"] for x in s["controllers"]},
                "s1rms_median": {x["controller"]: x["s1rms_mm"]["median"] for x in s["controllers"]},
                "s1rms_p95": {x["controller"]: x["s1rms_mm"]["p95"] for x in s["controllers"]},
            }
    return out


def _interleaved(configs: dict[str, Any], repeats: int, bare, pool, on_cluster, quiet: bool):
    """Each configuration once per repeat, interleaved (a busy spell of the machine hits every one alike); returns
    the samples of the repeats that ended, their count and the signal that stopped the bench (None: none did). The
    first signal stops it: a stopped campaign raises here too (:func:`_stop_if_interrupted`)."""
    samples: dict[str, list] = {k: [] for k in configs}
    try:
        for rep in range(repeats):
            for name, cfg in configs.items():
                say(f"bench: repeat {rep + 1}/{repeats}: 40 runs, {name}", quiet)
                if cfg is None:
                    samples[name].append(bare(f"bare{rep}"))
                elif isinstance(cfg, int):
                    samples[name].append(pool(cfg, f"{name}{rep}"))
                else:
                    samples[name].append(on_cluster(cfg[0], cfg[1], f"{name}{rep}"))
    except (KeyboardInterrupt, Aborted) as e:
        done = min(len(v) for v in samples.values())
        return {k: v[:done] for k, v in samples.items()}, done, getattr(e, "signal", None) or first_signal() or "SIGINT"
    return samples, repeats, None


def _quiet_worker() -> None:
    """A bench pool worker leaves Ctrl-C to the bench (it began blocked while the worker started)."""
    take_ctrl_c(signal.SIG_IGN)


def _stop_if_interrupted(summary: dict) -> None:
    """A campaign a signal stopped stops the bench too (it went on with the next configuration)."""
    if summary.get("interrupted"):
        by = summary.get("interrupted_by") or "SIGINT"
        if by == "SIGINT":
            raise KeyboardInterrupt
        raise Aborted(f"stopped by signal {by}", signal=by)


def workers_of(config: str) -> int:
    return int(config[1]) if config.startswith("w") else 1


def shutil_rm(p: Path) -> None:
    import shutil

    shutil.rmtree(p, ignore_errors=True)


def format_campaign(r: dict) -> str:
    if r.get("interrupted_by") and not r.get("repeats"):
        return f"campaign bench: stopped by {r['interrupted_by']} before its first repeat ended: no figures"
    w1, w2, sig = r["w1_metrics"], r["w2_metrics"], r["w1_signals"]
    n = r["runs"]
    lines = [
        f"campaign, {n} runs (sine_025hz 40 s, ARC/ARNNC, 10 friction values × 2 seeds), LocalCluster; medians of "
        f"{r['repeats']} interleaved repeats"
        + (f" (of {r['repeats_planned']}: stopped by {r['interrupted_by']})" if r.get("interrupted_by") else "")
        + ":",
        f"  1 worker   {w1['run_wall_s']:6.2f} s for the runs ({n / w1['run_wall_s']:.2f} runs/s), "
        f"{w1['total_s']:.2f} s with cluster start and writing",
        f"  2 workers  {w2['run_wall_s']:6.2f} s for the runs ({n / w2['run_wall_s']:.2f} runs/s), "
        f"{w2['total_s']:.2f} s with cluster start and writing",
        f"  throughput 2 workers / 1 worker: {w1['run_wall_s'] / w2['run_wall_s']:.2f}×",
        f"  the machine's own ceiling, the same runs in a process pool without Dask: 1 process "
        f"{r['pool1']['run_wall_s']:.2f} s, 2 processes {r['pool2']['run_wall_s']:.2f} s: "
        f"{r['pool1']['run_wall_s'] / r['pool2']['run_wall_s']:.2f}×",
        f"per-run cost against a bare in-process loop of supervisor.run ({r['bare_loop_s']:.2f} s, "
        f"{r['bare_loop_s'] / n * 1e3:.0f} ms/run, signals written):",
        f"  campaign, 1 worker, keep signals  {sig['run_wall_s']:.2f} s: "
        f"{(sig['run_wall_s'] / r['bare_loop_s'] - 1) * 100:+.1f} %",
        f"  campaign, 1 worker, keep metrics  {w1['run_wall_s']:.2f} s: "
        f"{(w1['run_wall_s'] / r['bare_loop_s'] - 1) * 100:+.1f} %",
        f"  the campaign's own time per run (runs' wall × workers − time inside run_point, per run): "
        f"{w1.get('dispatch_per_run_s', float('nan')) * 1e3:.1f} ms on 1 worker, "
        f"{w2.get('dispatch_per_run_s', float('nan')) * 1e3:.1f} ms on 2",
        *(
            [
                f"  one `rig run` process per run: {r['rig_run_process_s']:.2f} s/run "
                f"({r['rig_run_process_s'] / (r['bare_loop_s'] / n):.1f}× the in-process run)"
            ]
            if "rig_run_process_s" in r
            else []
        ),
        "fresh workers (warm numba cache, warm-up plugin at worker start; medians over all repeats):",
    ]
    for tag, x in (("1 worker", w1), ("2 workers", w2)):
        lines.append(
            f"  {tag}: warm-up {x['warm_up_s']:.2f} s ({x['warm_up_compiled']} compiled); first run of "
            f"{x['fresh_workers']} fresh workers "
            f"{x['first_run_s'] * 1e3:.0f} ms vs later runs' median {x['later_run_median_s'] * 1e3:.0f} ms; "
            f"JIT compilations during first runs: {x['first_run_jit_compiles']}"
        )
    rb = r.get("robustness")
    if rb:
        per = rb["per_run_mean_s"]
        lines += [
            f"robustness campaign: {rb['runs']} runs on {rb['workers']} workers in {rb['wall_s']:.0f} s "
            f"({rb['run_wall_s']:.0f} s for the runs); per run {per:.3f} s (mean, one worker's time)",
            "  estimate on N workers (per-run cost × runs / N, runs only): "
            + ", ".join(f"N={k}: {per * rb['runs'] / k:.0f} s" for k in (1, 2, 8, 32, 128)),
            "  pass fraction: " + ", ".join(f"{k} {v:.1%}" for k, v in rb["pass_fraction"].items()),
            "  s1rms median / p95 (mm): "
            + ", ".join(f"{k} {rb['s1rms_median'][k]:.3f} / {rb['s1rms_p95'][k]:.3f}" for k in rb["pass_fraction"]),
        ]
    return "\n".join(lines)
