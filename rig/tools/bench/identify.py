"""``rig bench --identify``: the identification goals of docs/identification.md, measured and printed.

A "true" plant is the default one with known perturbations (friction ×1.4, dead volumes ×1.25, valve null +0.05 V,
spool 300 Hz). The sim records the shipped chirp excitation (60 s, baseline controller, sensor noise and
quantisation on) on it; ``rig identify``'s fit starts from the unperturbed plant and is timed. Then:

* recovery: each parameter's error against the truth (the null's against its offset from 5.0 V), and whether the
  truth lies within 3 standard errors;
* prediction: held-out profiles (not used in the fit) run closed loop on the true plant, on the calibrated sim and
  on the uncalibrated one, over five seeds each (paired and unpaired, see :func:`_predictions`); the s1rms of each.

Nothing here is asserted: the figures are printed, and a shortfall is a shortfall.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, cast

from rig.identify.base import Base
from rig.identify.fit import fit
from rig.identify.params import say_stderr
from rig.identify.recordings import load_recording, prepare
from rig.identify.validate import default_threads
from rig.profile.catalog import shipped, shipped_name
from rig.profile.load import load_profile
from rig.record.schema import ran_to_end
from rig.run.plan import RunRequest
from rig.run.supervisor import run

TRUTH = {
    "fc_ext_n": 40.0 * 1.4,
    "fc_ret_n": 32.0 * 1.4,
    "fs_ext_n": 60.0 * 1.4,
    "fs_ret_n": 50.0 * 1.4,
    "v0a_m3": 3.0e-5 * 1.25,
    "v0b_m3": 3.0e-5 * 1.25,
    "u_null_v": 5.02 + 0.05,
    "spool_hz": 300.0,
}
EXCITATION = shipped("identify/chirp")
HELD_OUT = (
    (shipped("paper/sine_025hz"), "baseline"),
    (shipped("paper/step"), "arnnc"),
)
NULL_CENTRE_V = 5.0


def say(msg: str, quiet: bool) -> None:
    if not quiet:
        print(f"bench: identify: {msg}", file=sys.stderr, flush=True)


def _truth_sets(extra: dict[str, float] | None = None) -> list[str]:
    return [f"plant.params.{k}={v!r}" for k, v in {**TRUTH, **(extra or {})}.items()]


def _record(profile: Path, controller: str, out: Path, seed: int | None, sets: list[str]) -> Path:
    res = run(RunRequest(load_profile(profile, sets), controller=controller, seed=seed, out_dir=out, rerun="off"))
    if not ran_to_end(res.outcome, res.run_record.ended_by):
        raise RuntimeError(f"recording {profile.name} ended {res.outcome}: {res.reason}")
    return out


def rel_error(name: str, value: float, true: float) -> float:
    """Relative error; the valve null's relative to its offset from the nominal centre (5.0 V)."""
    ref = (true - NULL_CENTRE_V) if name == "u_null_v" else true
    return (value - true) / ref


def identify_goals(threads: int | None = None, seeds: int = 1, quiet: bool = False) -> dict[str, Any]:
    """Record, fit and predict as described in the module docstring; returns every figure."""
    threads = threads or default_threads()
    base = Base("the default plant (faithful preset, no overrides)", "faithful", {})
    out: dict[str, Any] = {"truth": TRUTH, "threads": threads, "fits": []}
    with tempfile.TemporaryDirectory(prefix="rig-bench-identify-") as tmp:
        tmpd = Path(tmp)
        for s in range(seeds):
            seed = 11 + s
            say(f"seed {seed}: recording {EXCITATION.name} (60 s) on the true plant", quiet)
            rec_dir = _record(EXCITATION, "baseline", tmpd / f"chirp_{seed}", seed, _truth_sets())
            rec = load_recording(rec_dir)
            prepare(rec, 0.5)
            say(f"seed {seed}: fitting {len(TRUTH)} parameters from the default plant", quiet)
            t0 = time.perf_counter()
            res = fit([rec], base, list(TRUTH), threads=threads, say=(lambda m: None) if quiet else say_stderr)
            wall = time.perf_counter() - t0
            rows = []
            for p in res.params:
                t = TRUTH[p.name]
                row: dict[str, Any] = {"name": p.name, "true": t, "base": p.base, "value": p.value, "se": p.se}
                if p.value is not None and p.se:
                    row["rel_error"] = rel_error(p.name, p.value, t)
                    row["z"] = (p.value - t) / p.se
                row["rugged"] = bool(p.note)
                row["status"] = p.status
                rows.append(row)
            fit_info = {
                "seed": seed,
                "wall_s": wall,
                "evals": res.evals,
                "eval_ms_median": res.eval_ms_median,
                "iterations": res.iterations,
                "ticks": rec.n,
                "params": rows,
                "weighted_rms": res.rms_sigma,
            }
            if s == 0:
                out["predictions"] = _predictions(res.overlay_params(), tmpd, quiet)
            out["fits"].append(fit_info)
    return out


PREDICTION_SEEDS = (1, 2, 3, 4, 5)
UNPAIRED_OFFSET = 1000


def _s1rms(prof: Path, ctl: str, sets: list[str], seed: int, out: Path) -> float:
    res = run(RunRequest(load_profile(prof, sets), controller=ctl, seed=seed, out_dir=out, rerun="off"))
    # a shipped profile on the simulated plant always ends with its metrics (an ERROR run would raise TypeError here)
    return float(cast(float, (res.record.get("metrics") or {}).get("s1rms_mm")))


def _predictions(values: dict[str, float], tmpd: Path, quiet: bool) -> list[dict[str, Any]]:
    """Each held-out case on the true plant, the calibrated sim and the uncalibrated one, over several seeds.

    The s1rms of one run moves with its noise realisation (ARNNC on the step: ±12 % from seed to seed on the same
    plant), so one run against one run would measure the seed as much as the plant. Two comparisons: paired (the same
    seeds on every plant: only the plant differs) and unpaired (the sims on other seeds than the truth, as a bench
    and its sim never share noise), both as means over the seeds."""
    out = []
    truth_sets = _truth_sets()
    sim_sets = {
        "calibrated": [f"plant.params.{k}={v!r}" for k, v in values.items()],
        "uncalibrated": [],
    }
    for prof, ctl in HELD_OUT:
        say(
            f"held out {prof.name} × {ctl}: true plant, calibrated and uncalibrated sim, seeds {PREDICTION_SEEDS}",
            quiet,
        )
        d = tmpd / f"held_{prof.stem}"
        truth = [_s1rms(prof, ctl, truth_sets, sd, d / f"truth_{sd}") for sd in PREDICTION_SEEDS]
        row: dict[str, Any] = {
            "profile": shipped_name(prof),
            "controller": ctl,
            "seeds": list(PREDICTION_SEEDS),
            "true_s1rms_mm": truth,
        }
        for label, sets in sim_sets.items():
            row[f"{label}_paired_s1rms_mm"] = [
                _s1rms(prof, ctl, sets, sd, d / f"{label}_{sd}") for sd in PREDICTION_SEEDS
            ]
            row[f"{label}_unpaired_s1rms_mm"] = [
                _s1rms(prof, ctl, sets, sd + UNPAIRED_OFFSET, d / f"{label}_u{sd}") for sd in PREDICTION_SEEDS
            ]
        out.append(row)
    return out


def _mean(v: list[float]) -> float:
    return sum(v) / len(v)


def format_goals(r: dict[str, Any]) -> str:
    L = [
        "identification goals (rig bench --identify): the chirp excitation, 60 s at 1 kHz, sensor noise and "
        "quantisation on, fitted from the default plant",
        "  truth: friction ×1.4, dead volumes ×1.25, valve null +0.05 V (5.07 V), spool 300 Hz",
    ]
    for f in r["fits"]:
        L.append(
            f"  seed {f['seed']}: {len(f['params'])} parameters + 2 sensor offsets from {f['ticks']} ticks in "
            f"{f['wall_s']:.1f} s ({r['threads']} threads); {f['evals']} residual evaluations, "
            f"{f['eval_ms_median']:.0f} ms each (median), {f['iterations']} iterations; weighted rms "
            f"{f['weighted_rms']['base']:.3g} -> {f['weighted_rms']['fit']:.3g}"
        )
        L.append("    parameter        true        fitted ± se             error    |z|  within 10 %  within 3 se")
        for p in f["params"]:
            if p["value"] is None:
                L.append(f"    {p['name']:14s} {p['true']:10.4g}   not determined")
                continue
            err = p.get("rel_error", math.nan)
            z = abs(p.get("z", math.nan))
            L.append(
                f"    {p['name']:14s} {p['true']:10.4g}  {p['value']:10.4g} ± {p['se']:<10.3g} {err * 100:+7.2f} % "
                f"{z:6.2f}  {'yes' if abs(err) <= 0.1 else 'NO ':11s}  {'yes' if z <= 3 else 'NO'}"
                + ("   (rugged cost)" if p["rugged"] else "")
            )
        ok10 = sum(1 for p in f["params"] if p["value"] is not None and abs(p.get("rel_error", 1)) <= 0.1)
        ok3 = sum(1 for p in f["params"] if p["value"] is not None and abs(p.get("z", 99)) <= 3)
        L.append(f"    within 10 %: {ok10}/{len(f['params'])}; truth within 3 se: {ok3}/{len(f['params'])}")
    for p in r.get("predictions", []):
        t = p["true_s1rms_mm"]
        tm = _mean(t)
        L.append(
            f"  held out {p['profile']} × {p['controller']}, s1rms over seeds {p['seeds'][0]}–{p['seeds'][-1]}: true "
            f"plant mean {tm:.4g} mm (seed to seed {min(t):.4g}–{max(t):.4g})"
        )
        for label in ("calibrated", "uncalibrated"):
            pa = p[f"{label}_paired_s1rms_mm"]
            un = p[f"{label}_unpaired_s1rms_mm"]
            paired = _mean([(a - b) / b for a, b in zip(pa, t, strict=True)]) * 100
            other = (_mean(un) - tm) / tm * 100
            L.append(
                f"    {label:12s} sim: same seeds mean {_mean(pa):.4g} mm ({paired:+.1f} % per seed, mean); "
                f"other seeds mean {_mean(un):.4g} mm ({other:+.1f} % against the true mean)"
            )
    return "\n".join(L)
