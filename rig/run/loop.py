"""The 1 kHz loop: the only code that knows about time.

Per tick: wait for the deadline (real time only) -> read -> check interlocks -> controller step -> clamp ->
write -> copy one row into preallocated buffers. Nothing here allocates, logs, or touches YAML. Any exception,
interlock trip or Ctrl-C stops the loop at once: the safe command is written before the exception is handed back
as data (:class:`LoopResult.error`), so the caller always gets the rows up to the last complete tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rig.controllers.base import Controller
from rig.core.contract import U_MAX_V, U_MIN_V
from rig.core.errors import InterlockTrip, SafetyTrip
from rig.drivers.base import Backend
from rig.run.buffers import Buffers
from rig.run.pacing import Pacer


@dataclass(frozen=True)
class Interlocks:
    """Limits checked every tick on the measurement and the command."""

    x_limit_m: float
    p_min_pa: float
    p_max_pa: float
    max_missed_ticks: int
    max_late_s: float
    #: the cylinder's stroke (m): a measured position beyond its end is a sensor fault, not the controller's doing
    stroke_m: float | None = None


@dataclass
class LoopResult:
    rows: int = 0
    missed: int = 0
    error: BaseException | None = None
    trip_tick: int | None = None
    #: how late the loop's last wait ended (ns) when no row came of it — the tick that tripped the lateness limit,
    #: or a stall over the run's end: it has no row, but it is in the figures
    late_without_row_ns: int | None = None
    events: list[tuple[float, str]] = field(default_factory=list)
    #: the loop that ran (``python`` or ``compiled``: :data:`LOOP_ENGINES`), and why not the compiled one, when not
    engine: str = "python"
    engine_why: str | None = None
    #: how each row's ``work_ns`` was measured, when not tick by tick (the compiled loop's chunks)
    work_timing: str | None = None


def refusal(
    backend: Backend | type[Backend], controller: Controller | type[Controller], realtime: bool, criteria=None
) -> str | None:
    """Why a run cannot take the compiled loop (one phrase), or None when it can: given the classes (a plan, before
    anything is built) or the instances."""
    if realtime:
        return "a real-time run times every tick"
    if not backend.offers_plant_kernel() or not (isinstance(backend, type) or backend.truth() is not None):
        return f"the {backend.name} backend has no plant kernel"
    if not controller.offers_kernel():
        return f"the controller {controller.name} has no compiled kernel"
    judged = sorted(n for n in (criteria or {}) if n.startswith("work_"))
    if judged:
        return f"the profile's criteria judge the work per tick ({', '.join(judged)})"
    return None


class _Deadlines:
    """The absolute deadlines of a real-time loop (t0 + k·period on the pacer's clock): waits for a tick's, and
    whenever a whole period is gone — before the wait (the tick before overran) or after it (the sleep overshot: a
    preemption, a SIGSTOP) — skips to the current tick and counts the ticks skipped as missed, instead of running
    a tick late or bursting to catch up.

    A tick's lateness is how long after the deadline of the tick that was due it started: on time, its own; after a
    skip, the stall (its own deadline is then less than a period ago). More than ``max_late_s`` trips, and so do
    more than ``max_missed_ticks`` skipped in all; the tick that trips is counted in :attr:`missed` and
    :attr:`late_ns` before the trip is raised. A stall that outlasts the run misses the run's last ticks only (not
    the periods after its end), and is held to ``max_late_s`` as one mid-run is: the valve kept its last command
    all that time.
    """

    __slots__ = ("t0_ns", "period_ns", "spin_ns", "max_late_ns", "max_missed", "n_ticks", "tick", "missed",
                 "start_ns", "late_ns", "clock", "sleep", "tripped")  # fmt: skip

    def __init__(self, pacer: Pacer, limits: Interlocks, n_ticks: int) -> None:
        self.t0_ns = pacer.t0_ns
        self.period_ns = pacer.period_ns
        self.spin_ns = pacer.spin_ns
        self.clock = pacer.clock_ns
        self.sleep = pacer.sleep_s
        self.max_late_ns = int(limits.max_late_s * 1e9)
        self.max_missed = limits.max_missed_ticks
        self.n_ticks = n_ticks
        self.tick = 0  # the tick to run next (after a skip: the current one)
        self.missed = 0
        self.start_ns = 0  # when the tick started, and how late (ns)
        self.late_ns = 0
        #: a budget of this class's tripped (missed ticks, lateness): :attr:`late_ns` is then the wait that tripped
        self.tripped = False

    def wait(self, k: int) -> bool:
        """Wait for tick ``k``'s deadline, or skip to the current tick (:attr:`tick`); False when no tick is left.
        Raises SafetyTrip when the skipped ticks exceed the budget or the tick starts too late."""
        clock = self.clock
        k_due = k
        due = deadline = self.t0_ns + k * self.period_ns  # the tick that is due: lateness counts from its deadline
        now = clock()
        if now - deadline < self.period_ns:
            rest = deadline - now - self.spin_ns
            if rest > 0:
                self.sleep(rest * 1e-9)
            while (now := clock()) < deadline:
                pass
        if now - deadline >= self.period_ns:  # a whole period gone, before the wait or during it: skip to now
            # a stall past the run's end misses the run's last ticks only, not the periods after it
            k_now = min((now - self.t0_ns) // self.period_ns, self.n_ticks)
            self.missed += k_now - k
            k = k_now
            if self.missed > self.max_missed:
                self.tick = k
                # the stall that tripped the budget is the run's worst start, though no row comes of it
                self.late_ns = now - due
                self.tripped = True
                raise SafetyTrip(
                    f"loop overrun: {self.missed} missed ticks exceed the budget of {self.max_missed} (at tick {k})"
                )
            if k >= self.n_ticks:  # the stall outlasted the run
                self.tick = k
                self.late_ns = late = now - due
                if late > self.max_late_ns:
                    self._trip_late(late, k_due, k)
                return False
        self.tick = k
        self.start_ns = start = clock()
        self.late_ns = late = start - due
        if late > self.max_late_ns:
            self._trip_late(late, k_due, k)
        return True

    def _trip_late(self, late_ns: int, k_due: int, k: int) -> None:
        """Raise the SafetyTrip of a start ``late_ns`` after tick ``k_due``'s deadline, now at tick ``k`` (the run's
        end when a stall outlasted it). Off the per-tick path: called only to trip."""
        self.tripped = True
        limit = f"(limit {self.max_late_ns / 1e3:.0f} µs)"
        if k == k_due:
            raise SafetyTrip(f"loop overrun: tick {k} started {late_ns / 1e3:.0f} µs late {limit}")
        skipped = (
            f"the run's last {k - k_due} ticks skipped"
            if k >= self.n_ticks
            else f"{k - k_due} ticks skipped to tick {k}"
        )
        raise SafetyTrip(
            f"loop overrun: no tick started for {late_ns / 1e3:.0f} µs after tick {k_due}'s deadline {limit}; {skipped}"
        )


def _interlock_trip(y: float, pa: float, pb: float, k: int, period_s: float, limits: Interlocks) -> SafetyTrip:
    """The trip of a measurement beyond the interlocks (a position beyond the soft stroke limit first).

    It is the unit under test's (:class:`InterlockTrip`: the run FAILs) once the controller has commanded the valve;
    before its first command (tick 0: the rig as it started, or the profile's limits), and for a position beyond the
    stroke end (where the piston cannot be: a sensor fault), it is the bench's (:class:`SafetyTrip`: ERROR).
    """
    xl, pmin, pmax = limits.x_limit_m, limits.p_min_pa, limits.p_max_pa
    t_s = k * period_s
    if not (-xl <= y <= xl):
        msg = (
            f"interlock: measured position {y * 1e3:.2f} mm beyond the soft stroke limit "
            f"±{xl * 1e3:.1f} mm at t = {t_s:.3f} s"
        )
        if limits.stroke_m is not None and abs(y) > limits.stroke_m / 2:
            return SafetyTrip(f"{msg}: beyond the stroke end (±{limits.stroke_m * 500:.1f} mm), a sensor fault")
    else:
        msg = (
            f"interlock: chamber pressure pa = {pa / 1e3:.1f} kPa, pb = {pb / 1e3:.1f} kPa "
            f"outside [{pmin / 1e3:.0f}, {pmax / 1e3:.0f}] kPa at t = {t_s:.3f} s"
        )
    if k == 0:
        return SafetyTrip(f"{msg}, before the controller's first command")
    return InterlockTrip(msg)


def run_loop(
    backend: Backend,
    controller: Controller,
    refs: np.ndarray,
    dist_x_m: np.ndarray | None,
    n_ticks: int,
    period_s: float,
    pacer: Pacer,
    limits: Interlocks,
    buf: Buffers,
) -> LoopResult:
    """Run ticks 0 .. n_ticks−1 and return how far it got; never raises (errors are in ``result.error``).

    ``refs`` is the (n_ticks, 4) reference; ``dist_x_m`` is added to the measured position when the backend does
    not inject sensor disturbances itself (None otherwise).
    """
    res = LoopResult()
    read = backend.read
    write = backend.write
    step = controller.step
    diagnostics = controller.diagnostics
    truth = backend.truth
    clock = pacer.clock_ns
    xl = limits.x_limit_m
    pmin = limits.p_min_pa
    pmax = limits.p_max_pa
    b_tick, b_meas, b_uc, b_u, b_diag, b_truth = buf.tick, buf.meas, buf.u_ctrl_v, buf.u_v, buf.diag, buf.truth
    b_late, b_work = buf.late_ns, buf.work_ns
    b_start, b_io = buf.start_ns, buf.io_ns
    injected = np.empty(3)  # the measurement with a software-injected disturbance; reused, never allocated per tick
    i = 0
    k = 0
    late = 0
    pacer.start()
    # real time only: lockstep ticks run at once, and none is late or missed
    deadlines = _Deadlines(pacer, limits, n_ticks) if pacer.realtime else None
    io = getattr(backend, "io_ns", None) if deadlines is not None else None  # real time only: the I/O instants
    try:
        while k < n_ticks:
            if deadlines is not None:
                if not deadlines.wait(k):  # a stall outlasted the run: say why its last rows are missing
                    res.late_without_row_ns = deadlines.late_ns
                    stall = f"no tick started for {deadlines.late_ns / 1e3:.0f} µs after tick {k}'s deadline"
                    res.events.append((k * period_s, f"a stall over the run's end skipped its last {n_ticks - k} "
                                                     f"ticks ({stall})"))  # fmt: skip
                    break
                k, start, late = deadlines.tick, deadlines.start_ns, deadlines.late_ns
            else:
                start = clock()
            meas = read(k)
            if dist_x_m is not None:
                injected[:] = meas
                injected[0] += dist_x_m[k]
                meas = injected
            y = meas[0]
            pa = meas[1]
            pb = meas[2]
            if not (-xl <= y <= xl and pmin <= pa <= pmax and pmin <= pb <= pmax):
                raise _interlock_trip(y, pa, pb, k, period_s, limits)
            u = step(k * period_s, meas, refs[k])
            if not math.isfinite(u):
                raise InterlockTrip(
                    f"interlock: non-finite command {u!r} from the controller at t = {k * period_s:.3f} s"
                )
            uc = U_MIN_V if u < U_MIN_V else (U_MAX_V if u > U_MAX_V else u)
            write(uc)
            b_tick[i] = k
            b_meas[i] = meas
            b_uc[i] = u
            b_u[i] = uc
            b_diag[i] = diagnostics()
            if b_truth is not None:
                b_truth[i] = truth()
            b_late[i] = late
            if io is not None:
                b_start[i] = start
                b_io[i] = io
            b_work[i] = clock() - start  # last: a row is finished once its work is non-zero (Buffers)
            i += 1
            k += 1
    except BaseException as e:  # noqa: BLE001 - every way out of the loop ends in the safe state
        if deadlines is not None:
            k = max(k, deadlines.tick)  # a trip while skipping ticks names the tick it skipped to
            if isinstance(e, SafetyTrip) and deadlines.tripped:  # the wait that tripped: no row came of it
                res.late_without_row_ns = deadlines.late_ns
        res.error = e
        res.trip_tick = k
        try:
            backend.disarm()
        except BaseException as e2:  # noqa: BLE001
            res.events.append((k * period_s, f"disarm failed after the loop stopped: {e2!r}"))
    res.rows = i
    res.missed = deadlines.missed if deadlines is not None else 0
    return res
