"""Tracking metrics of the paper and the rig's own, computed from the recorded signals after a run.

docs/experiments.md#metrics
"""

from __future__ import annotations

import math

import numpy as np

#: the paper's tracking metrics of one error signal (:func:`tracking_metrics`)
ERROR_METRICS = ("s1rms_mm", "s1m_mm", "s1r_pct", "convergence_s")
#: the record's tracking metrics (``record["metrics"]``), in the order a reader looks for them; all lower-is-better.
#: ``true_*`` exist only where the backend knows the true position (sim).
TRACKING_METRICS = ERROR_METRICS + tuple(f"true_{m}" for m in ERROR_METRICS)
#: names a profile's ``criteria`` may limit
METRIC_NAMES = TRACKING_METRICS + ("du_rms_v", "missed_ticks", "late_p99_us", "work_p99_us")

ROLLING_WINDOW_S = 2.0
CONVERGENCE_BAND = 1.2


def tracking_metrics(
    t_s: np.ndarray,
    err_m: np.ndarray,
    window_s: float,
    amplitude_m: float,
    duration_s: float,
    prefix: str = "",
    rolling_s: float = ROLLING_WINDOW_S,
    ran_to_end: bool = False,
) -> dict[str, float | None]:
    """s1rms, s1m, s1r over the last ``window_s`` and the convergence time, for one error signal.

    ``s1r_pct`` = s1rms / amplitude × 100. ``convergence_s`` is the time after which the rolling ``rolling_s``
    RMS of the error stays within 1.2× the window's RMS. Values are None when the run stopped before the end of
    its window, and when they are not finite. ``ran_to_end``: the loop reached its last tick even if the last
    samples are missing (a real-time run that missed its last ticks is judged on the rows it has, as one that
    missed ticks mid-window); otherwise the last sample must be at the end. The keys are :data:`ERROR_METRICS`
    with ``prefix``.
    """
    out: dict[str, float | None] = {f"{prefix}{k}": None for k in ERROR_METRICS}
    if len(t_s) == 0:
        return out
    sel = in_window(t_s, duration_s, window_s)
    if not np.any(sel) or (not ran_to_end and t_s[-1] < duration_s - 2e-3 - 1e-9):
        return out  # the run did not reach the window's end: no honest figure
    e_mm = err_m[sel] * 1e3
    rms = float(math.sqrt(float(np.mean(e_mm * e_mm))))
    out[f"{prefix}s1rms_mm"] = rms
    out[f"{prefix}s1m_mm"] = float(np.max(np.abs(e_mm)))
    # a reference that holds one position has no amplitude to be relative to
    out[f"{prefix}s1r_pct"] = rms / (amplitude_m * 1e3) * 100.0 if amplitude_m > 0 else None
    out[f"{prefix}convergence_s"] = convergence_time(t_s, err_m * 1e3, rms, rolling_s)
    # a figure that overflowed (s1r against an amplitude of 1e-320 m) has no honest value: null, never "inf"
    return {k: finite_or_none(v) for k, v in out.items()}


def in_window(t_s: np.ndarray, duration_s: float, window_s: float) -> np.ndarray:
    """Mask of the samples in the metric window (duration − window, duration]: the last window_s/T samples."""
    return t_s > duration_s - window_s + 1e-6  # 1 µs guards the open end against rounding of k·T


def convergence_time(
    t_s: np.ndarray, e_mm: np.ndarray, final_rms_mm: float, rolling_s: float = ROLLING_WINDOW_S
) -> float | None:
    """First time after which the trailing ``rolling_s`` RMS of ``e_mm`` stays <= 1.2 × ``final_rms_mm`` (s); None
    when that leaves less than one rolling window of the run after it (the run ended before it showed convergence)."""
    if len(t_s) < 2:
        return None
    dt = float(np.median(np.diff(t_s)))
    n = max(1, int(round(rolling_s / dt)))
    if len(e_mm) < n:
        return None
    c = np.concatenate(([0.0], np.cumsum(e_mm.astype(np.float64) ** 2)))
    rolling = np.sqrt((c[n:] - c[:-n]) / n)  # rolling[i] covers samples i .. i+n-1
    above = np.nonzero(rolling > CONVERGENCE_BAND * final_rms_mm)[0]
    first = 0 if len(above) == 0 else above[-1] + 1
    at = first + n - 1
    # a claim needs one rolling window inside the band after it: without that (the band first held in the run's last
    # rolling window, or never, or the first full window ends the run) the run ended before it showed convergence.
    # This was "converged after <the run's duration>" for runs that never did.
    if at + n > len(t_s) - 1:
        return None
    return float(t_s[at])


def percentile_us(values_ns: np.ndarray, q: float) -> float | None:
    """Percentile ``q`` (0–100) of a nanosecond array, in microseconds; None for an empty array."""
    if len(values_ns) == 0:
        return None
    return float(np.percentile(values_ns, q)) / 1e3


def finite_or_none(v: object) -> float | None:
    """``v`` as a float if it is a finite JSON number (not a bool), else None: metrics read back from records."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    f = float(v)
    return f if math.isfinite(f) else None
