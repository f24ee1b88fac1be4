"""``rig bench``: speed figures measured side by side in one invocation, as medians of interleaved repeats.

Section "loop": the 40 s ``sine_025hz`` profile with the baseline controller on the sim backend in lockstep, on the
compiled loop and on the Python one; the figure is simulated time over the wall time of the loop (setup and record
writing excluded; the end-to-end figure is printed too). The peer, kept here and never used by the product, is the
straightforward way to write the same simulation: the same plant equations (the same compiled right-hand side)
integrated by ``scipy.integrate.solve_ivp`` (RK45, max_step = h_sim) once per tick, with the same controller and
sensor model.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from scipy.integrate import solve_ivp

from rig.controllers import controller_class
from rig.drivers.sim import SimBackend
from rig.plant import kernels as plant
from rig.plant.params import pack
from rig.profile.catalog import shipped_name
from rig.profile.load import load_profile
from rig.profile.reference import evaluate, trajectory
from rig.record.schema import ran_to_end
from rig.run.compiled import CHUNK_TICKS
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.tools.bench.common import BENCH_PROFILE, say


def run_ours(profile, controller: str = "baseline", engine: str = "auto") -> dict:
    """One lockstep run through the real supervisor on the ``engine`` loop; returns loop and end-to-end speed
    factors."""

    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        t0 = time.perf_counter()
        res = run(
            RunRequest(profile, controller=controller, out_dir=Path(tmp) / "run", rerun="off", loop_engine=engine)
        )
        total = time.perf_counter() - t0
    loop = res.record["loop"]
    if not ran_to_end(res.outcome, res.run_record.ended_by):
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


def controller_cost(profile, names=("baseline", "drc", "arc", "arnnc", "arnnc_plus"), ticks: int = 20000) -> dict:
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
    say("bench: compiling / loading kernels", quiet)
    SimBackend.warm_up()
    controller_class("baseline").warm_up()
    ours: dict[str, list[dict]] = {"compiled": [], "python": []}
    peer = []
    for i in range(repeats):
        for engine, runs in ours.items():
            say(f"bench: repeat {i + 1}/{repeats}: rig loop ({engine}), {profile.spec.duration_s:g} s simulated", quiet)
            runs.append(run_ours(profile, engine=engine))
        say(f"bench: repeat {i + 1}/{repeats}: solve_ivp peer, {peer_s:g} s simulated", quiet)
        peer.append(run_peer(profile, peer_s))
    peer_sf = statistics.median(r["speed_factor"] for r in peer)
    loops = {
        engine: {
            "speed_factor": (sf := statistics.median(r["speed_factor"] for r in runs)),
            "peer_ratio": sf / peer_sf,
            "end_to_end_factor": statistics.median(r["end_to_end_factor"] for r in runs),
            "work_p50_us": statistics.median(r["work_p50_us"] for r in runs),
        }
        for engine, runs in ours.items()
    }
    say("bench: controller cost per tick", quiet)
    cost = controller_cost(profile)
    c = loops["compiled"]
    return {
        **c,  # the product's loop (auto takes the compiled one here) leads
        "loops": loops,
        "compiled_over_python": c["speed_factor"] / loops["python"]["speed_factor"],
        "peer_speed_factor": peer_sf,
        "repeats": repeats,
        "profile": shipped_name(BENCH_PROFILE),
        "controller": "baseline",
        "peer": f"scipy solve_ivp RK45 per tick, max_step {profile.plant.h_sim_s:g} s, {peer_s:g} s simulated",
        "controller_cost_us": cost,
    }


def format_report(r: dict) -> str:
    loops = r["loops"]
    lines = [
        f"rig bench — {r['profile']}, controller {r['controller']}, sim backend, lockstep, "
        f"median of {r['repeats']} interleaved repeats",
    ]
    for engine, what in (("compiled", f"one numba call per {CHUNK_TICKS} ticks"), ("python", "the reference loop")):
        lp = loops[engine]
        lines += [
            f"  rig loop, {engine:8s}  {lp['speed_factor']:8.1f} × real time   ({what}; work per tick p50 "
            f"{lp['work_p50_us']:.2f} µs)",
            f"  end to end, {engine:8s} {lp['end_to_end_factor']:6.1f} × real time   (setup, loop, metrics, records; "
            "--rerun off)",
        ]
    lines += [
        f"  peer                 {r['peer_speed_factor']:8.1f} × real time   ({r['peer']})",
        f"  ratio rig / peer     {loops['compiled']['peer_ratio']:8.1f} compiled, "
        f"{loops['python']['peer_ratio']:.1f} python; compiled / python {r['compiled_over_python']:.2f}",
        "controller step() per tick, same recorded inputs, µs (includes the Python call):",
        *[
            f"  {name:10s} p50 {c['p50_us']:6.2f}   p99 {c['p99_us']:6.2f}   max {c['max_us']:7.1f}   "
            f"({c['ticks']} ticks)"
            for name, c in r["controller_cost_us"].items()
        ],
    ]
    return "\n".join(lines)
