"""``rig bench --pools``: a suite's runs on its own process pool against the campaign's Dask LocalCluster.

Both paths run the same job (:func:`rig.batch.jobs.suite_job`: load the profile, run, one summary row) with the
same arguments; each figure is the wall time from submitting the first run to the last row back, start-up and
shut-down of the workers included (a suite pays them every time). Configurations are interleaved per repeat, so a
busy spell of the machine hits each alike; medians are reported.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rig.batch.jobs import suite_job
from rig.batch.pool import run_jobs
from rig.batch.suite import case_args, load_suite
from rig.profile.catalog import shipped
from rig.tools.bench.common import say


def _on_pool(args: list[tuple], jobs: int) -> tuple[float, list[str]]:
    """The suite's own pool (``--jobs N``; in this process for 1, as ``rig suite`` does)."""
    outcomes: list[str] = []
    t0 = time.perf_counter()
    run_jobs(suite_job, args, jobs, lambda row: outcomes.append(row["outcome"]))
    return time.perf_counter() - t0, outcomes


def _on_local_cluster(args: list[tuple], workers: int) -> tuple[float, list[str]]:
    """The campaign's path: an embedded LocalCluster, its workers' kernels loaded by the plugin, the same jobs."""
    from distributed import as_completed

    from rig.batch.campaign.cluster import open_client, prepare_workers

    outcomes: list[str] = []
    t0 = time.perf_counter()
    with open_client(workers=workers) as (client, _):
        prepare_workers(client, sorted({a[2] for a in args}), ["sim"], local=True)
        futures = [client.submit(suite_job, *a, pure=False) for a in args]
        for _, row in as_completed(futures, loop=client.loop, with_results=True):
            outcomes.append(row["outcome"])
    return time.perf_counter() - t0, outcomes


def pool_bench(repeats: int = 2, quiet: bool = False, cases: tuple[str, ...] = ("paper40", "short2")) -> dict:
    """Wall time of the paper suite (40 runs) and of a 2-run suite on 1 and 2 workers: the suite's pool (1 worker:
    in this process, as ``rig suite`` does) against the campaign's LocalCluster."""
    out: dict[str, Any] = {"repeats": repeats}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmpd:
        tmp = Path(tmpd)
        suites = {}
        if "paper40" in cases:
            s = load_suite(shipped("paper/suite"))
            suites["paper40"] = (s, list(s.spec.controllers))
        if "short2" in cases:
            s = load_suite(shipped("paper/suite"), ("duration_s=4", "metrics.window_s=2"))
            suites["short2"] = (s, ["arc", "arnnc"])
        configs: dict[str, tuple[Callable[[list[tuple], int], tuple[float, list[str]]], int]] = {
            "pool1": (_on_pool, 1),
            "pool2": (_on_pool, 2),
            "dask1": (_on_local_cluster, 1),
            "dask2": (_on_local_cluster, 2),
        }
        samples: dict[str, list[float]] = {f"{c}_{k}": [] for c in suites for k in configs}
        outcomes: dict[str, set[str]] = {c: set() for c in suites}
        for rep in range(repeats):
            for case, (suite, ctls) in suites.items():
                profiles = suite.profiles if case == "paper40" else suite.profiles[:1]
                for name, (fn, n) in configs.items():
                    runs = tmp / f"{case}_{name}_{rep}"
                    args = [case_args(suite, p, c, runs, 1, "off", False) for p in profiles for c in ctls]
                    say(f"bench: repeat {rep + 1}/{repeats}: {case} ({len(args)} runs), {name}", quiet)
                    wall_s, got = fn(args, n)
                    samples[f"{case}_{name}"].append(wall_s)
                    outcomes[case].add(",".join(sorted(got)))  # the same runs everywhere: one set of outcomes
                    _rm(runs)
        for key, xs in samples.items():
            out[key] = {"wall_s": statistics.median(xs), "samples_s": xs}
        out["same_outcomes"] = all(len(v) == 1 for v in outcomes.values())
    return out


def _rm(p: Path) -> None:
    import shutil

    shutil.rmtree(p, ignore_errors=True)


def format_pools(r: dict) -> str:
    lines = [f"suite runs: the suite's pool against the campaign's LocalCluster, medians of {r['repeats']} repeats:"]
    for case, what in (("paper40", "paper suite, 40 runs"), ("short2", "2-run suite (4 s runs)")):
        if f"{case}_pool1" not in r:
            continue
        for n in (1, 2):
            pool, dask = r[f"{case}_pool{n}"]["wall_s"], r[f"{case}_dask{n}"]["wall_s"]
            where = "in-process" if n == 1 else "process pool"
            lines.append(
                f"  {what}, {n} worker{'s' if n > 1 else ''}: {where} {pool:.2f} s, LocalCluster {dask:.2f} s "
                f"({(dask / pool - 1) * 100:+.1f} %)"
            )
    return "\n".join(lines)
