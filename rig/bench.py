"""``rig bench``: speed figures measured side by side in one invocation, as medians of interleaved repeats.

Section "loop": the 40 s ``sine_025hz`` profile with the baseline controller on the sim backend in lockstep; the
figure is simulated time over the wall time of the loop (setup and record writing excluded; the end-to-end figure
is printed too). The peer, kept here and never used by the product, is the straightforward way to write the same
simulation: the same plant equations (the same compiled right-hand side) integrated by
``scipy.integrate.solve_ivp`` (RK45, max_step = h_sim) once per tick, with the same controller and sensor model.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
from scipy.integrate import solve_ivp

from rig.controllers import controller_class
from rig.drivers import plant
from rig.drivers.plant_params import pack
from rig.drivers.sim import SimBackend
from rig.profile import load_profile
from rig.reference import evaluate, trajectory
from rig.suite import load_suite, run_suite
from rig.supervisor import RunRequest, run

REPO = Path(__file__).resolve().parent.parent
BENCH_PROFILE = REPO / "profiles" / "paper" / "sine_025hz.yaml"


def _say(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def run_ours(profile, controller: str = "baseline") -> dict:
    """One lockstep run through the real supervisor; returns loop and end-to-end speed factors."""

    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        t0 = time.perf_counter()
        res = run(RunRequest(profile, controller=controller, out_dir=Path(tmp) / "run", rerun="off"))
        total = time.perf_counter() - t0
    loop = res.record["loop"]
    if res.outcome not in ("PASS", "FAIL"):
        raise RuntimeError(f"bench run ended {res.outcome}: {res.reason}")
    sim_s = loop["ticks"] * loop["period_s"]
    return {
        "speed_factor": loop["speed_factor"],
        "end_to_end_factor": sim_s / total,
        "work_p50_us": loop["work_p50_us"],
        "sim_s": sim_s,
    }


def run_peer(profile, sim_s: float) -> dict:
    """The straightforward peer for ``sim_s`` simulated seconds: solve_ivp once per tick, same plant and controller."""

    spec = profile.spec
    p = profile.plant
    P = pack(p)
    period = spec.period_s
    n = int(round(sim_s / period))
    refs = evaluate(spec.reference, np.arange(n) * period)
    X = plant.initial_state(P, float(refs[0, 0]), p.pb0_over_ps)
    rng = np.random.default_rng(spec.seed)
    offsets = rng.uniform(-1, 1, 2) * p.p_offset_max_pa
    noise = rng.standard_normal((n, 3))
    ctl = controller_class("baseline")(
        profile.params_for("baseline"), period, trajectory(spec.reference, spec.duration_s)
    )
    ctl.reset()
    dx = np.zeros(plant.N_STATE)

    def f(t, x, u):
        plant.rhs(x, P, u, 0.0, 0.0, dx)
        return dx.copy()

    meas = np.zeros(3)
    t0 = time.perf_counter()
    for k in range(n):
        meas[0] = plant.quantise(X[0] + p.x_noise_m * noise[k, 0], p.x_quant_m)
        meas[1] = plant.quantise(X[2] + p.p_noise_pa * noise[k, 1] + offsets[0], p.p_quant_pa)
        meas[2] = plant.quantise(X[3] + p.p_noise_pa * noise[k, 2] + offsets[1], p.p_quant_pa)
        u = min(10.0, max(0.0, ctl.step(k * period, meas, refs[k])))
        sol = solve_ivp(f, (k * period, (k + 1) * period), X, method="RK45", max_step=p.h_sim_s, args=(u,))
        X = sol.y[:, -1].copy()
    wall = time.perf_counter() - t0
    return {"speed_factor": n * period / wall, "sim_s": n * period, "final_x_m": float(X[0])}


def controller_cost(profile, names=("baseline", "drc", "arc", "arnnc"), ticks: int = 20000) -> dict:
    """Per-tick cost of each controller's ``step`` (µs, p50/p99/max), fed the measurements of a recorded run.

    Inputs come from one baseline run of the profile, so every controller sees realistic, identical signals;
    each call is timed on its own (perf_counter_ns), interleaved controller by controller per block of ticks.
    """

    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        res = run(RunRequest(profile, controller="baseline", out_dir=Path(tmp) / "run", rerun="off"))
        t = pq.read_table(res.out_dir / "signals.parquet")
        meas = np.column_stack([t.column(c).to_numpy() for c in ("y_x_m", "y_pa_pa", "y_pb_pa")])
        refs = np.column_stack([t.column(c).to_numpy() for c in ("ref_x_m", "ref_v_mps", "ref_a_mps2", "ref_j_mps3")])
    n = min(ticks, len(meas))
    period = profile.spec.period_s
    ctls = {}
    for name in names:
        cls = controller_class(name)
        cls.warm_up()
        c = cls(profile.params_for(name), period, trajectory(profile.spec.reference, profile.spec.duration_s))
        c.reset()
        ctls[name] = c
    times = {name: np.zeros(n, dtype=np.int64) for name in names}
    clock = time.perf_counter_ns
    block = 1000
    for start in range(0, n, block):
        for name, c in ctls.items():
            step = c.step
            out = times[name]
            for k in range(start, min(n, start + block)):
                m = meas[k]
                r = refs[k]
                t0 = clock()
                step(k * period, m, r)
                out[k] = clock() - t0
    return {
        name: {
            "p50_us": float(np.percentile(v, 50)) / 1e3,
            "p99_us": float(np.percentile(v, 99)) / 1e3,
            "max_us": float(np.max(v)) / 1e3,
            "ticks": n,
        }
        for name, v in times.items()
    }


def bench(repeats: int = 3, peer_s: float = 2.0, quiet: bool = False) -> dict:
    """Interleave ``repeats`` runs of ours and of the peer; return medians and their ratio."""

    if not BENCH_PROFILE.is_file():
        raise FileNotFoundError(f"bench profile {BENCH_PROFILE} is missing")
    profile = load_profile(BENCH_PROFILE)
    _say("bench: compiling / loading kernels", quiet)
    SimBackend.warm_up()
    controller_class("baseline").warm_up()
    ours, peer = [], []
    for i in range(repeats):
        _say(f"bench: repeat {i + 1}/{repeats}: rig loop, {profile.spec.duration_s:g} s simulated", quiet)
        ours.append(run_ours(profile))
        _say(f"bench: repeat {i + 1}/{repeats}: solve_ivp peer, {peer_s:g} s simulated", quiet)
        peer.append(run_peer(profile, peer_s))
    sf = statistics.median(r["speed_factor"] for r in ours)
    e2e = statistics.median(r["end_to_end_factor"] for r in ours)
    work = statistics.median(r["work_p50_us"] for r in ours)
    peer_sf = statistics.median(r["speed_factor"] for r in peer)
    _say("bench: controller cost per tick", quiet)
    cost = controller_cost(profile)
    return {
        "speed_factor": sf,
        "peer_ratio": sf / peer_sf,
        "end_to_end_factor": e2e,
        "work_p50_us": work,
        "peer_speed_factor": peer_sf,
        "repeats": repeats,
        "profile": str(BENCH_PROFILE.relative_to(REPO)),
        "controller": "baseline",
        "peer": f"scipy solve_ivp RK45 per tick, max_step {profile.plant.h_sim_s:g} s, {peer_s:g} s simulated",
        "controller_cost_us": cost,
    }


def can_realtime(seconds: float = 20.0, quiet: bool = False) -> dict:
    """``seconds`` of --realtime over python-can's virtual bus with the DAQ emulator in this process."""

    profile = load_profile(BENCH_PROFILE, [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}"])
    _say(f"bench: {seconds:g} s real time over the virtual CAN bus, emulator in-process", quiet)
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        res = run(
            RunRequest(
                profile,
                controller="arnnc",
                backend="socketcan",
                realtime=True,
                out_dir=Path(tmp) / "run",
                announce=lambda m: _say(f"bench: realtime: {m}", quiet),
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


def rerun_overhead(seconds: float = 20.0, quiet: bool = False) -> dict:
    """The same --realtime run with --rerun off and --rerun save, and the paper suite both ways (lockstep)."""

    profile = load_profile(BENCH_PROFILE, [f"duration_s={seconds:g}", f"metrics.window_s={min(12.0, seconds):g}"])
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        for mode in ("off", "save"):
            _say(f"bench: {seconds:g} s --realtime, ARNNC, --rerun {mode}", quiet)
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
        suite = load_suite(REPO / "profiles" / "paper" / "suite.yaml")
        for mode in ("off", "save"):
            _say(f"bench: paper suite, lockstep, --rerun {mode}", quiet)
            t0 = time.perf_counter()
            run_suite(
                suite, list(suite.spec.controllers), Path(tmp) / f"suite_{mode}", jobs=1, progress=False, rerun=mode
            )
            out[f"suite_{mode}_s"] = time.perf_counter() - t0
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
        f"  paper suite (32 runs, lockstep, 1 job): off {r['suite_off_s']:.1f} s, "
        f"save {r['suite_save_s']:.1f} s ({r['suite_ratio']:.2f}×)"
    )
    return "\n".join(lines)


def format_report(r: dict) -> str:
    return "\n".join(
        [
            f"rig bench — {r['profile']}, controller {r['controller']}, sim backend, lockstep, "
            f"median of {r['repeats']} interleaved repeats",
            f"  rig loop             {r['speed_factor']:8.1f} × real time   "
            f"(work per tick p50 {r['work_p50_us']:.2f} µs)",
            f"  rig end to end       {r['end_to_end_factor']:8.1f} × real time   (setup, loop, metrics, records; "
            "--rerun off)",
            f"  peer                 {r['peer_speed_factor']:8.1f} × real time   ({r['peer']})",
            f"  ratio rig / peer     {r['peer_ratio']:8.1f}",
            "controller step() per tick, same recorded inputs, µs (includes the Python call):",
            *[
                f"  {name:10s} p50 {c['p50_us']:6.2f}   p99 {c['p99_us']:6.2f}   max {c['max_us']:7.1f}   "
                f"({c['ticks']} ticks)"
                for name, c in r["controller_cost_us"].items()
            ],
        ]
    )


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


def _rss_sampler(pid: int, interval_s: float, out_q, stop_evt, total_s: float = 0.0, report_s: float = 0.0) -> None:
    """In its own process (never a thread beside the loop): the RSS of ``pid`` every ``interval_s`` (kB); with
    ``report_s`` also a progress line on stderr that often (a soak is an hour of silence otherwise)."""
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
    sampler.start()
    _say(f"bench: soak, {seconds:g} s --realtime, {controller}, --rerun {rerun}", quiet)
    t0 = time.monotonic()
    try:
        res = run(
            RunRequest(
                profile,
                controller=controller,
                realtime=True,
                rerun=rerun,
                out_dir=out_dir,
                announce=lambda m: _say(f"bench: realtime: {m}", quiet),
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


def main(
    as_json: bool,
    repeats: int,
    peer_s: float,
    can_s: float | None = None,
    rerun_s: float | None = None,
    soak_s: float | None = None,
) -> int:
    if soak_s:  # a long real-time run on its own: the other sections would only disturb it
        r: dict[str, Any] = {"soak": soak(soak_s)}
        print(json.dumps(r, indent=2) if as_json else format_soak(r["soak"]))
        return 0
    r = bench(repeats=repeats, peer_s=peer_s, quiet=False)
    if can_s:
        r["can_realtime"] = can_realtime(can_s)
    if rerun_s:
        r["rerun"] = rerun_overhead(rerun_s)
    if as_json:
        print(json.dumps(r, indent=2))
    else:
        print(format_report(r))
        if can_s:
            print(format_can(r["can_realtime"]))
        if rerun_s:
            print(format_rerun(r["rerun"]))
    return 0


# ---------------------------------------------------------------------------------------------------------------
# campaigns: throughput on 1 and 2 workers, the overhead of the campaign path, a fresh worker's first run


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

    from rig.profile import profile_from_data

    t0 = time.perf_counter()
    prof = profile_from_data(task["data"], task["source"], task["sha256"], tuple(task["overrides"]))
    run(RunRequest(prof, controller=task["controller"], seed=task["seed"], out_dir=Path(out_dir), rerun="off"))
    shutil.rmtree(out_dir, ignore_errors=True)
    return time.perf_counter() - t0


def _warm(_: int) -> int:
    import os

    from rig.campaign import warm_up

    warm_up(["arc", "arnnc"], ["sim"])
    time.sleep(0.5)  # long enough that every process of the pool takes one
    return os.getpid()


def _bench_campaign(tmp: Path, keep: str, tag: str):
    from rig.campaign import load_campaign

    p = tmp / f"{tag}.yaml"
    p.write_text(CAMPAIGN_BENCH.format(profile=BENCH_PROFILE, keep=keep))
    return load_campaign(p)


def campaign_bench(quiet: bool = False, robustness: bool = False, repeats: int = 3) -> dict:
    """The 40-run campaign (sine_025hz 40 s, ARC and ARNNC, 10 friction values × 2 seeds) on 1 and 2 LocalCluster
    workers; the same 40 runs as a bare in-process loop of supervisor.run and as `rig run` processes (a few); the
    first run of each fresh worker against its later runs. With ``robustness`` also the shipped 1800-run
    robustness campaign."""
    import subprocess

    from rig.campaign import load_campaign, run_campaign, warm_up

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmpd:
        tmp = Path(tmpd)
        camp = _bench_campaign(tmp, "metrics", "c")
        warm_up(["arc", "arnnc"], ["sim"])  # the numba cache is warm (the claim is about a warm cache)
        from rig.profile import profile_from_data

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
            total = time.perf_counter() - t0
            rows = pq2.read_table(tmp / tag / "campaign.parquet").to_pylist()
            shutil_rm(tmp / tag)
            return {
                "run_wall_s": s["run_wall_s"],
                "total_s": total,
                "pass": s["counts"]["PASS"],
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

            with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
                list(ex.map(_warm, range(workers)))
                t0 = time.perf_counter()
                futs = [ex.submit(_bare_one, t, str(tmp / tag / str(i))) for i, t in enumerate(camp.tasks)]
                for f in futs:
                    f.result()
                return time.perf_counter() - t0

        configs: dict[str, Any] = {
            "bare": None,
            "w1_metrics": (1, "metrics"),
            "w1_signals": (1, "signals"),
            "w2_metrics": (2, "metrics"),
            "pool1": 1,
            "pool2": 2,
        }
        samples: dict[str, list] = {k: [] for k in configs}
        for rep in range(repeats):  # interleaved, so a busy spell of the machine hits every configuration alike
            for name, cfg in configs.items():
                _say(f"bench: repeat {rep + 1}/{repeats}: 40 runs, {name}", quiet)
                if cfg is None:
                    samples[name].append(bare(f"bare{rep}"))
                elif isinstance(cfg, int):
                    samples[name].append(pool(cfg, f"{name}{rep}"))
                else:
                    samples[name].append(on_cluster(cfg[0], cfg[1], f"{name}{rep}"))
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
        # `rig run` processes: interpreter start, imports and the numba cache load every time
        n_proc = 4
        _say(f"bench: {n_proc} `rig run` processes (rerun off)", quiet)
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
            _say("bench: the robustness campaign (1800 runs), LocalCluster with one worker per core", quiet)
            rc = load_campaign(REPO / "profiles" / "campaigns" / "robustness.yaml")
            t0 = time.perf_counter()
            s = run_campaign(rc, tmp / "robustness", progress=not quiet, announce=lambda m: _say(f"bench: {m}", quiet))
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


def workers_of(config: str) -> int:
    return int(config[1]) if config.startswith("w") else 1


def shutil_rm(p: Path) -> None:
    import shutil

    shutil.rmtree(p, ignore_errors=True)


def format_campaign(r: dict) -> str:
    w1, w2, sig = r["w1_metrics"], r["w2_metrics"], r["w1_signals"]
    n = r["runs"]
    lines = [
        f"campaign, {n} runs (sine_025hz 40 s, ARC/ARNNC, 10 friction values × 2 seeds), LocalCluster; medians of "
        f"{r['repeats']} interleaved repeats:",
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
        f"  one `rig run` process per run: {r['rig_run_process_s']:.2f} s/run "
        f"({r['rig_run_process_s'] / (r['bare_loop_s'] / n):.1f}× the in-process run)",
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


# ---------------------------------------------------------------------------------------------------------------
# tuned gains against the hand-tuned set of suite_realistic.yaml


def tuned_comparison(best_file: Path, seeds: tuple[int, ...] = (1, 2, 3), quiet: bool = False) -> dict:
    """The 8 paper cases on the realistic preset, seeds 1–3: DRC/ARC/ARNNC with suite_realistic.yaml's gains and
    ARC/ARNNC with ``best_file``'s on top; mean s1rms per controller."""
    import yaml

    from rig.campaign import load_campaign, run_campaign
    from rig.profile import load_overrides_file

    suite = load_suite(REPO / "profiles" / "paper" / "suite_realistic.yaml")
    tuned = load_overrides_file(best_file)
    out: dict[str, Any] = {"best_file": str(best_file), "seeds": list(seeds)}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmpd:
        tmp = Path(tmpd)
        for label, ctls, extra in (("hand", ["drc", "arc", "arnnc"], ()), ("tuned", ["arc", "arnnc"], tuned)):
            spec = {
                "schema_version": 1,
                "name": f"compare_{label}",
                "profiles": [str(p.source) for p in suite.profiles],
                "controllers": ctls,
                "seeds": list(seeds),
                "overrides": list(suite.spec.overrides) + list(extra),
            }
            p = tmp / f"{label}.yaml"
            p.write_text(yaml.safe_dump(spec))
            _say(f"bench: {label} gains, {len(ctls)} controllers × 8 cases × seeds {list(seeds)}", quiet)
            s = run_campaign(load_campaign(p), tmp / label, progress=False, figures=False, announce=lambda m: None)
            import pyarrow.parquet as pq4

            rows = pq4.read_table(tmp / label / "campaign.parquet").to_pylist()
            out[label] = {
                c: {
                    "mean_s1rms_mm": statistics.fmean(
                        r["s1rms_mm"] for r in rows if r["controller"] == c and r["s1rms_mm"] is not None
                    ),
                    "errors": sum(1 for r in rows if r["controller"] == c and r["outcome"] not in ("PASS", "FAIL")),
                    "per_case": {
                        prof.name: statistics.fmean(
                            r["s1rms_mm"]
                            for r in rows
                            if r["controller"] == c and r["profile"] == prof.name and r["s1rms_mm"] is not None
                        )
                        for prof in suite.profiles
                    },
                }
                for c in ctls
            }
            out[label]["counts"] = s["counts"]
    return out


def format_tuned(r: dict) -> str:
    h, t = r["hand"], r["tuned"]
    lines = [
        f"tuned ({r['best_file']}) against suite_realistic.yaml's gains, 8 cases × seeds {r['seeds']}, mean s1rms:"
    ]
    lines.append(f"  drc   hand {h['drc']['mean_s1rms_mm']:.4f} mm")
    for c in ("arc", "arnnc"):
        ch = (t[c]["mean_s1rms_mm"] / h[c]["mean_s1rms_mm"] - 1) * 100
        lines.append(
            f"  {c:5s} hand {h[c]['mean_s1rms_mm']:.4f} mm   tuned {t[c]['mean_s1rms_mm']:.4f} mm   ({ch:+.1f} %; "
            f"errors {h[c]['errors']} / {t[c]['errors']})"
        )
    order = t["arnnc"]["mean_s1rms_mm"] < t["arc"]["mean_s1rms_mm"] < h["drc"]["mean_s1rms_mm"]
    lines.append(f"  ordering ARNNC < ARC < DRC with the tuned gains: {'kept' if order else 'NOT kept'}")
    lines.append("  per case, mean over seeds (mm): case: drc hand | arc hand → tuned | arnnc hand → tuned")
    for case in h["drc"]["per_case"]:
        lines.append(
            f"    {case:17s} {h['drc']['per_case'][case]:7.3f} | {h['arc']['per_case'][case]:7.3f} → "
            f"{t['arc']['per_case'][case]:7.3f} | {h['arnnc']['per_case'][case]:7.3f} → "
            f"{t['arnnc']['per_case'][case]:7.3f}"
        )
    return "\n".join(lines)
