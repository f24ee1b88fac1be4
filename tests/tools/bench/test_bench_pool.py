"""``rig bench --pools`` (rig/tools/bench/pool.py): the runs each configuration is given, interleaved per repeat,
their medians, whether every configuration ended its runs alike, and the lines printed for given figures. The Dask
cluster is never started here: both paths are replaced but for one real 1-worker pool of one short run."""

from __future__ import annotations

from helpers import SHORT_PROFILE

from rig.batch.suite import case_args, load_suite
from rig.tools.bench import pool


def test_pool_bench_interleaves_every_configuration_per_repeat_and_keeps_medians(monkeypatch):
    calls = []
    walls = iter(range(1, 100))

    def fake(kind):
        def on(args, n):
            calls.append((kind, n, len(args)))
            return float(next(walls)), sorted("PASS" for _ in args)

        return on

    monkeypatch.setattr(pool, "_on_pool", fake("pool"))
    monkeypatch.setattr(pool, "_on_local_cluster", fake("dask"))
    r = pool.pool_bench(repeats=2, quiet=True)
    one_repeat = [
        (kind, n, runs) for runs in (40, 2) for kind, n in (("pool", 1), ("pool", 2), ("dask", 1), ("dask", 2))
    ]
    # the paper suite's 8 cases × 5 controllers, the 2-run suite's first case × ARC and ARNNC; each repeat in turn
    assert calls == one_repeat * 2
    assert r["repeats"] == 2 and r["same_outcomes"] is True
    # samples in the order run: the paper suite's pool1 took walls 1 and 9, its median the mean of the two
    assert r["paper40_pool1"] == {"wall_s": 5.0, "samples_s": [1.0, 9.0]}
    assert r["short2_dask2"] == {"wall_s": 12.0, "samples_s": [8.0, 16.0]}


def test_pool_bench_says_when_the_configurations_ended_their_runs_differently(monkeypatch):
    monkeypatch.setattr(pool, "_on_pool", lambda args, n: (1.0, ["PASS"] * len(args)))
    monkeypatch.setattr(pool, "_on_local_cluster", lambda args, n: (1.0, ["ERROR"] + ["PASS"] * (len(args) - 1)))
    r = pool.pool_bench(repeats=1, quiet=True, cases=("short2",))
    assert r["same_outcomes"] is False
    assert "paper40_pool1" not in r and set(r) == {"repeats", "same_outcomes"} | {
        f"short2_{c}" for c in ("pool1", "pool2", "dask1", "dask2")
    }


def test_the_suites_own_pool_runs_the_jobs_and_returns_their_outcomes(tmp_path):
    (tmp_path / "short.yaml").write_text(SHORT_PROFILE)
    (tmp_path / "s.yaml").write_text("schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [short.yaml]\n")
    suite = load_suite(tmp_path / "s.yaml", ("duration_s=0.5", "metrics.window_s=0.25"))
    args = [case_args(suite, p, "baseline", tmp_path / "runs", 1, "off", False) for p in suite.profiles]
    wall_s, outcomes = pool._on_pool(args, 1)  # one worker: in this process, as rig suite does
    assert outcomes == ["PASS"] and wall_s > 0
    assert (tmp_path / "runs" / "short_baseline" / "record.json").is_file()


def _fig(s: float) -> dict:
    return {"wall_s": s, "samples_s": [s]}


def test_format_pools_prints_each_suite_and_worker_count_with_the_clusters_cost():
    r = {
        "repeats": 3,
        "paper40_pool1": _fig(10.0),
        "paper40_dask1": _fig(12.5),
        "paper40_pool2": _fig(8.0),
        "paper40_dask2": _fig(6.0),
        "short2_pool1": _fig(2.0),
        "short2_dask1": _fig(3.0),
        "short2_pool2": _fig(1.5),
        "short2_dask2": _fig(4.5),
    }
    assert pool.format_pools(r).splitlines() == [
        "suite runs: the suite's pool against the campaign's LocalCluster, medians of 3 repeats:",
        "  paper suite, 40 runs, 1 worker: in-process 10.00 s, LocalCluster 12.50 s (+25.0 %)",
        "  paper suite, 40 runs, 2 workers: process pool 8.00 s, LocalCluster 6.00 s (-25.0 %)",
        "  2-run suite (4 s runs), 1 worker: in-process 2.00 s, LocalCluster 3.00 s (+50.0 %)",
        "  2-run suite (4 s runs), 2 workers: process pool 1.50 s, LocalCluster 4.50 s (+200.0 %)",
    ]


def test_format_pools_leaves_out_a_suite_that_was_not_measured():
    r = {"repeats": 1, **{f"short2_{c}": _fig(1.0) for c in ("pool1", "pool2", "dask1", "dask2")}}
    lines = pool.format_pools(r).splitlines()
    assert len(lines) == 3 and not any("paper suite" in ln for ln in lines)
    assert lines[1] == "  2-run suite (4 s runs), 1 worker: in-process 1.00 s, LocalCluster 1.00 s (+0.0 %)"
