"""Reference trajectories with analytic derivatives up to the third, and the profile's disturbances as per-tick
arrays, evaluated before the loop starts.

docs/experiments.md. The sinusoid and the smoothed step are computed here; the excitation and point-to-point kinds
(chirp, multisine, trapezoid, table) by :mod:`rig.profile.trajectories` through their profile models.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from rig.controllers.base import Trajectory
from rig.core.contract import REF_COLUMNS

__all__ = ["REF_COLUMNS", "amplitude_m", "disturbance_x_m", "evaluate", "load_force", "period_s", "trajectory"]
from rig.profile.models import (
    ChirpRef,
    ForceSine,
    ForceStep,
    MultisineRef,
    SinusoidRef,
    SmoothedStepRef,
    Spring,
    TableRef,
    TrapezoidRef,
)

AnyRef = SinusoidRef | SmoothedStepRef | ChirpRef | MultisineRef | TrapezoidRef | TableRef


def evaluate(ref: AnyRef, t_s: np.ndarray) -> np.ndarray:
    """Reference position, velocity, acceleration and jerk at each time of ``t_s``: an (N, 4) array in SI."""
    t = np.asarray(t_s, dtype=np.float64)
    out = np.empty((t.shape[0], 4))
    if isinstance(ref, SinusoidRef):
        w = 2.0 * math.pi * ref.frequency_hz
        ph = w * t + ref.phase_rad
        s, c = np.sin(ph), np.cos(ph)
        a = ref.amplitude_m
        out[:, 0] = ref.offset_m + a * s
        out[:, 1] = a * w * c
        out[:, 2] = -a * w * w * s
        out[:, 3] = -a * w**3 * c
        return out
    if isinstance(ref, SmoothedStepRef):
        a, tt = ref.amplitude_m, ref.transition_s
        tp = np.mod(t, ref.period_s)
        x = np.where((tp >= ref.rise_start_s + tt) & (tp < ref.fall_start_s), a, -a).astype(np.float64)
        v = np.zeros_like(t)
        acc = np.zeros_like(t)
        jerk = np.zeros_like(t)
        for start, sign in ((ref.rise_start_s, 1.0), (ref.fall_start_s, -1.0)):
            m = (tp >= start) & (tp < start + tt)
            tau = (tp[m] - start) / tt
            s = 35 * tau**4 - 84 * tau**5 + 70 * tau**6 - 20 * tau**7
            s1 = 140 * tau**3 * (1 - tau) ** 3
            s2 = 420 * tau**2 * (1 - tau) ** 2 * (1 - 2 * tau)
            s3 = 840 * tau * (1 - tau) * (1 - 5 * tau + 5 * tau**2)
            x[m] = -sign * a + sign * 2 * a * s
            v[m] = sign * 2 * a * s1 / tt
            acc[m] = sign * 2 * a * s2 / tt**2
            jerk[m] = sign * 2 * a * s3 / tt**3
        out[:, 0] = ref.offset_m + x
        out[:, 1] = v
        out[:, 2] = acc
        out[:, 3] = jerk
        return out
    if isinstance(ref, (ChirpRef, MultisineRef, TrapezoidRef, TableRef)):
        return ref.sample(t)
    raise TypeError(f"unknown reference {type(ref).__name__}")


def period_s(ref: AnyRef, duration_s: float | None = None) -> float | None:
    """The reference's period (s), or None for an aperiodic one (a chirp, a table, a single pass of moves, a
    multisine whose components share no period within ``duration_s`` or that fades in)."""
    if isinstance(ref, SinusoidRef):
        return 1.0 / ref.frequency_hz
    if isinstance(ref, SmoothedStepRef):
        return ref.period_s
    if isinstance(ref, MultisineRef):
        return ref.period_s(math.inf if duration_s is None else duration_s)
    if isinstance(ref, TrapezoidRef):
        return ref.plan.period_s
    return None


def amplitude_m(ref: AnyRef, x_m: np.ndarray | None = None) -> float:
    """The amplitude s1r_pct is relative to: the sinusoid's, step's or chirp's own, else half the range of the
    reference positions ``x_m`` over the run."""
    if isinstance(ref, (SinusoidRef, SmoothedStepRef, ChirpRef)):
        return ref.amplitude_m
    if x_m is None or len(x_m) == 0:
        raise ValueError("amplitude_m: this reference kind needs its sampled positions")
    return float(np.max(x_m) - np.min(x_m)) / 2.0


def trajectory(ref: AnyRef, duration_s: float) -> Trajectory:
    """The reference as the plain :class:`~rig.controllers.base.Trajectory` a controller is built with."""
    return Trajectory(
        kind=ref.kind,
        period_s=period_s(ref, duration_s),
        duration_s=float(duration_s),
        sample=functools.partial(evaluate, ref),
    )


def disturbance_x_m(disturbances, t_s: np.ndarray) -> np.ndarray:
    """Sum of the position-sensor disturbances of the profile at each time of ``t_s`` (m)."""
    t = np.asarray(t_s, dtype=np.float64)
    d = np.zeros_like(t)
    for dist in disturbances:
        if dist.kind not in ("sensor_step", "sensor_sine"):
            continue
        m = (t >= dist.start_s) & (t < dist.end_s)
        if dist.kind == "sensor_step":
            d[m] += dist.magnitude_m
        else:
            d[m] += dist.amplitude_m * np.sin(2 * math.pi * dist.frequency_hz * (t[m] - dist.start_s) + dist.phase_rad)
    return d


def load_force(disturbances, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The profile's load on the piston at each time of ``t_s`` as ``(force_n, stiffness_n_m)``: the load is
    ``force_n − stiffness_n_m·x`` (N, positive towards +x). None when the profile has no load disturbance."""
    loads = [d for d in disturbances if isinstance(d, (ForceStep, ForceSine, Spring))]
    if not loads:
        return None
    t = np.asarray(t_s, dtype=np.float64)
    f = np.zeros_like(t)
    k = np.zeros_like(t)
    for d in loads:
        end = math.inf if d.end_s is None else d.end_s
        m = (t >= d.start_s) & (t < end)
        if isinstance(d, ForceStep):
            f[m] += d.force_n
        elif isinstance(d, ForceSine):
            f[m] += d.offset_n + d.amplitude_n * np.sin(2 * math.pi * d.frequency_hz * (t[m] - d.start_s) + d.phase_rad)
        else:  # spring: −preload − k·(x − x_ref) = (−preload + k·x_ref) − k·x
            f[m] += -d.preload_n + d.stiffness_n_m * d.x_ref_m
            k[m] += d.stiffness_n_m
    return f, k
