"""``rig bench --campaign``'s CPU ratios: what a campaign costs against the kernels it runs, in CPU time, so that the
figures hold on a loaded machine (CPU time is what a run uses, not what it waited for).

Three levels, for the same runs, interleaved repeat by repeat: the bare kernels (the compiled lockstep loop over the
run's ticks, on backend and controller objects built outside a session: plant RK4 and controller, nothing else),
the per-run path (:func:`~rig.batch.campaign.worker.run_point`: plan, loop, metrics, record; ``keep: metrics``) and
the whole ``rig campaign`` command in a fresh process (interpreter, imports, validation, where the runs go, the
outputs), measured as the CPU time of the child process and all it waited for. The campaign is the shipped
robustness campaign cut to 24 plants and one seed, one controller at a time.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from rig.profile.catalog import shipped
from rig.tools.bench.common import say

#: the robustness campaign's cut: plants, controllers (each its own campaign)
N_PLANTS = 24
CONTROLLERS = ("arnnc", "baseline")


def cut_campaign(tmp: Path, controller: str, n_plants: int = N_PLANTS) -> Path:
    """The shipped robustness campaign with ``n_plants`` plants, seed 1 and ``controller``, written under ``tmp``."""
    src = shipped("campaigns/robustness")
    spec = yaml.safe_load(src.read_text())
    spec["name"] = f"robustness{n_plants}_{controller}"
    spec["profiles"] = [str((src.parent / p).resolve()) for p in spec["profiles"]]
    spec["controllers"] = [controller]
    spec["seeds"] = [1]
    spec["sweep"]["lhs"]["n"] = n_plants
    out = tmp / f"{spec['name']}.yaml"
    out.write_text(yaml.safe_dump(spec, sort_keys=False))
    return out


def kernels_cpu_s(task: dict[str, Any]) -> float:
    """CPU time (s) of the compiled lockstep loop alone over ``task``'s run: its backend and controller built and
    armed outside a session, then only :func:`~rig.run.compiled.run_compiled` timed."""
    from rig.profile.load import profile_from_data
    from rig.run.buffers import Buffers
    from rig.run.compiled import run_compiled
    from rig.run.plan import RunRequest, plan_run
    from rig.run.rest import interlocks_of

    prof = profile_from_data(task["data"], task["source"], task["sha256"], tuple(task["overrides"]))
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        plan = plan_run(RunRequest(prof, controller=task["controller"], seed=task["seed"], out_dir=Path(tmp) / "r"))
    backend = plan.backend_cls.create(plan.setup)
    controller = plan.controller_cls(plan.params, plan.period_s, plan.trajectory)
    buf = Buffers.allocate(plan.layout)
    limits = interlocks_of(plan.spec.safety, stroke_m=plan.profile.plant.stroke_m)
    backend.open()
    controller.reset()
    backend.arm()
    c0 = time.process_time()
    res = run_compiled(backend, controller, plan.refs, plan.n_ticks, plan.period_s, limits, buf)
    cpu = time.process_time() - c0
    backend.close()
    if res.error is not None and not isinstance(res.error, Exception):
        raise res.error  # a Ctrl-C stops the bench
    return cpu


def run_point_cpu_s(task: dict[str, Any]) -> float:
    """CPU time (s) of the campaign's per-run path for ``task`` (``keep: metrics``), in this process."""
    from rig.batch.campaign.worker import run_point

    c0 = time.process_time()
    row = run_point(dict(task, keep="metrics"))
    cpu = time.process_time() - c0
    if row["outcome"] == "ABORTED":
        raise KeyboardInterrupt
    return cpu


def command_cpu_s(campaign: Path, out: Path, *extra: str) -> tuple[float, float]:
    """CPU time (s) and wall time (s) of one ``rig campaign`` command in a fresh process, with every process it
    waited for (a LocalCluster's workers too)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "rig", "campaign", str(campaign), "--out", str(out), "--quiet", "--no-figures",
         *extra],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):  # 1: some runs FAILed, which the figures do not mind
        raise RuntimeError(f"rig campaign {campaign.name} exited {p.returncode}: {p.stderr.strip()[-300:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def cpu_ratios(repeats: int = 3, quiet: bool = False, controllers=CONTROLLERS, n_plants: int = N_PLANTS) -> dict:
    """The three levels' CPU for each controller's cut campaign, medians of ``repeats`` interleaved repeats, and
    their ratios to the kernels' CPU."""
    import shutil

    from rig.batch.campaign.sweep import load_campaign
    from rig.batch.campaign.worker import load_kernels

    load_kernels(list(controllers), ["sim"])  # warm: the figures are about a warm numba cache
    out: dict[str, Any] = {"runs": n_plants, "repeats": repeats, "by_controller": {}}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmpd:
        tmp = Path(tmpd)
        files = {c: cut_campaign(tmp, c, n_plants) for c in controllers}
        tasks = {c: load_campaign(f).tasks for c, f in files.items()}
        samples: dict[str, dict[str, list[float]]] = {
            c: {"kernels": [], "per_run": [], "command": [], "command_wall": [], "cluster": [], "cluster_wall": []}
            for c in controllers
        }
        for rep in range(repeats):
            for c in controllers:
                s = samples[c]
                say(f"bench: CPU repeat {rep + 1}/{repeats}: {c}: {n_plants} runs, kernels then per-run path", quiet)
                k = p = 0.0
                for t in tasks[c]:  # run by run, the two levels side by side
                    k += kernels_cpu_s(t)
                    p += run_point_cpu_s(t)
                s["kernels"].append(k)
                s["per_run"].append(p)
                say(f"bench: CPU repeat {rep + 1}/{repeats}: {c}: the whole command, default and --workers 2", quiet)
                cpu, wall = command_cpu_s(files[c], tmp / f"o{rep}{c}")
                s["command"].append(cpu)
                s["command_wall"].append(wall)
                cpu, wall = command_cpu_s(files[c], tmp / f"w{rep}{c}", "--workers", "2")
                s["cluster"].append(cpu)
                s["cluster_wall"].append(wall)
                for d in (tmp / f"o{rep}{c}", tmp / f"w{rep}{c}"):
                    shutil.rmtree(d, ignore_errors=True)
        for c, s in samples.items():
            m = {k: statistics.median(v) for k, v in s.items()}
            out["by_controller"][c] = {
                **{f"{k}_cpu_s" if "wall" not in k else f"{k.replace('_wall', '')}_wall_s": v for k, v in m.items()},
                "per_run_over_kernels": m["per_run"] / m["kernels"],
                "command_over_kernels": m["command"] / m["kernels"],
                "cluster_over_kernels": m["cluster"] / m["kernels"],
                "samples_cpu_s": {k: v for k, v in s.items() if "wall" not in k},
            }
    return out


def format_cpu_ratios(r: dict) -> str:
    lines = [
        f"campaign CPU, the robustness campaign cut to {r['runs']} plants × 1 seed (sine_025hz 40 s, keep metrics), "
        f"medians of {r['repeats']} interleaved repeats; CPU-s and ratio to the kernels' CPU:",
    ]
    for c, x in r["by_controller"].items():
        lines += [
            f"  {c}: kernels {x['kernels_cpu_s']:.2f} CPU-s ({x['kernels_cpu_s'] / r['runs'] * 1e3:.0f} ms/run)",
            f"    per-run path (run_point)       {x['per_run_cpu_s']:6.2f} CPU-s  {x['per_run_over_kernels']:5.2f}×",
            f"    whole command (where it chose) {x['command_cpu_s']:6.2f} CPU-s  {x['command_over_kernels']:5.2f}×  "
            f"({x['command_wall_s']:.1f} s wall)",
            f"    whole command, --workers 2     {x['cluster_cpu_s']:6.2f} CPU-s  {x['cluster_over_kernels']:5.2f}×  "
            f"({x['cluster_wall_s']:.1f} s wall)",
        ]
    return "\n".join(lines)
