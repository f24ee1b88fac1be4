"""Reference trajectories with analytic derivatives up to the third, evaluated before the loop starts.

docs/experiments.md
"""

from __future__ import annotations

import functools
import math

import numpy as np

from rig.contract import REF_COLUMNS
from rig.controllers.base import Trajectory

__all__ = ["REF_COLUMNS", "disturbance_x_m", "evaluate", "period_s", "trajectory"]
from rig.profile import SinusoidRef, SmoothedStepRef


def evaluate(ref: SinusoidRef | SmoothedStepRef, t_s: np.ndarray) -> np.ndarray:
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
    raise TypeError(f"unknown reference {type(ref).__name__}")


def period_s(ref: SinusoidRef | SmoothedStepRef) -> float:
    """The reference's period (s)."""
    return 1.0 / ref.frequency_hz if isinstance(ref, SinusoidRef) else ref.period_s


def trajectory(ref: SinusoidRef | SmoothedStepRef, duration_s: float) -> Trajectory:
    """The reference as the plain :class:`~rig.controllers.base.Trajectory` a controller is built with."""
    return Trajectory(
        kind=ref.kind, period_s=period_s(ref), duration_s=float(duration_s), sample=functools.partial(evaluate, ref)
    )


def disturbance_x_m(disturbances, t_s: np.ndarray) -> np.ndarray:
    """Sum of the position-sensor disturbances of the profile at each time of ``t_s`` (m)."""
    t = np.asarray(t_s, dtype=np.float64)
    d = np.zeros_like(t)
    for dist in disturbances:
        m = (t >= dist.start_s) & (t < dist.end_s)
        if dist.kind == "sensor_step":
            d[m] += dist.magnitude_m
        else:
            d[m] += dist.amplitude_m * np.sin(2 * math.pi * dist.frequency_hz * (t[m] - dist.start_s) + dist.phase_rad)
    return d
