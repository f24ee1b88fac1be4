"""Campaigns: the schema and its sweeps, validation before any run, the run key, rows that never raise, and real
Dask clusters (an embedded LocalCluster, and a `dask scheduler` + `dask worker` started as processes on 127.0.0.1)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers import (
    REPO,
    TESTS,
    rig,
    rig_popen,
)

from rig.batch.campaign.runner import run_campaign
from rig.batch.campaign.spec import METRIC_COLUMNS, PARQUET, ROWS_LOG, CampaignSpec, SweepSpec
from rig.batch.campaign.sweep import expand_sweep, load_campaign, run_key
from rig.batch.campaign.worker import load_kernels, run_point
from rig.core.errors import InputError, ProfileError
from rig.profile.load import load_profile
from rig.profile.overrides import apply_overrides
from rig.profile.specfile import load_spec, read_spec

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}

TINY = """
schema_version: 1
name: tiny
profiles: [{profile}]
controllers: [baseline, arc]
seeds: [1, 2]
overrides: [duration_s=1.5, metrics.window_s=1]
sweep:
  grid:
    plant.params.fc_ext_n: [30, 50]
"""


def write(tmp_path: Path, text: str, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text.replace("{profile}", str(REPO / "profiles" / "paper" / "sine_025hz.yaml")))
    return p


def rows(d: Path) -> list[dict]:
    """The table's rows in its order, under the swept paths' own names (as a resume reads them back)."""
    from rig.batch.campaign.rows import ALIASES_KEY

    t = pq.read_table(d / PARQUET)
    aliases = json.loads((t.schema.metadata or {}).get(ALIASES_KEY, b"{}"))
    return [{aliases.get(k, k): v for k, v in r.items()} for r in t.to_pylist()]


# --------------------------------------------------------------------------------------------------------------
# schema, sweeps and validation (no cluster)


def sweep(**kw) -> SweepSpec:
    return SweepSpec(**kw)


def test_grid_zip_and_sampler_blocks_multiply():
    variables, points = expand_sweep(
        sweep(
            grid={"a.x": [1, 2], "a.y": {"start": 10, "stop": 30, "step": 10}},
            zip={"b.u": [0, 1], "b.v": ["p", "q"]},
            lhs={"n": 4, "seed": 3, "params": {"c.w": {"uniform": [5, 7]}}},
        )
    )
    assert [v.name for v in variables] == ["a.x", "a.y", "b.u", "b.v", "c.w"]
    assert len(points) == 2 * 3 * 2 * 4
    assert {(p["b.u"], p["b.v"]) for p in points} == {(0, "p"), (1, "q")}  # zip moves together
    assert sorted({p["a.y"] for p in points}) == [10.0, 20.0, 30.0]
    w = sorted({p["c.w"] for p in points})
    assert len(w) == 4 and all(5 <= x <= 7 for x in w)
    # Latin hypercube: one point in each quarter of the range
    assert sorted(int((x - 5) / 0.5) for x in w) == [0, 1, 2, 3]


def test_distributions_are_seeded_and_bounded():
    spec = {
        "n": 256,
        "seed": 7,
        "params": {
            "p.lu": {"loguniform": [1e-3, 1e-1]},
            "p.n": {"normal": {"mean": 0, "sd": 1, "min": -0.5, "max": 2}},
            "p.c": {"choice": ["x", "y"], "weights": [3, 1]},
            "p.i": {"uniform": [0, 10], "integer": True},
        },
    }
    for kind in ("random", "lhs", "sobol"):
        _, pts = expand_sweep(sweep(**{kind: spec}))
        _, again = expand_sweep(sweep(**{kind: spec}))
        assert pts == again, kind  # the sampler's seed fixes the points
        lu = np.array([p["p.lu"] for p in pts])
        nn = np.array([p["p.n"] for p in pts])
        assert lu.min() >= 1e-3 and lu.max() <= 1e-1 and np.median(lu) == pytest.approx(1e-2, rel=0.5)
        assert nn.min() >= -0.5 and nn.max() <= 2 and len(set(nn)) > 200  # truncated, nothing piled on a bound
        assert 0.6 < sum(p["p.c"] == "x" for p in pts) / len(pts) < 0.9
        assert all(isinstance(p["p.i"], int) for p in pts)
    _, clipped = expand_sweep(
        sweep(random={"n": 200, "params": {"p.n": {"normal": {"mean": 0, "sd": 1, "max": 0.0, "bounds": "clip"}}}})
    )
    assert sum(p["p.n"] == 0.0 for p in clipped) > 50  # clip: everything above the bound sits on it


@pytest.mark.parametrize(
    "body,words",
    [
        ("sweep: {grid: {plant.params.fc_ext_n: {start: 1, stop: 2}}}", "give exactly one of num and step"),
        ("sweep: {zip: {a.b: [1, 2], c.d: [1]}}", "every list must have the same length (a.b: 2, c.d: 1)"),
        ("sweep: {random: {n: 3, params: {a.b: {uniform: [2, 1]}}}}", "lo < hi"),
        ("sweep: {random: {n: 3, params: {a.b: {}}}}", "give exactly one distribution"),
        (
            "sweep: {lhs: {n: 3, params: {x: {uniform: [0, 1]}}}, sobol: {n: 4, params: {y: {uniform: [0, 1]}}}}",
            "at most one of random, lhs and sobol",
        ),
        ("sweep: {grid: {plant.params.fc_ext_n: [1]}, zip: {plant.params.fc_ext_n: [2]}}", "swept twice"),
        ("seeds: [1, -1]", "seeds must be >= 0"),
        ("keep: everything", "keep: Input should be 'metrics', 'signals' or 'all'"),
        ("sweeps: {}", "sweeps: unknown field"),
        ("controllers: [nope]", "controllers.0: unknown controller 'nope'"),
    ],
)
def test_bad_campaign_file_is_one_line(tmp_path, body, words):
    p = write(tmp_path, "schema_version: 1\nname: bad\nprofiles: [{profile}]\n" + body + "\n")
    with pytest.raises(ProfileError) as e:
        load_campaign(p)
    msg = str(e.value)
    assert words in msg and str(p) in msg and "\n" not in msg


def test_an_invalid_point_stops_the_campaign_naming_its_values(tmp_path):
    p = write(tmp_path, TINY.replace("[30, 50]", "[30, -5, -7]"))
    with pytest.raises(ProfileError) as e:
        load_campaign(p)
    msg = str(e.value)
    assert "2 of 3 points invalid, nothing was run" in msg
    assert "point 1 (plant.params.fc_ext_n=-5) of sine_025hz" in msg
    assert "plant.params.fc_ext_n: Input should be greater than or equal to 0, got -5" in msg


def test_a_runs_recorded_overrides_reproduce_its_point(tmp_path):
    """The overrides a run records are --set text that gives back its profile data exactly: a sampled value keeps
    every digit (not 6 significant ones), a factor's product too."""
    p = write(
        tmp_path,
        TINY.replace(
            "  grid:\n    plant.params.fc_ext_n: [30, 50]",
            "  lhs:\n    n: 3\n    seed: 4\n    params:\n      plant.params.vs_mps: {loguniform: [0.005, 0.02]}\n"
            "      friction: {uniform: [0.5, 1.5], scales: [plant.params.fc_ext_n]}\n"
            "      controller.params.arc.td_h0_s: {choice: [0.004, 1.0e-05]}",
        ),
    )
    c = load_campaign(p)
    base = read_spec(REPO / "profiles" / "paper" / "sine_025hz.yaml")
    for t in c.tasks:
        assert apply_overrides(base, t["overrides"]) == t["data"], t["overrides"]


def test_factor_scales_the_resolved_values_and_every_value_is_a_column(tmp_path):
    p = write(
        tmp_path,
        TINY.replace(
            "plant.params.fc_ext_n: [30, 50]",
            "friction: {values: [0.5, 1.5], scales: [plant.params.fc_ext_n, plant.params.fs_ret_n]}\n"
            "    controller.params.arc.k2: {start: 100, stop: 1000, num: 2, log: true}",
        ),
    )
    c = load_campaign(p)
    assert c.columns == ["friction", "plant.params.fc_ext_n", "plant.params.fs_ret_n", "controller.params.arc.k2"]
    assert len(c.tasks) == 4 * 2 * 2  # 4 points × 2 controllers × 2 seeds
    first = c.tasks[0]["columns"]
    assert first == {
        "friction": 0.5,
        "plant.params.fc_ext_n": 20.0,  # 0.5 × the preset's 40 N
        "plant.params.fs_ret_n": 25.0,
        "controller.params.arc.k2": 100.0,
    }
    assert c.tasks[0]["data"]["plant"]["params"]["fc_ext_n"] == 20.0


@pytest.mark.system
def test_figures_over_one_and_two_swept_parameters(tmp_path):
    from rig.batch.campaign.report import write_figures, write_summary

    rng = np.random.default_rng(1)
    rows_ = [
        {
            "key": f"k{i}",
            "profile": "p",
            "controller": c,
            "seed": s,
            "outcome": "PASS" if v < 1.5 else "FAIL",
            "a": a,
            "b": b,
            "u": float(rng.uniform()),
            "s1rms_mm": v,
            "s1m_mm": 2 * v,
        }
        for i, (c, s, a, b) in enumerate(
            (c, s, a, b) for c in ("arc", "arnnc") for s in (1, 2) for a in (1.0, 2.0, 3.0) for b in (10, 20)
        )
        for v in [a * (1.2 if c == "arc" else 1.0) + b / 100 + s / 10]
    ]
    names = write_figures(rows_, ["a", "b", "u"], ["a", "b"], tmp_path)
    assert names == [
        "fig_distribution.png",
        "fig_s1rms_mm_vs_a.png",
        "fig_s1rms_mm_vs_b.png",
        "fig_s1rms_mm_vs_u.png",
        "fig_s1rms_mm_heatmap.png",
    ]
    meta = {
        "campaign": "t",
        "counts": {"PASS": 13, "FAIL": 11, "ERROR": 0, "ABORTED": 0},
        "runs_planned": 24,
        "interrupted": False,
        "wall_s": 1.0,
        "runs_this_time": 24,
        "runs_done_before": 0,
        "swept_columns": ["a"],
    }
    stats = write_summary(rows_, meta, tmp_path)["controllers"]
    arc = next(x for x in stats if x["controller"] == "arc")
    vals = [r["s1rms_mm"] for r in rows_ if r["controller"] == "arc"]
    assert arc["n"] == 12 and arc["s1rms_mm"]["mean"] == pytest.approx(np.mean(vals))
    assert arc["s1rms_mm"]["p95"] == pytest.approx(np.percentile(vals, 95))
    assert arc["pass_fraction"] == sum(v < 1.5 for v in vals) / 12
    assert "## Worst runs" in (tmp_path / "summary.md").read_text()


@pytest.mark.system
def test_the_summary_compares_each_controller_with_the_pid_plant_by_plant(tmp_path):
    """Per plant (a point of a profile) the mean s1rms over the seeds against the baseline's on the same plant: how
    many plants at or below it and the worst ratio, in summary.json, summary.md and the terminal's table. A run
    without s1rms makes its plant infinitely worse; a controller without a plant in common says so."""
    from rig.batch.campaign.report import controller_stats, stats_table, write_summary

    pid = {0: (0.5, 0.7), 1: (0.4, 0.4), 2: (0.6, 0.6)}  # point: the baseline's s1rms on seeds 1, 2
    plus = {0: (0.3, 0.5), 1: (0.5, 0.5), 2: (0.2, None)}  # at or below on point 0 (mean 0.4 < 0.6), not on 1, 2
    rows_ = [
        {
            "key": f"{c}{p}{s}",
            "profile": "sine",
            "point": p,
            "controller": c,
            "seed": s,
            "outcome": "PASS",
            "s1rms_mm": v[s - 1],
            "s1m_mm": 1.0,
        }
        for c, table in (("baseline", pid), ("arnnc_plus", plus))
        for p, v in table.items()
        for s in (1, 2)
    ]
    rows_ += [{**rows_[0], "controller": "arc", "point": 9, "key": "arc9"}]
    stats = {s["controller"]: s for s in controller_stats(rows_)}
    v = stats["arnnc_plus"]["vs_reference"]
    assert (v["plants"], v["at_or_below"], v["worst_ratio"], v["worst_point"]) == (3, 1, float("inf"), 2)
    assert "vs_reference" not in stats["baseline"] and stats["arc"]["vs_reference"] is None
    rows_[-2]["s1rms_mm"] = 0.1  # point 2 now 0.15/0.6: the worst is point 1, 1.25
    v = {s["controller"]: s for s in controller_stats(rows_)}["arnnc_plus"]["vs_reference"]
    assert (v["at_or_below"], v["worst_ratio"], v["worst_point"]) == (2, pytest.approx(1.25), 1)
    table = stats_table(controller_stats(rows_), fmt="simple")
    assert "plants <= baseline" in table and "2 of 3" in table and "1.25 (point 1)" in table
    assert "no plant in common" in table
    meta = {
        "campaign": "t",
        "counts": {"PASS": 13, "FAIL": 0, "ERROR": 0, "ABORTED": 0},
        "runs_planned": 13,
        "interrupted": False,
        "wall_s": 1.0,
        "runs_this_time": 13,
        "runs_done_before": 0,
    }
    write_summary(rows_, meta, tmp_path)
    assert "2 of 3" in (tmp_path / "summary.md").read_text()


def test_the_shipped_robustness_campaign_runs_arnnc_plus_and_the_pid_beside_the_papers_controllers():
    spec, _ = load_spec(REPO / "profiles" / "campaigns" / "robustness.yaml", CampaignSpec)
    assert set(spec.controllers) == {"drc", "arc", "arnnc", "arnnc_plus", "baseline"}


def test_run_key_is_the_resolved_run():
    base = load_profile(REPO / "profiles" / "paper" / "sine_025hz.yaml")
    same = load_profile(REPO / "profiles" / "paper" / "sine_025hz.yaml", ["plant.params.fc_ext_n=40"])  # the default
    other = load_profile(REPO / "profiles" / "paper" / "sine_025hz.yaml", ["plant.params.fc_ext_n=41"])
    k = run_key(base, "arc", 1)
    assert k == run_key(base, "arc", 1) and len(k) == 16
    assert k != run_key(base, "arc", 2) and k != run_key(base, "arnnc", 1) and k != run_key(other, "arc", 1)
    # a default written out is still a different profile text, but the resolved plant is the same; the key
    # follows the validated profile, so they differ only through plant.params in the spec itself
    assert run_key(same, "arc", 1) != run_key(other, "arc", 1)


def test_run_point_never_raises(tmp_path):
    load_kernels(["baseline", "arc"], ["sim"])  # as every worker does first: on a cold numba cache this compiles
    c = load_campaign(write(tmp_path, TINY))
    task = dict(c.tasks[0])
    ok = run_point(task)
    assert ok["outcome"] == "PASS" and ok["plant.params.fc_ext_n"] == 30 and ok["s1rms_mm"] > 0
    assert ok["jit_compiles"] == 0 and ok["wall_s"] > 0
    broken = dict(task, data={**task["data"], "duration_s": -1})
    row = run_point(broken)
    assert row["outcome"] == "ERROR" and "duration_s" in row["reason"] and row["key"] == task["key"]


# --------------------------------------------------------------------------------------------------------------
# on a LocalCluster


@pytest.mark.system
def test_local_cluster_runs_every_point_keeps_errors_and_resumes(tmp_path):
    load_kernels(["baseline", "arc"], ["sim"])  # the numba cache is warm: no worker may compile
    text = TINY.replace("controllers: [baseline, arc]", "controllers: [baseline, arc, 'campaign_plugins:Exploding']")
    text = text.replace("[30, 50]", "[30, 50]\n    controller.params.exploding.explode_at_s: [null, 0.5]")
    # a plugin's gains go under its name once it is the profile's controller
    text = text.replace("overrides: [", "overrides: ['controller.name=campaign_plugins:Exploding', ")
    c = load_campaign(write(tmp_path, text))
    assert len(c.tasks) == 2 * 2 * 3 * 2  # 4 points, 3 controllers, 2 seeds, minus nothing: 24
    out = tmp_path / "out"
    s = run_campaign(c, out, workers=2, progress=False)
    r = rows(out)
    assert len(r) == 24 and [x["key"] for x in r] == [t["key"] for t in c.tasks]  # plan order
    assert {x["plant.params.fc_ext_n"] for x in r} == {30, 50}
    boom = [
        x
        for x in r
        if x["controller"] == "campaign_plugins:Exploding" and x["controller.params.exploding.explode_at_s"] == 0.5
    ]
    assert len(boom) == 4 and all(x["outcome"] == "ERROR" and "boom at 0.500 s" in x["reason"] for x in boom)
    assert sum(x["outcome"] == "PASS" for x in r) == 20
    assert s["counts"] == {"PASS": 20, "FAIL": 0, "ERROR": 4, "ABORTED": 0} and not s["interrupted"]
    assert len({x["worker"] for x in r}) == 2
    assert all(w["compiled"] == 0 for w in s["workers"]) and all(x["jit_compiles"] == 0 for x in r if x["ticks"])
    md = (out / "summary.md").read_text()
    assert "| arc " in md and "100.0%" in md and "boom at" in md
    assert (out / "fig_distribution.png").stat().st_size > 1000
    assert (out / "fig_s1rms_mm_vs_plant_params_fc_ext_n.png").exists()
    assert not (out / "fig_s1rms_mm_heatmap.png").exists()  # one numeric grid axis only

    # lose five finished rows, as if the campaign had stopped early: --resume runs exactly those
    lines = (out / ROWS_LOG).read_text().splitlines()
    lost = {json.loads(x)["key"] for x in lines[-5:]}
    (out / ROWS_LOG).write_text("\n".join(lines[:-5]) + "\n")
    (out / PARQUET).unlink()
    before = {x["key"]: x for x in r}
    # ... and keeps their records and signals when asked (--keep signals)
    s2 = run_campaign(load_campaign(write(tmp_path, text), keep="signals"), out, workers=1, resume=True, progress=False)
    r2 = rows(out)
    assert s2["runs_this_time"] == 5 and s2["runs_done_before"] == 19 and len(r2) == 24
    kept = [x for x in r2 if x["run_dir"]]
    assert {x["key"] for x in kept} == lost
    for x in kept:
        assert Path(x["run_dir"]) == (out / "runs" / x["key"]).resolve()
        assert (Path(x["run_dir"]) / "signals.parquet").exists() and (Path(x["run_dir"]) / "record.json").exists()
    for x in r2:
        if x["key"] in lost or x["outcome"] == "ERROR":
            continue
        assert x["finished_utc"] == before[x["key"]]["finished_utc"]  # not run again
    for x in r2:  # and the runs made again give the same figures, bit for bit
        for m in METRIC_COLUMNS:
            assert x[m] == before[x["key"]][m] or (x[m] is None and before[x["key"]][m] is None)


@pytest.mark.system
def test_out_dir_rules(tmp_path):
    c = load_campaign(write(tmp_path, TINY))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")

    with pytest.raises(InputError, match="exists and is not empty"):
        run_campaign(c, tmp_path / "full", workers=1, progress=False)
    with pytest.raises(InputError, match="holds no campaign"):
        run_campaign(c, tmp_path / "full", workers=1, progress=False, resume=True)


# --------------------------------------------------------------------------------------------------------------
# the command line: the acceptance example, an outside scheduler, Ctrl-C


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, workers: int = 2):
    """`dask scheduler` and `dask worker` as processes on 127.0.0.1 (scheduler file, free ports); always killed."""
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--dashboard-address",
                    "127.0.0.1:0",
                    "--scheduler-file",
                    str(sched_file),
                ],
                env=ENV,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
        deadline = time.monotonic() + 60
        address = None
        while time.monotonic() < deadline and address is None:
            with contextlib.suppress(OSError, ValueError, KeyError):
                address = json.loads(sched_file.read_text())["address"]
            time.sleep(0.05)
        assert address and address.startswith("tcp://127.0.0.1:"), "the scheduler did not start"
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    address,
                    "--nthreads",
                    "1",
                    "--nworkers",
                    str(workers),
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                ],
                cwd=tmp_path,
                env=ENV,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
        yield address
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


@pytest.mark.system(serial=True)
def test_smoke_acceptance_local_resume_and_scheduler_bit_for_bit(tmp_path):
    local, remote = tmp_path / "local", tmp_path / "remote"
    r = rig("campaign", "smoke.yaml", "--workers", "2", "--out", str(local), "--quiet")
    assert r.returncode == 0, r.stderr
    assert "dashboard http://127.0.0.1:" in r.stderr
    t = pq.read_table(local / PARQUET)
    assert t.num_rows == 8
    for col in ("plant_params_fc_ext_n", "controller", "seed", "outcome", "s1rms_mm"):
        assert col in t.column_names
    first = t.to_pylist()

    r = rig("campaign", "smoke.yaml", "--resume", str(local), "--quiet")
    assert r.returncode == 0, r.stderr
    assert (
        "8 of 8 runs done, 0 to run" in r.stderr
        and "all 8 runs done before (nothing left to run this time)" in r.stdout
    )
    assert pq.read_table(local / PARQUET).num_rows == 8

    with dask_cluster(tmp_path) as address:
        r = rig("campaign", "smoke.yaml", "--scheduler", address, "--out", str(remote), "--quiet")
    assert r.returncode == 0, r.stderr
    second = pq.read_table(remote / PARQUET).to_pylist()
    assert [x["key"] for x in second] == [x["key"] for x in first]
    for a, b in zip(first, second, strict=True):
        for m in METRIC_COLUMNS:
            assert a[m] == b[m] or (a[m] is None and b[m] is None), m  # bit for bit
    assert not {x["worker"] for x in second} & {x["worker"] for x in first}  # other workers


@pytest.mark.system
def test_bad_cluster_arguments_are_one_line(tmp_path):
    r = rig("campaign", "smoke.yaml", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1")
    assert r.returncode == 2 and "give only one" in r.stderr
    r = rig(
        "campaign",
        "smoke.yaml",
        "--scheduler",
        "tcp://127.0.0.1:9",
        "--connect-timeout",
        "1",
        "--out",
        str(tmp_path / "x"),
    )
    assert r.returncode == 2 and "no Dask scheduler answers at tcp://127.0.0.1:9" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "x").exists()
    r = rig("campaign", "smoke.yaml", "--scheduler-file", str(tmp_path / "none.json"), "--out", str(tmp_path / "y"))
    assert r.returncode == 2 and "--scheduler-file" in r.stderr and "no such file" in r.stderr
    r = rig("campaign", "smoke.yaml", "--dry-run")
    assert r.returncode == 0 and "8 runs" in r.stdout


@pytest.mark.system(serial=True)
def test_ctrl_c_keeps_the_finished_rows(tmp_path):
    camp = write(
        tmp_path,
        TINY.replace("[30, 50]", "{start: 20, stop: 59, step: 1}").replace("duration_s=1.5", "duration_s=3"),
    )
    out = tmp_path / "out"
    p = rig_popen(
        "campaign",
        str(camp),
        "--workers",
        "2",
        "--out",
        str(out),
        "--quiet",
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            j = out / ROWS_LOG
            if j.exists() and len(j.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)
        assert p.poll() is None, "the campaign ended before it could be interrupted"
        os.killpg(p.pid, signal.SIGINT)  # Ctrl-C at a terminal: the whole process group
        stdout, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, err  # stopped by Ctrl-C, as a shell reports it
    assert "Traceback" not in err, err
    s = json.loads((out / "summary.json").read_text())
    r = rows(out)
    assert s["interrupted"] and 3 <= len(r) < 160 and all(x["outcome"] == "PASS" for x in r)
    assert f"--resume {out}" in stdout


@pytest.mark.system
def test_readme_duckdb_queries_and_the_printed_hint_run(tmp_path):
    import duckdb
    import pyarrow.parquet as pq

    from rig.batch.campaign.report import query_hint

    readme = "\n".join(p.read_text() for p in [REPO / "README.md", *(REPO / "docs").glob("*.md")])
    lines = [x for x in readme.splitlines() if x.startswith('python -c "import duckdb') and "campaign.parquet" in x]
    assert len(lines) == 2
    out = tmp_path / "smoke"
    run_campaign(load_campaign(REPO / "smoke.yaml"), out, workers=1, progress=False, figures=False)
    for line in lines:  # the README's commands, as a shell runs them, on this campaign's table
        cmd = line.replace("logs/smoke/campaign.parquet", str(out / PARQUET)).replace("python", sys.executable, 1)
        r = subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "arc" in r.stdout and "arnnc" in r.stdout, r.stderr
    hint = query_hint(out / PARQUET).replace("python", sys.executable, 1)
    r = subprocess.run(hint, shell=True, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "arnnc" in r.stdout, r.stderr
    got = duckdb.sql(f"select plant_params_fc_ext_n v from '{out / PARQUET}' group by v order by v").fetchall()
    assert got == [(30.0,), (50.0,)]  # a swept column queried without quotes
    t = pq.read_table(out / PARQUET)
    assert t.schema.field("finished_utc").type == pa.timestamp("us", tz="UTC")
    assert "plant.params.fc_ext_n" not in t.column_names  # one name per column: the dotted duplicate is gone
    assert json.loads(t.schema.metadata[b"rig.column_aliases"]) == {"plant_params_fc_ext_n": "plant.params.fc_ext_n"}


@pytest.mark.system
def test_a_resume_reads_the_sql_named_table_back_as_the_rows_it_wrote(tmp_path):
    from rig.batch.campaign.rows import read_rows

    out = tmp_path / "smoke"
    run_campaign(load_campaign(REPO / "smoke.yaml"), out, workers=1, progress=False, figures=False)
    (out / "rows.jsonl").unlink()  # only the table is left
    rows = read_rows(out)
    assert len(rows) == 8 and all(
        "plant_params_fc_ext_n" not in r and "plant.params.fc_ext_n" in r for r in rows.values()
    )
    assert all(isinstance(r["finished_utc"], str) and r["finished_utc"].endswith("Z") for r in rows.values())


def test_set_file_is_validated_in_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("overrides: [plant.payload_kg=1, oops]\n")
    r = rig("run", "profiles/paper/step.yaml", "--set-file", str(bad))
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert f"--set-file: {bad}: overrides.1: --set 'oops': expected KEY.PATH=VALUE" in r.stderr
    bad.write_text("overrides: [plant.payload_kg=1]\nextra: 1\n")
    r = rig("suite", "profiles/paper/suite.yaml", "--set-file", str(bad))
    assert r.returncode == 2 and "extra: unknown field" in r.stderr


def test_a_gains_file_for_several_controllers_serves_each(tmp_path):
    """rig tune's best.yaml names ARC's and ARNNC's gains; a run of either takes it (as a suite takes overrides for
    several controllers), while a typed --set for a controller the run does not use is still refused."""
    best = tmp_path / "best.yaml"
    best.write_text("overrides: [controller.params.arc.k2=300, controller.params.arnnc.k2=30]\n")
    args = ("--set", "duration_s=2", "--set", "metrics.window_s=1", "--rerun", "off", "--json")
    r = rig(
        "run",
        "profiles/paper/step.yaml",
        "--controller",
        "arnnc",
        "--set-file",
        str(best),
        *args,
        "--out",
        str(tmp_path / "a"),
    )
    assert r.returncode in (0, 1), r.stderr
    rec = json.loads((tmp_path / "a" / "record.json").read_text())
    assert rec["controller"]["params"]["k2"] == 30
    r = rig(
        "run",
        "profiles/paper/step.yaml",
        "--controller",
        "arnnc",
        "--set",
        "controller.params.arc.k2=300",
        *args,
        "--out",
        str(tmp_path / "b"),
    )
    assert r.returncode == 2 and "would be ignored" in r.stderr


@pytest.mark.system(serial=True)
def test_a_ctrl_c_while_the_cluster_starts_is_acted_on_with_the_cluster_up_and_closed(monkeypatch):
    """SIGINT ~3 s into a campaign (its LocalCluster still starting) raised half-way through the cluster's start:
    nothing could close it and distributed's teardown printed "AssertionError: Status.init" (issue 28 item 10). The
    signal is now noted while the cluster starts and raised once it is up, inside the block that closes it."""
    import distributed

    from rig.batch.campaign import cluster as cluster_module
    from rig.run.interrupts import interruptible

    started = []
    real = distributed.LocalCluster

    def starting(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # the Ctrl-C, while the cluster starts
        c = real(*args, **kwargs)
        started.append(c)
        return c

    monkeypatch.setattr(distributed, "LocalCluster", starting)
    with pytest.raises(KeyboardInterrupt), interruptible(), cluster_module.open_client(workers=1):
        pytest.fail("the block ran although the Ctrl-C came first")
    assert len(started) == 1 and started[0].status.name == "closed"


def test_what_an_interrupted_clusters_teardown_leaves_unretrieved_prints_nothing(capfd):
    """A Ctrl-C to a campaign at 9.77 s printed asyncio's "Future exception was never retrieved" and a traceback of
    distributed's CommClosedError after the command's last line (scripts/adversarial.py --only round3)."""
    import asyncio

    from rig.batch.campaign import cluster as cluster_module

    levels = cluster_module.quiet_distributed()
    loop = asyncio.new_event_loop()
    try:
        fut = loop.create_future()
        fut.set_exception(ConnectionError("Stream is closed"))  # as the scheduler's broadcast leaves one
        del fut
        cluster_module.settle_teardown(levels)
    finally:
        loop.close()
    assert "never retrieved" not in capfd.readouterr().err


@pytest.mark.system(serial=True)
def test_a_signal_while_the_cluster_closes_is_acted_on_once_it_is_closed(monkeypatch):
    """A SIGTERM while a finished campaign closed its cluster was held for the teardown and then dropped: the
    campaign exited 1 with a summary that said it was not interrupted (signal_harness.py, seed 28, at 7.1-7.9 s)."""
    from distributed import Client

    from rig.batch.campaign import cluster as cluster_module
    from rig.core.errors import Aborted
    from rig.run.interrupts import interruptible

    real_close = Client.close

    def close_with_sigterm(self, *a, **kw):
        os.kill(os.getpid(), signal.SIGTERM)  # the signal, while the client closes
        return real_close(self, *a, **kw)

    monkeypatch.setattr(Client, "close", close_with_sigterm)
    with pytest.raises(Aborted, match="SIGTERM"), interruptible(), cluster_module.open_client(workers=1):
        pass


@pytest.mark.system(serial=True)
def test_kill_9_of_a_campaign_leaves_no_leaked_semaphore_warning(tmp_path):
    import signal

    out = tmp_path / "c"
    p = subprocess.Popen([sys.executable, "-m", "rig", "campaign", REPO / "smoke.yaml", "--workers", "2", "--out", out],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    end = time.monotonic() + 240
    rows = out / "rows.jsonl"
    while time.monotonic() < end and p.poll() is None:  # a row: the cluster is up, its workers hold their semaphores
        if rows.exists() and rows.stat().st_size:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    _, err = p.communicate(timeout=120)  # returns once every child holding stderr (workers, tracker) is gone
    assert p.returncode == -9
    # the tracker still unlinks them (seen by hand: /dev/shm empty after; other processes share it, so no assert)
    assert "leaked semaphore" not in err and "Traceback" not in err, err
