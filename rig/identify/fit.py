"""The fit: ``scipy.optimize.least_squares`` within the fields' own bounds, with scans out of flat valleys."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from rig.identify.base import Base
from rig.identify.params import UNDETERMINED_REL_SE, Say, say_stderr
from rig.identify.problem import Problem
from rig.identify.recordings import Recording
from rig.identify.stats import ParamResult, fmt_value, rugged_se, statistics, undetermined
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
    rms_sigma: dict[str, float]  # "base"/"fit" -> weighted rms of all residuals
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
        costs = prob.costs(trials)
        k = int(np.argmin(costs))
        if costs[k] < best * (1 - 1e-4):
            say(
                f"  scan {prob.labels[j]}: {fmt_value(theta[j])} -> {fmt_value(grid[k])} lowers the weighted rms "
                f"{math.sqrt(best / len(r)):.5g} -> {math.sqrt(costs[k] / len(r)):.5g}"
            )
            theta = trials[k]
            best = costs[k]
            improved = True
    return improved, theta


@dataclass
class _Pass:
    """One pass of the fit over the parameters still active: the problem, the solution and its statistics."""

    prob: Problem
    theta: np.ndarray
    stats: dict[str, Any]
    message: str
    iterations: int


def fit(
    recordings: list[Recording],
    base: Base,
    names: list[str],
    fit_offsets: bool = True,
    threads: int = 1,
    max_iter: int = 50,
    say: Say = say_stderr,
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
    fitted again (three passes at most), so they cannot bias the others."""
    t_start = time.perf_counter()
    resim.warm_up()
    dropped: dict[str, str] = {}
    active = list(names)
    start = dict(start or {})
    iterations = 0
    for _pass in range(3):
        p = _fit_pass(recordings, base, active, fit_offsets, threads, start, offsets_start,
                      dict(max_iter=max_iter, ftol=ftol, say=say), (scan_rounds, scan_width, scan_points))  # fmt: skip
        iterations += p.iterations
        und = undetermined(p.prob, p.stats)
        for i, why in und.items():
            dropped[active[i]] = why
        if not und or len(und) == len(active):
            break
        for i, why in und.items():
            say(f"  {active[i]}: not determined ({why}); fixed at its base value and fitted again without it")
        start = {n: float(p.theta[k]) for k, n in enumerate(active) if k not in und}
        offsets_start = p.theta[p.prob.n_plant :].copy()
        active = [n for k, n in enumerate(active) if k not in und]
    say("  standard errors: the cost along each parameter, against a rugged cost")
    rugged = _widen_for_rugged_cost(p, active, dropped)
    return _result(recordings, base, names, active, dropped, rugged, p, iterations, time.perf_counter() - t_start)


def _fit_pass(
    recordings: list[Recording],
    base: Base,
    active: list[str],
    fit_offsets: bool,
    threads: int,
    start: dict[str, float],
    offsets_start: np.ndarray | None,
    local: dict[str, Any],
    scans: tuple[int, float, int],
) -> _Pass:
    """The local fit from the start values, the scans that restart it, and the statistics at the solution."""
    say = local["say"]
    prob = Problem(recordings, base, active, fit_offsets, threads)
    x0 = prob.x0.copy()
    for k, n in enumerate(active):
        if n in start:
            x0[k] = start[n]
    if offsets_start is not None:
        x0[prob.n_plant :] = offsets_start
    r0 = prob.residuals(x0)
    n_offsets = len(prob.labels) - prob.n_plant
    say(
        f"fitting {', '.join(active)}"
        + (f" and {n_offsets} sensor offsets" if n_offsets > 0 else "")
        + f" to {len(recordings)} recording(s), {prob.n_rows} residuals; start: weighted rms {_wrms(r0):.4g}"
    )
    theta, message, iterations = _local_fit(prob, x0, local["max_iter"], local["ftol"], say)
    rounds, width, points = scans
    for rnd in range(rounds):
        say(f"  local fit: {message} weighted rms {_wrms(prob.residuals(theta)):.5g}; scan {rnd + 1}")
        improved, theta2 = _scan(prob, theta, width, points, say)
        if not improved:
            break
        theta, message, its = _local_fit(prob, theta2, local["max_iter"], local["ftol"], say)
        iterations += its
    r = prob.residuals(theta)
    say(f"  converged: {message} weighted rms {_wrms(r):.5g}; final Jacobian (central differences)")
    J = prob.jacobian(theta, central=True)
    return _Pass(prob, theta, statistics(prob, theta, J, r), message, iterations)


def _widen_for_rugged_cost(p: _Pass, active: list[str], dropped: dict[str, str]) -> dict[int, str]:
    """Standard errors that cover a rugged cost (:func:`rugged_se`) into ``p.stats["se"]`` (the Jacobian's kept
    as ``se_jacobian``); a parameter whose widened error is too large is dropped. Returns the notes per index."""
    prob, stats = p.prob, p.stats
    se_eff, rugged = rugged_se(prob, p.theta, stats)
    stats["se_jacobian"] = stats["se"]
    stats["se"] = np.concatenate([se_eff, stats["se"][prob.n_plant :]])
    for k in range(prob.n_plant):
        if se_eff[k] > UNDETERMINED_REL_SE * prob.scale[k] and k in rugged:
            dropped[active[k]] = (
                f"the cost along it is too rugged: its standard error {fmt_value(se_eff[k])} exceeds "
                f"{UNDETERMINED_REL_SE:.0%} of its scale {fmt_value(prob.scale[k])}"
            )
    return rugged


def _result(
    recordings: list[Recording],
    base: Base,
    names: list[str],
    active: list[str],
    dropped: dict[str, str],
    rugged: dict[int, str],
    p: _Pass,
    iterations: int,
    wall_s: float,
) -> FitResult:
    prob, theta, stats = p.prob, p.theta, p.stats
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
    fit_rms = per_signal_rms(prob, theta)
    base_rms = per_signal_rms(prob, theta_base)
    rms = {rr.name: {"base": base_rms[rr.name], "fit": fit_rms[rr.name]} for rr in recordings}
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
        wall_s=wall_s,
        evals=prob.evals,
        eval_ms_median=1e3 * evals[len(evals) // 2] if evals else math.nan,
        iterations=iterations,
        message=p.message,
        problem=prob,
        dropped=dropped,
        theta_base=theta_base,
    )


def _wrms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(r * r))) if len(r) else math.nan
