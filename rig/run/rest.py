"""The declared start of a run on a bench whose cylinder outlives the run, and the guarded ticks it is made of.

A real cylinder (or an external ``rig daq-emulator``) is wherever the last run left it, maybe still moving. Before
such a run's loop the rig brings it to the station's declared start (``start:`` of the station file,
:class:`~rig.profile.stations.StartSpec`): the valve centred until the position and both pressures have settled
(``settle``), after a guarded move to the home position under the baseline controller (``home``). The phase has a
backend of its own (no bus log, its own counters), opened and closed — safe command included — before the run's
backend opens, so the run's record, bus log and replay are exactly those of its loop; the phase's figures and
duration go into the record's ``bench.start``. A bench that cannot reach rest ends the run ERROR (a
:class:`~rig.core.errors.BenchError` naming the bench), never FAIL.

Every tick here is guarded: the profile's interlocks on each measurement, paced to the wall clock when the run is
real time (sleeps, no spin: nothing here is timing-critical), at once in lockstep. The bench utilities (``rig daq
zero``, ``rig jog --pulse-v``, ``rig check backend --allow-motion``) use the same pieces.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rig.controllers.baseline import BaselineController
from rig.core.contract import SAFE_COMMAND_V, U_MAX_V, U_MIN_V
from rig.core.errors import BenchError, SafetyTrip
from rig.drivers.base import Backend
from rig.profile.models import TrapezoidRef
from rig.profile.reference import evaluate, trajectory
from rig.profile.stations import StartSpec
from rig.run.loop import Interlocks, _interlock_trip

#: the homing move's acceleration (m/s²) and jerk (m/s³) limits: slow and smooth, whatever the station's speed
HOME_A_MAX_MPS2 = 0.2
HOME_J_MAX_MPS3 = 4.0
#: how long the controller holds the home position after the move, before the valve is centred (s)
HOME_DWELL_S = 0.3
#: a homing move that ends further than this from its target (m) did not arrive
HOME_TOLERANCE_M = 2e-3
#: the settle window is judged in this many slices: their means must agree within the tolerances
SLICES = 10


class Pace:
    """Ticks at ``period_s`` on absolute deadlines (sleeping, not spinning) when ``realtime``, at once otherwise."""

    def __init__(self, period_s: float, realtime: bool) -> None:
        self.period_s = float(period_s)
        self.realtime = bool(realtime)
        self.t0 = time.perf_counter()

    def wait(self, k: int) -> None:
        """Until tick ``k``'s deadline (counted from construction); a deadline already gone is not caught up."""
        if not self.realtime:
            return
        rest = self.t0 + k * self.period_s - time.perf_counter()
        if rest > 0:
            time.sleep(rest)


def guard(meas: np.ndarray, limits: Interlocks, t_s: float) -> None:
    """Raise :class:`SafetyTrip` (the loop's own words) for a measurement beyond the interlocks."""
    y, pa, pb = float(meas[0]), float(meas[1]), float(meas[2])
    xl, pmin, pmax = limits.x_limit_m, limits.p_min_pa, limits.p_max_pa
    if not (-xl <= y <= xl and pmin <= pa <= pmax and pmin <= pb <= pmax):
        # the loop's words at t_s (tick 1 of a period t_s); the bench's trip whatever the loop would call it: no
        # controller under test drives the valve here
        raise SafetyTrip(str(_interlock_trip(y, pa, pb, 1, t_s, limits)))


class SettleWindow:
    """The last ``hold_s`` of measurements; settled when the means of its :data:`SLICES` slices agree within the
    tolerances (position m, pressures Pa): sensor noise averages out, a drift or a motion does not."""

    def __init__(self, spec: StartSpec, period_s: float) -> None:
        self.n = max(SLICES, int(round(spec.hold_s / period_s)) // SLICES * SLICES)
        self.samples = np.zeros((self.n, 3))
        self.count = 0
        self.tol = np.array([spec.position_tol_m, spec.pressure_tol_pa, spec.pressure_tol_pa])

    def add(self, meas: np.ndarray) -> None:
        self.samples[self.count % self.n] = meas
        self.count += 1

    @property
    def full(self) -> bool:
        return self.count >= self.n

    def spread(self) -> np.ndarray:
        """(position m, pa Pa, pb Pa): the range of the slice means over the window (inf until it is full)."""
        if not self.full:
            return np.full(3, np.inf)
        ordered = np.roll(self.samples, -(self.count % self.n), axis=0)
        means = ordered.reshape(SLICES, -1, 3).mean(axis=1)
        return means.max(axis=0) - means.min(axis=0)

    def settled(self) -> bool:
        return bool(np.all(self.spread() <= self.tol))

    def mean(self) -> np.ndarray:
        """The mean of the window (position m, pa Pa, pb Pa)."""
        return self.samples[: min(self.count, self.n)].mean(axis=0)


@dataclass
class Ticks:
    """A backend ticked under guard: each :meth:`step` reads tick ``k``, checks the interlocks and writes what
    ``command`` gives (a float, V: written; None: ``hold`` is called instead — the valve held centred without a
    write, as the bench utilities do before anything is armed)."""

    backend: Backend
    limits: Interlocks
    pace: Pace
    k: int = 0
    hold: Callable[[], None] | None = None

    def step(self, command: float | None = SAFE_COMMAND_V) -> np.ndarray:
        self.pace.wait(self.k)
        meas = np.array(self.backend.read(self.k), dtype=np.float64)
        guard(meas, self.limits, self.k * self.pace.period_s)
        if command is None:
            if self.hold is not None:
                self.hold()
        else:
            self.backend.write(min(U_MAX_V, max(U_MIN_V, float(command))))
        self.k += 1
        return meas


def settle(ticks: Ticks, spec: StartSpec, command: float | None, what: str) -> dict[str, Any]:
    """Hold the valve centred (``command``: the safe command written, or None: ``ticks.hold``) until the window is
    settled; returns the figures (s, m, Pa). Raises BenchError after ``spec.timeout_s`` (``what`` names the bench),
    SafetyTrip for an interlock."""
    period = ticks.pace.period_s
    window = SettleWindow(spec, period)
    k0 = ticks.k
    t_start = time.perf_counter()
    limit = int(round(spec.timeout_s / period))
    spread = np.full(3, np.inf)
    while ticks.k - k0 < limit:
        window.add(ticks.step(command))
        if window.full and (ticks.k - k0) % 10 == 0:
            spread = window.spread()
            if np.all(spread <= window.tol):
                mean = window.mean()
                return {
                    "settled": True,
                    "ticks": ticks.k - k0,
                    "plant_s": (ticks.k - k0) * period,
                    "wall_s": time.perf_counter() - t_start,
                    "position_m": float(mean[0]),
                    "pa_pa": float(mean[1]),
                    "pb_pa": float(mean[2]),
                    "spread_position_m": float(spread[0]),
                    "spread_pa_pa": float(spread[1]),
                    "spread_pb_pa": float(spread[2]),
                }
    spread = window.spread()
    raise BenchError(
        f"{what}: not at rest after {spec.timeout_s:g} s with the valve centred: {_unsettled(spread, spec)}"
    )


def _unsettled(spread: np.ndarray, spec: StartSpec) -> str:
    """What moved, in words: the spreads of the slice means beyond their tolerances."""
    parts = []
    if spread[0] > spec.position_tol_m:
        parts.append(f"the position moved {spread[0] * 1e3:.3f} mm (tolerance {spec.position_tol_m * 1e3:g} mm)")
    for name, v in (("pa", spread[1]), ("pb", spread[2])):
        if v > spec.pressure_tol_pa:
            parts.append(f"{name} changed {v / 1e3:.2f} kPa (tolerance {spec.pressure_tol_pa / 1e3:g} kPa)")
    return "; ".join(parts) + f" within the last {spec.hold_s:g} s (the station's start: tolerances)"


def move_plan(
    from_m: float, to_m: float, speed_mps: float, dwell_s: float = HOME_DWELL_S
) -> tuple[TrapezoidRef, float]:
    """A slow jerk-limited move ``from_m`` → ``to_m`` (m) at up to ``speed_mps``, then a dwell: the reference (a
    trapezoid, for :func:`evaluate` and :func:`trajectory`) and its duration (s, the dwell included). Raises
    ValueError for positions beyond ±1 m."""
    ref = TrapezoidRef(
        kind="trapezoid",
        positions_m=[float(from_m), float(to_m)],
        dwell_s=[0.0, float(dwell_s)],
        v_max_mps=float(speed_mps),
        a_max_mps2=HOME_A_MAX_MPS2,
        j_max_mps3=HOME_J_MAX_MPS3,
    )
    breaks = ref.plan.breakpoints_s
    duration_s = float(breaks[-1]) + dwell_s if len(breaks) else dwell_s
    return ref, duration_s


def guarded_move(ticks: Ticks, to_m: float, speed_mps: float, what: str) -> dict[str, Any]:
    """Move from where the piston is to ``to_m`` under the baseline controller and the interlocks; returns the
    figures. Raises BenchError if it does not arrive within :data:`HOME_TOLERANCE_M`, SafetyTrip for an
    interlock."""
    period = ticks.pace.period_s
    first = ticks.step(SAFE_COMMAND_V)
    from_m = float(first[0])
    ref, duration_s = move_plan(from_m, to_m, speed_mps)
    n = int(round(duration_s / period)) + 1
    refs = np.ascontiguousarray(evaluate(ref, np.arange(n) * period))
    ctl = BaselineController(BaselineController.Params(), period, trajectory(ref, duration_s))
    ctl.reset()
    meas = first
    k0 = ticks.k
    for i in range(n):
        u = ctl.step(i * period, meas, refs[i])
        ticks.backend.write(min(U_MAX_V, max(U_MIN_V, float(u))))
        ticks.pace.wait(ticks.k)
        meas = np.array(ticks.backend.read(ticks.k), dtype=np.float64)
        guard(meas, ticks.limits, ticks.k * period)
        ticks.k += 1
    ticks.backend.write(SAFE_COMMAND_V)
    error = float(meas[0]) - float(to_m)
    if abs(error) > HOME_TOLERANCE_M:
        raise BenchError(
            f"{what}: the homing move from {from_m * 1e3:.2f} mm to {to_m * 1e3:.2f} mm ended {error * 1e3:+.2f} mm "
            f"off its target (tolerance ±{HOME_TOLERANCE_M * 1e3:g} mm)"
        )
    return {"from_m": from_m, "to_m": float(to_m), "ticks": ticks.k - k0, "end_error_m": error}


def declared_start(
    backend: Backend, spec: StartSpec, limits: Interlocks, period_s: float, realtime: bool, home_default_m: float,
    what: str,
) -> dict[str, Any]:  # fmt: skip
    """The declared start on an opened, armed ``backend``: the homing move (``kind: home``), then settling with the
    valve centred. Returns the record's ``bench.start`` figures; raises BenchError (``what`` names the bench) or
    SafetyTrip."""
    ticks = Ticks(backend, limits, Pace(period_s, realtime))
    t0 = time.perf_counter()
    out: dict[str, Any] = {"kind": spec.kind}
    if spec.kind == "home":
        target = spec.home_m if spec.home_m is not None else home_default_m
        out["home"] = guarded_move(ticks, target, spec.speed_mps, what)
    out.update(settle(ticks, spec, SAFE_COMMAND_V, what))
    out["duration_s"] = time.perf_counter() - t0
    out["ticks"] = ticks.k
    return out


def interlocks_of(safety: Any, stroke_m: float | None = None) -> Interlocks:
    """The loop's interlocks from a profile's ``safety:`` section; with the cylinder's ``stroke_m`` (m), a position
    beyond the stroke's ends is told apart as a sensor fault (the bench's, not the controller's)."""
    return Interlocks(
        safety.x_limit_m, safety.p_min_pa, safety.p_max_pa, safety.max_missed_ticks, safety.max_late_s,
        stroke_m=stroke_m,
    )  # fmt: skip


def start_setup(setup: Any) -> Any:
    """The run's backend setup for the start phase's own backend: no run directory (no bus log of its own)."""
    return replace(setup, run_dir=None)


def start_failed(what: str, e: BaseException) -> SafetyTrip | BenchError:
    """An interlock during the declared start, said as such (the run's loop never began)."""
    if isinstance(e, SafetyTrip):
        return SafetyTrip(f"{what}: during the declared start: {e}")
    return BenchError(f"{what}: during the declared start: {e}")
