"""The mathematics of the excitation and point-to-point references (docs/experiments.md#excitation-references).

Pure functions of numpy arrays: each returns the (N, 4) array ``[x_m, v_mps, a_mps2, j_mps3]`` at the times ``t_s``
with the derivatives in closed form (never by differencing). :mod:`rig.profile` validates the parameters and
builds the plans; :mod:`rig.profile.reference` dispatches on the profile's kind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: evaluate references in chunks of this many samples (a day-long run at 1 kHz must not need gigabytes)
CHUNK = 200_000


def _chunked(fn, t_s: np.ndarray) -> np.ndarray:
    t = np.asarray(t_s, dtype=np.float64)
    if t.shape[0] <= CHUNK:
        return fn(t)
    return np.concatenate([fn(t[i : i + CHUNK]) for i in range(0, t.shape[0], CHUNK)])


def sine_of_phase(
    phi: np.ndarray, d1: np.ndarray, d2: np.ndarray, d3: np.ndarray, amplitude_m: float, offset_m: float
) -> np.ndarray:
    """``offset + A·sin(φ(t))`` and its first three time derivatives from φ and φ', φ'', φ''' (chain rule)."""
    s, c = np.sin(phi), np.cos(phi)
    a = amplitude_m
    out = np.empty((phi.shape[0], 4))
    out[:, 0] = offset_m + a * s
    out[:, 1] = a * c * d1
    out[:, 2] = a * (c * d2 - s * d1 * d1)
    out[:, 3] = a * (c * d3 - 3.0 * s * d1 * d2 - c * d1**3)
    return out


def chirp(
    t_s: np.ndarray,
    amplitude_m: float,
    f0_hz: float,
    f1_hz: float,
    sweep_s: float,
    log: bool,
    phase_rad: float,
    offset_m: float,
) -> np.ndarray:
    """A sine sweep from ``f0_hz`` to ``f1_hz`` over ``sweep_s``, linear or logarithmic in frequency; after
    ``sweep_s`` it goes on at ``f1_hz`` (the phase stays continuous).

    Linear: f(t) = f0 + (f1 − f0)·t/T, φ = 2π(f0·t + (f1 − f0)·t²/2T). Logarithmic: f(t) = f0·k^t with
    k = (f1/f0)^(1/T), φ = 2π·f0·(k^t − 1)/ln k. φ(t) + phase_rad is the sine's argument.
    """

    def fn(t: np.ndarray) -> np.ndarray:
        T = sweep_s
        tt = np.minimum(t, T)
        after = t > T
        rest = np.where(after, t - T, 0.0)
        if log and f1_hz != f0_hz:
            lk = math.log(f1_hz / f0_hz) / T
            e = np.exp(lk * tt)
            phi = 2 * math.pi * f0_hz * (e - 1.0) / lk
            d1 = 2 * math.pi * f0_hz * e
            d2 = np.where(after, 0.0, d1 * lk)
            d3 = np.where(after, 0.0, d1 * lk * lk)
        else:
            c = (f1_hz - f0_hz) / T
            phi = 2 * math.pi * (f0_hz * tt + 0.5 * c * tt * tt)
            d1 = 2 * math.pi * (f0_hz + c * tt)
            d2 = np.where(after, 0.0, 2 * math.pi * c)
            d3 = np.zeros_like(t)
        phi = phi + 2 * math.pi * f1_hz * rest  # continues at f1 after the sweep
        return sine_of_phase(phi + phase_rad, d1, d2, d3, amplitude_m, offset_m)

    return _chunked(fn, t_s)


def smoothstep(tau: np.ndarray) -> np.ndarray:
    """The septic smooth step s(τ) (0 before 0, 1 after 1) and its first three derivatives in τ: shape (N, 4)."""
    u = np.clip(tau, 0.0, 1.0)
    inside = (tau > 0.0) & (tau < 1.0)
    out = np.empty((u.shape[0], 4))
    out[:, 0] = 35 * u**4 - 84 * u**5 + 70 * u**6 - 20 * u**7
    out[:, 1] = np.where(inside, 140 * u**3 * (1 - u) ** 3, 0.0)
    out[:, 2] = np.where(inside, 420 * u**2 * (1 - u) ** 2 * (1 - 2 * u), 0.0)
    out[:, 3] = np.where(inside, 840 * u * (1 - u) * (1 - 5 * u + 5 * u * u), 0.0)
    return out


def schroeder_phases(amplitudes: np.ndarray) -> np.ndarray:
    """Schroeder's low-crest-factor phases for components ordered by frequency: φ_k = −2π Σ_{j<k} (k − j)·p_j
    with p_j = A_j² / Σ A² (Schroeder 1970; for equal amplitudes φ_k = −π·k(k − 1)/N)."""
    a = np.asarray(amplitudes, dtype=np.float64)
    p = a * a / np.sum(a * a)
    n = len(a)
    phases = np.zeros(n)
    for k in range(n):
        phases[k] = -2 * math.pi * sum((k - j) * p[j] for j in range(k))
    return phases


def multisine(
    t_s: np.ndarray,
    freqs_hz: np.ndarray,
    amps_m: np.ndarray,
    phases_rad: np.ndarray,
    offset_m: float,
    fade_in_s: float,
) -> np.ndarray:
    """``offset + w(t)·Σ A_k sin(2π f_k t + φ_k)``; ``w`` rises from 0 to 1 over ``fade_in_s`` by the septic smooth
    step (so a faded multisine starts at rest at the offset), derivatives by Leibniz's rule."""
    f = np.asarray(freqs_hz, dtype=np.float64)
    a = np.asarray(amps_m, dtype=np.float64)
    ph = np.asarray(phases_rad, dtype=np.float64)
    w = 2 * math.pi * f

    def fn(t: np.ndarray) -> np.ndarray:
        arg = np.outer(t, w) + ph
        s, c = np.sin(arg), np.cos(arg)
        y = np.empty((t.shape[0], 4))
        y[:, 0] = s @ a
        y[:, 1] = c @ (a * w)
        y[:, 2] = -(s @ (a * w**2))
        y[:, 3] = -(c @ (a * w**3))
        if fade_in_s > 0:
            g = smoothstep(t / fade_in_s)
            g[:, 1] /= fade_in_s
            g[:, 2] /= fade_in_s**2
            g[:, 3] /= fade_in_s**3
            z = np.empty_like(y)
            z[:, 0] = g[:, 0] * y[:, 0]
            z[:, 1] = g[:, 1] * y[:, 0] + g[:, 0] * y[:, 1]
            z[:, 2] = g[:, 2] * y[:, 0] + 2 * g[:, 1] * y[:, 1] + g[:, 0] * y[:, 2]
            z[:, 3] = g[:, 3] * y[:, 0] + 3 * g[:, 2] * y[:, 1] + 3 * g[:, 1] * y[:, 2] + g[:, 0] * y[:, 3]
            y = z
        y[:, 0] += offset_m
        return y

    return _chunked(fn, t_s)


def common_period_s(freqs_hz, max_period_s: float) -> float | None:
    """The period of a sum of sines of these frequencies when they are whole multiples of a common base frequency
    (to 1 µHz) and that period is at most ``max_period_s``; else None."""
    from fractions import Fraction

    fr = [Fraction(float(f)).limit_denominator(1_000_000) for f in freqs_hz]
    if any(abs(float(q) - float(f)) > 1e-9 * max(1.0, float(f)) for q, f in zip(fr, freqs_hz, strict=True)):
        return None
    num = 0
    den = 1
    for q in fr:  # gcd of fractions: gcd of numerators over lcm of denominators
        den = den * q.denominator // math.gcd(den, q.denominator)
    for q in fr:
        num = math.gcd(num, q.numerator * (den // q.denominator))
    base_hz = num / den
    if base_hz <= 0:
        return None
    period = 1.0 / base_hz
    return period if period <= max_period_s * (1 + 1e-12) else None


# ---------------------------------------------------------------------------------------------------------------
# jerk-limited point-to-point moves


def _accel_phase(v_peak: float, a_max: float, j_max: float) -> tuple[float, float, float]:
    """Jerk time, constant-acceleration time and peak acceleration of a 0 → ``v_peak`` phase."""
    if v_peak * j_max >= a_max * a_max:
        return a_max / j_max, v_peak / a_max - a_max / j_max, a_max
    ap = math.sqrt(v_peak * j_max)
    return ap / j_max, 0.0, ap


def move_duration(distance_m: float, v_max: float, a_max: float, j_max: float) -> tuple[float, float, float, float]:
    """The seven-segment (S-curve) move over ``distance_m`` >= 0: (jerk time, constant-acceleration time, cruise
    time, peak velocity). The peak velocity is lowered (bisection) when the move is too short to reach ``v_max``."""
    if distance_m <= 0.0:
        return 0.0, 0.0, 0.0, 0.0

    def dist(vp: float) -> float:
        tj, tc, _ = _accel_phase(vp, a_max, j_max)
        return vp * (2 * tj + tc)  # accelerate and decelerate, no cruise

    if dist(v_max) <= distance_m:
        tj, tc, _ = _accel_phase(v_max, a_max, j_max)
        return tj, tc, (distance_m - dist(v_max)) / v_max, v_max
    lo, hi = 0.0, v_max
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if dist(mid) < distance_m:
            lo = mid
        else:
            hi = mid
    vp = 0.5 * (lo + hi)
    tj, tc, _ = _accel_phase(vp, a_max, j_max)
    return tj, tc, 0.0, vp


@dataclass(frozen=True)
class JerkPlan:
    """Piecewise-constant jerk: segment i starts at ``t0[i]`` in state ``x0, v0, a0`` with jerk ``j[i]``; after the
    last segment's start the state follows its polynomial (the last segment is a dwell: jerk 0, at rest). With
    ``period_s`` set the plan repeats."""

    t0: np.ndarray
    x0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    j: np.ndarray
    period_s: float | None
    breakpoints_s: np.ndarray  # every time the jerk switches (within one cycle)


def jerk_plan(
    positions_m: list[float], dwell_s: list[float], v_max: float, a_max: float, j_max: float, repeat: bool
) -> JerkPlan:
    """Dwell at each position in turn, moving between them by S-curves; ``repeat`` moves back to the first and
    cycles. Each move ends exactly at its target, at rest."""
    t0: list[float] = []
    x0: list[float] = []
    v0: list[float] = []
    a0: list[float] = []
    jj: list[float] = []

    def knot(t_s: float, x_m: float, v_mps: float, a_mps2: float, j_mps3: float) -> None:
        """A segment starting at ``t_s`` from this state, under jerk ``j_mps3``."""
        t0.append(t_s)
        x0.append(x_m)
        v0.append(v_mps)
        a0.append(a_mps2)
        jj.append(j_mps3)

    t = 0.0
    x = float(positions_m[0])
    targets = list(positions_m[1:]) + ([positions_m[0]] if repeat else [])
    dwells = list(dwell_s[1:]) + ([dwell_s[0]] if repeat else [])
    # the dwell at the first position
    if dwell_s[0] > 0:
        knot(t, x, 0.0, 0.0, 0.0)
        t += dwell_s[0]
    for target, dwell in zip(targets, dwells, strict=True):
        d = float(target) - x
        sgn = 1.0 if d >= 0 else -1.0
        tj, tc, tv, _ = move_duration(abs(d), v_max, a_max, j_max)
        seq: tuple[tuple[float, float], ...]  # (jerk, duration) of each of the seven segments
        seq = ((sgn * j_max, tj), (0.0, tc), (-sgn * j_max, tj), (0.0, tv), (-sgn * j_max, tj), (0.0, tc))
        seq += ((sgn * j_max, tj),)
        xs, vs, acc = x, 0.0, 0.0
        for jerk, dur in seq:
            if dur <= 0.0:
                continue
            knot(t, xs, vs, acc, jerk)
            xs = xs + vs * dur + acc * dur * dur / 2 + jerk * dur**3 / 6
            vs = vs + acc * dur + jerk * dur * dur / 2
            acc = acc + jerk * dur
            t += dur
        x = float(target)  # exactly at the target, at rest (the integration above ends within rounding of it)
        if dwell > 0 or not repeat:
            knot(t, x, 0.0, 0.0, 0.0)
            t += dwell
    if not t0:  # a single position with no dwell: hold it
        knot(0.0, x, 0.0, 0.0, 0.0)
    period = t if repeat and t > 0 else None
    return JerkPlan(
        t0=np.array(t0),
        x0=np.array(x0),
        v0=np.array(v0),
        a0=np.array(a0),
        j=np.array(jj),
        period_s=period,
        breakpoints_s=np.array(t0[1:] + ([t] if repeat else [])),
    )


def eval_jerk_plan(plan: JerkPlan, t_s: np.ndarray) -> np.ndarray:
    """The plan's position and its three derivatives at ``t_s`` (exact polynomial pieces)."""
    t = np.asarray(t_s, dtype=np.float64)
    if plan.period_s:
        t = np.mod(t, plan.period_s)
    i = np.clip(np.searchsorted(plan.t0, t, side="right") - 1, 0, len(plan.t0) - 1)
    dt = t - plan.t0[i]
    j, a0, v0, x0 = plan.j[i], plan.a0[i], plan.v0[i], plan.x0[i]
    out = np.empty((t.shape[0], 4))
    out[:, 0] = x0 + v0 * dt + a0 * dt * dt / 2 + j * dt**3 / 6
    out[:, 1] = v0 + a0 * dt + j * dt * dt / 2
    out[:, 2] = a0 + j * dt
    out[:, 3] = j
    return out


# ---------------------------------------------------------------------------------------------------------------
# tables

TABLE_SPLINE_DEGREE = 5  # quintic: position, velocity, acceleration and jerk all continuous


@dataclass(frozen=True)
class TableSpline:
    """A quintic interpolating spline through (t, x) samples and its first three derivatives."""

    t_first_s: float
    t_last_s: float
    pieces: tuple  # scipy BSpline of x and of its 1st, 2nd, 3rd derivative


def table_spline(t_s: np.ndarray, x_m: np.ndarray) -> TableSpline:
    """Interpolate the samples (``t_s`` strictly increasing, at least 6 of them) by a quintic spline."""
    from scipy.interpolate import make_interp_spline

    spl = make_interp_spline(np.asarray(t_s, dtype=np.float64), np.asarray(x_m, dtype=np.float64), k=5)
    return TableSpline(float(t_s[0]), float(t_s[-1]), (spl, spl.derivative(1), spl.derivative(2), spl.derivative(3)))


def eval_table(ts: TableSpline, t_s: np.ndarray, offset_m: float = 0.0) -> np.ndarray:
    """The spline and its derivatives at ``t_s`` (clipped to the table's time range: the ends hold)."""

    def fn(t: np.ndarray) -> np.ndarray:
        tc = np.clip(t, ts.t_first_s, ts.t_last_s)
        out = np.empty((t.shape[0], 4))
        for i, piece in enumerate(ts.pieces):
            out[:, i] = piece(tc)
        outside = (t < ts.t_first_s) | (t > ts.t_last_s)
        out[outside, 1:] = 0.0
        out[:, 0] += offset_m
        return out

    return _chunked(fn, t_s)
