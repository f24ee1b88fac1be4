"""``rig jog``: move the piston under guard — to a position, or by a bounded valve pulse.

``--to-m X``: the position now is read (valve centred and disabled), then a run of its own — record, interlocks,
safe stop, real time on a real plant — follows a slow jerk-limited trajectory from there to X under the baseline
controller and dwells there; it passes when the piston holds X within the tolerance over the dwell. The profile is
built here and validated like any other (a target beyond the stroke is refused before anything moves).

``--pulse-v DV``: the valve at 5 V + DV (|DV| ≤ :data:`PULSE_MAX_V`) for ``--pulse-ms`` (≤ :data:`PULSE_MAX_MS`),
between two holds at the centre, every reading within the interlocks; prints how far the piston went.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rig.core.contract import SAFE_COMMAND_V
from rig.core.errors import InputError
from rig.profile.load import Profile, profile_from_data
from rig.profile.models import POSITION_LIMIT_M, SafetySection
from rig.run.rest import HOME_A_MAX_MPS2, HOME_J_MAX_MPS3, Pace, Ticks, interlocks_of, move_plan
from rig.tools.station.session import PERIOD_S, Bench, opened

#: the largest pulse away from the centre (V) and the longest (ms)
PULSE_MAX_V = 1.0
PULSE_MAX_MS = 200.0
#: the holds at the centre before and after a pulse (s)
PULSE_HOLD_S = 0.2
PULSE_AFTER_S = 0.5
#: a jog's dwell at its target, over which it is judged (s), and the default tolerance there (m)
JOG_DWELL_S = 0.5
JOG_TOLERANCE_M = 1e-3
#: the most a jog may be asked to go at (m/s)
JOG_MAX_SPEED_MPS = 0.1


def position_now(bench: Bench, samples: int = 20) -> float:
    """Where the piston is (m): the mean of ``samples`` readings with the valve centred and disabled."""
    pace = Pace(PERIOD_S, realtime=bench.plan.real_plant)
    xs = []
    with opened(bench, samples + 8) as b:
        for k in range(samples):
            pace.wait(k)
            xs.append(float(b.read(k)[0]))
            b.hold_disabled()
    return float(np.mean(xs))


def jog_profile(from_m: float, to_m: float, speed_mps: float, tolerance_m: float, source: str = "rig jog") -> Profile:
    """The jog as a profile: from ``from_m`` to ``to_m`` (m) at up to ``speed_mps`` under the baseline controller,
    then :data:`JOG_DWELL_S` at the target, judged by s1m over the dwell. Raises InputError for a target beyond
    ±:data:`~rig.profile.models.POSITION_LIMIT_M` or the stroke, or a speed out of range."""
    if not (math.isfinite(speed_mps) and 0 < speed_mps <= JOG_MAX_SPEED_MPS):
        raise InputError(f"--speed-mps: must be > 0 and at most {JOG_MAX_SPEED_MPS:g} m/s, got {speed_mps}")
    if not math.isfinite(to_m):
        raise InputError(f"--to-m: expected a position in m, got {to_m}")
    if not -POSITION_LIMIT_M <= to_m <= POSITION_LIMIT_M:  # the reference's own bound (the stroke's is checked later)
        raise InputError(f"--to-m: must be within ±{POSITION_LIMIT_M:g} m (and the plant's stroke), got {to_m:g} m")
    _, move_s = move_plan(from_m, to_m, speed_mps, dwell_s=JOG_DWELL_S)
    lead_s = 0.2
    duration_s = math.ceil((lead_s + move_s) / PERIOD_S) * PERIOD_S
    data = {
        "schema_version": 1,
        "name": "jog",
        "description": f"rig jog from {from_m * 1e3:.3f} mm to {to_m * 1e3:.3f} mm at {speed_mps:g} m/s",
        "duration_s": round(duration_s, 6),
        "reference": {
            "kind": "trapezoid",
            "positions_m": [float(from_m), float(to_m)],
            "dwell_s": [lead_s, JOG_DWELL_S],
            "v_max_mps": float(speed_mps),
            "a_max_mps2": HOME_A_MAX_MPS2,
            "j_max_mps3": HOME_J_MAX_MPS3,
        },
        "controller": {"name": "baseline"},
        "metrics": {"window_s": JOG_DWELL_S},
        "criteria": {"s1m_mm": {"max": tolerance_m * 1e3}},
    }
    return profile_from_data(data, source)


def check_pulse(dv_v: float, ms: float) -> None:
    """Raise InputError for a pulse beyond its bounds (before anyone is asked to arm for it)."""
    if not (math.isfinite(dv_v) and 0 < abs(dv_v) <= PULSE_MAX_V):
        raise InputError(f"--pulse-v: must be non-zero and within ±{PULSE_MAX_V:g} V of the centre, got {dv_v}")
    if not (math.isfinite(ms) and 1 <= ms <= PULSE_MAX_MS):
        raise InputError(f"--pulse-ms: must be >= 1 and at most {PULSE_MAX_MS:g} ms, got {ms}")


def pulse(bench: Bench, dv_v: float, ms: float) -> dict[str, Any]:
    """The valve at 5 V + ``dv_v`` for ``ms`` between holds at the centre, under the interlocks, on an armed
    backend; returns the positions (m) before and after. Raises InputError for a pulse beyond its bounds,
    SafetyTrip for an interlock (the safe command is sent as the backend closes)."""
    check_pulse(dv_v, ms)
    n_hold, n_pulse, n_after = (int(round(t / PERIOD_S)) for t in (PULSE_HOLD_S, ms / 1e3, PULSE_AFTER_S))
    limits = interlocks_of(SafetySection())
    xs: list[float] = []
    with opened(bench, n_hold + n_pulse + n_after + 8) as b:
        b.arm()
        ticks = Ticks(b, limits, Pace(PERIOD_S, bench.plan.real_plant))
        for i in range(n_hold + n_pulse + n_after):
            on = n_hold <= i < n_hold + n_pulse
            xs.append(float(ticks.step(SAFE_COMMAND_V + dv_v if on else SAFE_COMMAND_V)[0]))
    before = float(np.mean(xs[max(0, n_hold - 20) : n_hold]))
    after = float(np.mean(xs[-20:]))
    return {
        "pulse_v": SAFE_COMMAND_V + dv_v,
        "pulse_ms": n_pulse * PERIOD_S * 1e3,
        "before_m": before,
        "after_m": after,
        "moved_m": after - before,
        "range_m": [float(min(xs)), float(max(xs))],
    }


def format_pulse(r: dict[str, Any], where: str) -> str:
    return (
        f"pulse on {where}: {r['pulse_v']:.3f} V for {r['pulse_ms']:.0f} ms, then the centre: the piston went from "
        f"{r['before_m'] * 1e3:+.3f} mm to {r['after_m'] * 1e3:+.3f} mm ({r['moved_m'] * 1e3:+.3f} mm; range "
        f"{r['range_m'][0] * 1e3:+.3f} … {r['range_m'][1] * 1e3:+.3f} mm)"
    )
