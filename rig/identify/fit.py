"""The fit: ``scipy.optimize.least_squares`` within the fields' own bounds, with scans out of flat valleys."""

from __future__ import annotations

import concurrent.futures as cf
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from rig.identify.base import Base
from rig.identify.params import UNDETERMINED_REL_SE, Say, _stderr
from rig.identify.problem import Problem
from rig.identify.recordings import Recording
from rig.identify.stats import ParamResult, _fmt, rugged_se, statistics, undetermined
from rig.plant import resim


@dataclass
class FitResult:
    names: list[str]
    labels: list[str]
    theta: np.ndarray
    params: list[ParamResult]
    offsets: dict[str, tuple[float, float, float, float]]  # name -> (oa, se_a, ob, se_b)
    stats: dict[str, Any]
    rms: dict[str, dict[str, dict[str, float]]]  # recording -> "base"/"fit" -> signal -> rms (SI)
    rms_sigma: dict[str, dict[str, float]]  # "base"/"fit" -> weighted rms of all residuals
    wall_s: float
    evals: int
    eval_ms_median: float
    iterations: int
    message: str
    problem: Problem
    dropped: dict[str, str]
    theta_base: np.ndarray

    def overlay_params(self) -> dict[str, float]:
        """The determined values, for plant_fit.yaml."""
        return {p.name: float(p.value) for p in self.params if p.value is not None}


def per_signal_rms(prob: Problem, theta: np.ndarray) -> dict[str, dict[str, float]]:
    out = {}
    for i, r in enumerate(prob.recs):
        pred = prob.predict(theta, i)
        oa, ob = prob.offsets(theta, i)
        d: dict[str, float] = {}
        d["x_m"] = float(np.sqrt(np.mean((r.y[1:, 0] - pred[1:, 0]) ** 2)))
        if r.uses_pressure:
            d["pa_pa"] = float(np.sqrt(np.mean((r.y[1:, 1] - oa - pred[1:, 1]) ** 2)))
            d["pb_pa"] = float(np.sqrt(np.mean((r.y[1:, 2] - ob - pred[1:, 2]) ** 2)))
        out[r.name] = d
    return out


def _local_fit(prob: Problem, x0: np.ndarray, max_iter: int, ftol: float, say: Say) -> tuple[np.ndarray, str, int]:
    """Trust-region least squares from ``x0`` within the bounds; returns the solution, scipy's message and the
    number of iterations (Jacobians)."""
    it = [0]
    t_it = [time.perf_counter()]

    def jac(theta):
        it[0] += 1
        r = prob.residuals(theta)
        say(f"  iteration {it[0]}: weighted rms {_wrms(r):.5g} ({time.perf_counter() - t_it[0]:.1f} s)")
        t_it[0] = time.perf_counter()
        return prob.jacobian(theta)

    res = least_squares(
        prob.residuals,
        x0,
        jac=jac,
        bounds=(prob.lb, prob.ub),
        x_scale=prob.scale,
        method="trf",
        ftol=ftol,
        xtol=1e-6,
        gtol=1e-8,
        max_nfev=max_iter,
    )
    return res.x, res.message, it[0]


def _scan(prob: Problem, theta: np.ndarray, width: float, points: int, say: Say) -> tuple[bool, np.ndarray]:
    """Coordinate scans over ±``width`` of each plant parameter's scale, keeping any point that lowers the cost.

    Friction makes the cost rugged: whether the piston breaks away within a segment is close to a threshold in
    the static friction, so the cost has steps and a gradient method stops on a terrace. A coarse scan steps over
    them; the local fit then starts again from the best point found."""
    theta = theta.copy()
    r = prob.residuals(theta)
    best = float(r @ r)
    improved = False
    offsets = np.linspace(-1.0, 1.0, points)
    for j in range(prob.n_plant):
        grid = np.clip(theta[j] + width * prob.scale[j] * offsets, prob.lb[j], prob.ub[j])
        trials = []
        for g in grid:
            t = theta.copy()
            t[j] = g
            trials.append(t)

        def cost(t):
            rr = prob._residuals(t, resim.new_work())
            return float(rr @ rr)

        if prob.threads > 1:
            with cf.ThreadPoolExecutor(max_workers=prob.threads) as pool:
                costs = list(pool.map(cost, trials))
        else:
            costs = [cost(t) for t in trials]
        prob.evals += len(trials)
        k = int(np.argmin(costs))
        if costs[k] < best * (1 - 1e-4):
            say(
                f"  scan {prob.labels[j]}: {_fmt(theta[j])} -> {_fmt(grid[k])} lowers the weighted rms "
                f"{math.sqrt(best / len(r)):.5g} -> {math.sqrt(costs[k] / len(r)):.5g}"
            )
            theta = trials[k]
            best = costs[k]
            improved = True
    return improved, theta


def fit(  # noqa: C901 - issue 17: to split
    recordings: list[Recording],
    base: Base,
    names: list[str],
    fit_offsets: bool = True,
    threads: int = 1,
    max_iter: int = 50,
    say: Say = _stderr,
    ftol: float = 1e-6,
    start: dict[str, float] | None = None,
    offsets_start: np.ndarray | None = None,
    scan_rounds: int = 3,
    scan_width: float = 0.3,
    scan_points: int = 12,
) -> FitResult:
    """Fit ``names`` to the recordings from the base plant (or from ``start``).

    A local least-squares fit, then coordinate scans (``scan_rounds`` at most; 0: none) that restart it from any
    better point (:func:`_scan`). Parameters found undetermined are then fixed at their base values and the rest
    fitted again, so they cannot bias the others."""
    t_start = time.perf_counter()
    resim.warm_up()
    dropped: dict[str, str] = {}
    active = list(names)
    start = dict(start or {})
    iterations = 0
    message = ""
    stats = None
    for _pass in range(3):
        prob = Problem(recordings, base, active, fit_offsets, threads)
        x0 = prob.x0.copy()
        for k, n in enumerate(active):
            if n in start:
                x0[k] = start[n]
        if offsets_start is not None:
            x0[prob.n_plant :] = offsets_start
        r0 = prob.residuals(x0)
        say(
            f"fitting {', '.join(active)}"
            + (f" and {len(prob.labels) - prob.n_plant} sensor offsets" if len(prob.labels) > prob.n_plant else "")
            + f" to {len(recordings)} recording(s), {prob.n_rows} residuals; start: weighted rms {_wrms(r0):.4g}"
        )
        theta, message, its = _local_fit(prob, x0, max_iter, ftol, say)
        iterations += its
        for rnd in range(scan_rounds):
            say(f"  local fit: {message} weighted rms {_wrms(prob.residuals(theta)):.5g}; scan {rnd + 1}")
            improved, theta2 = _scan(prob, theta, scan_width, scan_points, say)
            if not improved:
                break
            theta, message, its = _local_fit(prob, theta2, max_iter, ftol, say)
            iterations += its
        r = prob.residuals(theta)
        say(f"  converged: {message} weighted rms {_wrms(r):.5g}; final Jacobian (central differences)")
        J = prob.jacobian(theta, central=True)
        stats = statistics(prob, theta, J, r)
        und = undetermined(prob, stats)
        if not und or len(und) == len(active):
            for i, why in und.items():
                dropped[active[i]] = why
            break
        for i, why in und.items():
            dropped[active[i]] = why
            say(f"  {active[i]}: not determined ({why}); fixed at its base value and fitted again without it")
        start = {n: float(theta[k]) for k, n in enumerate(active) if k not in und}
        offsets_start = theta[prob.n_plant :].copy()
        active = [n for k, n in enumerate(active) if k not in und]
    assert stats is not None
    say("  standard errors: the cost along each parameter, against a rugged cost")
    se_eff, rugged = rugged_se(prob, theta, stats)
    stats["se_jacobian"] = stats["se"]
    stats["se"] = np.concatenate([se_eff, stats["se"][prob.n_plant :]])
    for k in range(prob.n_plant):
        if se_eff[k] > UNDETERMINED_REL_SE * prob.scale[k] and k in rugged:
            dropped[active[k]] = (
                f"the cost along it is too rugged: its standard error {_fmt(se_eff[k])} exceeds "
                f"{UNDETERMINED_REL_SE:.0%} of its scale {_fmt(prob.scale[k])}"
            )
    plist = []
    base_plant = base.plant()
    for n in names:
        b = float(getattr(base_plant, n))
        if n in active and n not in dropped:
            k = active.index(n)
            plist.append(
                ParamResult(n, b, float(theta[k]), float(stats["se"][k]), "determined", note=rugged.get(k, ""))
            )
        else:
            plist.append(ParamResult(n, b, None, None, "not determined", dropped.get(n, "")))
    offs = {}
    for i, rr in enumerate(recordings):
        a, b_ = prob.offset_slots[i]
        if a >= 0:
            offs[rr.name] = (float(theta[a]), float(stats["se"][a]), float(theta[b_]), float(stats["se"][b_]))
    theta_base = prob.x0.copy()
    theta_base[prob.n_plant :] = theta[prob.n_plant :]  # the base plant with the fitted offsets: a fair comparison
    rms = {}
    fit_rms = per_signal_rms(prob, theta)
    base_rms = per_signal_rms(prob, theta_base)
    for rr in recordings:
        rms[rr.name] = {"base": base_rms[rr.name], "fit": fit_rms[rr.name]}
    evals = sorted(prob.eval_s)
    return FitResult(
        names=list(names),
        labels=prob.labels,
        theta=theta,
        params=plist,
        offsets=offs,
        stats=stats,
        rms=rms,
        rms_sigma={"base": _wrms(prob.residuals(theta_base)), "fit": _wrms(prob.residuals(theta))},
        wall_s=time.perf_counter() - t_start,
        evals=prob.evals,
        eval_ms_median=1e3 * evals[len(evals) // 2] if evals else math.nan,
        iterations=iterations,
        message=message,
        problem=prob,
        dropped=dropped,
        theta_base=theta_base,
    )


def _wrms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(r * r))) if len(r) else math.nan
