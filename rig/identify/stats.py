"""Statistics of a fit: standard errors and correlations from the Jacobian at the solution, and the parameters
the data cannot determine, named with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.core.formats import fmt_number
from rig.identify.params import RCOND, UNDETERMINED_REL_SE
from rig.identify.problem import Problem


@dataclass
class ParamResult:
    name: str
    base: float
    value: float | None  # None: not determined (never reported as a number)
    se: float | None
    status: str  # "determined" | "not determined"
    reason: str = ""
    note: str = ""  # a caveat on a determined value (a rugged cost)


def statistics(prob: Problem, theta: np.ndarray, J: np.ndarray, r: np.ndarray) -> dict[str, Any]:
    """Standard errors, correlations, rank and condition of the scaled Jacobian at the solution."""
    n, p = J.shape
    Js = J * prob.scale
    U, S, Vt = np.linalg.svd(Js, full_matrices=False)
    smax = float(S[0]) if len(S) else 0.0
    rank = int(np.sum(S > RCOND * smax)) if smax > 0 else 0
    cond = float(S[0] / S[-1]) if len(S) and S[-1] > 0 else math.inf
    inv_s = np.where(S > RCOND * smax, 1.0 / np.where(S > 0, S, 1.0) ** 2, 0.0)
    Bs_inv = (Vt.T * inv_s) @ Vt  # pseudo-inverse of JsᵀJs
    dof = max(1, n - p)
    s2 = float(r @ r) / dof
    cov_naive = s2 * Bs_inv
    # cluster-robust (segments as clusters): residuals within a segment are correlated (initial-state error,
    # quantisation at rest), so the naive covariance would be optimistic
    G = np.zeros((prob.n_clusters, p))
    np.add.at(G, prob.clusters, Js * r[:, None])
    g = prob.n_clusters
    meat = (G.T @ G) * (g / max(1, g - 1)) * (n / dof)
    cov_robust = Bs_inv @ meat @ Bs_inv
    var_s = np.maximum(np.diag(cov_naive), np.diag(cov_robust))
    cov_s = cov_robust if np.sum(np.diag(cov_robust)) >= np.sum(np.diag(cov_naive)) else cov_naive
    se = np.sqrt(np.maximum(var_s, 0.0)) * prob.scale
    d = np.sqrt(np.maximum(np.diag(cov_s), 1e-300))
    corr = cov_s / np.outer(d, d)
    col_norm = np.linalg.norm(Js, axis=0)
    null_dirs = [Vt[i] for i in range(len(S)) if S[i] <= RCOND * smax]
    return {
        "singular_values": S.tolist(),
        "rank": rank,
        "condition": cond,
        "se": se,
        "se_naive": np.sqrt(np.maximum(np.diag(cov_naive), 0.0)) * prob.scale,
        "se_robust": np.sqrt(np.maximum(np.diag(cov_robust), 0.0)) * prob.scale,
        "corr": corr,
        "col_norm": col_norm,
        "null_dirs": null_dirs,
        "s2": s2,
        "dof": dof,
    }


def rugged_se(prob: Problem, theta: np.ndarray, stats: dict[str, Any]) -> tuple[np.ndarray, dict[int, str]]:
    """Standard errors that also cover a rugged cost: each plant parameter's cost profile (others fixed) over a
    window of max(5 standard errors, 2 % of its scale), fitted by a quadratic.

    Static friction is the usual case: break-away is a threshold on a force that wiggles with the valve command,
    so the cost has steps a few newtons apart and the minimum found sits in one of many narrow dips, which the local
    Jacobian describes as a precise estimate. With ``a`` the curvature of the fitted quadratic and ``σc`` the rms
    scatter of the cost about it, a dip anywhere the smoothed cost is within ``σc`` of its minimum could have been
    found instead: the width ``sqrt(σc/a)`` is added (in quadrature) to the Jacobian's standard error when it is
    the larger. Returns the standard errors and, per widened parameter, a note."""
    se = np.array(stats["se"], dtype=np.float64)
    r0 = prob.residuals(theta)
    c0 = float(r0 @ r0)
    notes: dict[int, str] = {}
    fractions = np.concatenate([-np.arange(6, 0, -1), np.arange(1, 7)]) / 6.0
    for j in range(prob.n_plant):
        w = max(5 * se[j], 0.02 * prob.scale[j])
        pts = []
        for f in fractions:
            t = theta.copy()
            t[j] = min(max(theta[j] + f * w, prob.lb[j]), prob.ub[j])
            pts.append(t)
        costs = prob.costs(pts)
        d = np.array([t[j] - theta[j] for t in pts] + [0.0])
        c = np.array(costs + [c0])
        A = np.column_stack([np.ones_like(d), d, d * d])
        coef, *_ = np.linalg.lstsq(A, c, rcond=None)
        a = float(coef[2])
        scatter = float(np.sqrt(np.mean((c - A @ coef) ** 2)))
        width = math.sqrt(scatter / a) if a > 0 else w
        if width > se[j]:
            notes[j] = (
                f"the cost along it is rugged (rms scatter {scatter:.3g} about a quadratic over ±{fmt_value(w)}): its "
                f"standard error includes the width {fmt_value(width)} of the region the fit could have stopped in "
                f"(the Jacobian alone gives {fmt_value(se[j])})"
            )
            se[j] = math.hypot(se[j], width)
    return se, notes


def undetermined(prob: Problem, stats: dict[str, Any]) -> dict[int, str]:
    """Plant parameters (by index) the data cannot determine, with the reason."""
    out: dict[int, str] = {}
    norms = stats["col_norm"]
    top = float(np.max(norms)) if len(norms) else 0.0
    for i in range(prob.n_plant):
        if norms[i] <= 1e-12 * max(top, 1e-300):
            out[i] = "the residuals do not depend on it (its Jacobian column is zero)"
    for v in stats["null_dirs"]:
        for k in np.flatnonzero(np.abs(v) > 0.3):
            if k < prob.n_plant and k not in out:
                partners = [prob.labels[j] for j in np.flatnonzero(np.abs(v) > 0.3) if j != k]
                out[int(k)] = f"rank-deficient Jacobian (rank {stats['rank']} of {len(prob.labels)})" + (
                    f": only a combination with {', '.join(partners)} is seen" if partners else ""
                )
    for i in range(prob.n_plant):
        if i in out:
            continue
        se = float(stats["se"][i])
        if se > UNDETERMINED_REL_SE * prob.scale[i]:
            corr = stats["corr"][i].copy()
            corr[i] = 0
            j = int(np.argmax(np.abs(corr)))
            partner = f"; correlation {corr[j]:+.3f} with {prob.labels[j]}" if abs(corr[j]) > 0.9 else ""
            out[i] = (
                f"standard error {fmt_value(se)} exceeds {UNDETERMINED_REL_SE:.0%} of its scale "
                f"{fmt_value(prob.scale[i])}{partner}"
            )
    return out


def fmt_value(v: float) -> str:
    """A parameter's value or standard error in a message: 4 significant digits."""
    return fmt_number(float(v), significant=4)
