"""Conformance checks of a controller (``rig check controller NAME``).

Each check is a ``check_*`` function of a :class:`ControllerUnderTest` (the controller, its class and params, and the
inputs every check shares), run in the order of :data:`CONTROLLER_CHECKS` by :func:`~rig.tools.check.runner.run_checks`.
The first rollout is shared (:attr:`ControllerUnderTest.first_rollout`): if it raises, nothing after it can be
checked.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from rig.controllers import controller_class
from rig.controllers.base import Controller, LearningController, sinusoid_trajectory
from rig.core.contract import U_MAX_V, U_MIN_V
from rig.tools.check.report import SKIP, Check, Report, exception_text
from rig.tools.check.runner import NamedCheck, Stop, Verdict, check, run_checks

CONSTRUCT = "construct with default Params and a sinusoid trajectory"
_CLOCKS = (
    "time",
    "time_ns",
    "perf_counter",
    "perf_counter_ns",
    "monotonic",
    "monotonic_ns",
    "process_time",
    "process_time_ns",
    "thread_time",
    "thread_time_ns",
    "clock_gettime",
    "clock_gettime_ns",
)


def _inputs(n: int, seed: int, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Plausible measurements and references for ``n`` ticks: a ±90 mm, 0.25 Hz sinusoid followed with noise and
    offsets, chamber pressures anywhere between 1.2 and 6.5 bar, and a tenth of the ticks at random extremes."""
    rng = np.random.default_rng(seed)
    traj = sinusoid_trajectory()
    refs = np.ascontiguousarray(traj.sample(np.arange(n) * period_s))
    meas = np.empty((n, 3))
    meas[:, 0] = refs[:, 0] + rng.normal(0.0, 2e-3, n)
    meas[:, 1] = rng.uniform(1.2e5, 6.5e5, n)
    meas[:, 2] = rng.uniform(1.2e5, 6.5e5, n)
    wild = rng.random(n) < 0.1
    meas[wild, 0] = rng.uniform(-0.101, 0.101, int(wild.sum()))
    meas[wild, 1] = rng.uniform(2.0e4, 6.9e5, int(wild.sum()))
    meas[wild, 2] = rng.uniform(2.0e4, 6.9e5, int(wild.sum()))
    return np.ascontiguousarray(meas), refs


def _rollout(c: Controller, meas: np.ndarray, refs: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    n = len(meas)
    u = np.empty(n)
    diags = np.empty((n, len(c.diagnostic_names)))
    m = np.empty(3)
    for k in range(n):
        m[:] = meas[k]  # a fresh copy each tick: a controller must not keep a reference to the loop's array
        u[k] = c.step(k * period_s, m, refs[k])
        diags[k] = c.diagnostics()
    return u, diags


@dataclass
class ControllerUnderTest:
    """A controller class, its params, one instance and the inputs every check feeds it (``ticks`` of them, at
    ``period_s`` seconds); the checks run on this one instance in order, as a bench would run it."""

    cls: type[Controller]
    params: Any
    period_s: float
    controller: Controller
    meas: np.ndarray  # (ticks, 3): x (m), pa (Pa), pb (Pa)
    refs: np.ndarray  # (ticks, 4): x1r (m) and its three derivatives
    measure_cost: bool = True
    figures: dict[str, Any] = field(default_factory=dict)  # what the checks measured, for the report

    @classmethod
    def build(
        cls, target: str | type[Controller], params: Any, period_s: float, ticks: int, seed: int, measure_cost: bool
    ) -> ControllerUnderTest:
        """Resolve, warm up and construct the controller; raises what resolving or constructing it raises."""
        ctl = controller_class(target) if isinstance(target, str) else target
        ctl.warm_up()
        params = params if params is not None else ctl.Params()
        c = ctl(params, period_s, sinusoid_trajectory())
        meas, refs = _inputs(ticks, seed, period_s)
        return cls(ctl, params, period_s, c, meas, refs, measure_cost)

    @property
    def ticks(self) -> int:
        return len(self.meas)

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        """The names the class declares (none if it declares nothing)."""
        return tuple(getattr(self.cls, "diagnostic_names", ()))

    def new_instance(self) -> Controller:
        """Another instance with the same params and trajectory."""
        return self.cls(self.params, self.period_s, sinusoid_trajectory())

    def rollout(self, c: Controller, ticks: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Commands (V) and diagnostics of ``c`` over the first ``ticks`` shared inputs (all by default)."""
        n = self.ticks if ticks is None else ticks
        return _rollout(c, self.meas[:n], self.refs[:n], self.period_s)

    @cached_property
    def first_rollout(self) -> tuple[np.ndarray, np.ndarray]:
        """The instance's commands and diagnostics after reset(), computed once; raises :class:`Stop` if step()
        raised (every later check needs them)."""
        try:
            self.controller.reset()
            return self.rollout(self.controller)
        except Exception as e:  # noqa: BLE001 - the implementation's fault: reported, and the end of the checks
            last = traceback.format_exc(limit=2).splitlines()[-1]
            raise Stop("step() on valid inputs", f"{exception_text(e)} | {last}") from e

    def learned(self) -> LearningController | None:
        """The instance, if it declares a learned state now (a :class:`LearningController` whose state is not None)."""
        c = self.controller
        return c if isinstance(c, LearningController) and c.learned_state() is not None else None


# ---- the checks, in the order they run ---------------------------------------------------------------------------
@check("diagnostic_names: unique non-empty strings")
def check_diagnostic_names(s: ControllerUnderTest) -> Verdict:
    names = s.diagnostic_names
    ok = all(isinstance(n, str) and n for n in names) and len(set(names)) == len(names)
    return ok, f"{len(names)} names" if ok else repr(names)


@check(f"step() returns a finite command in [{U_MIN_V:g}, {U_MAX_V:g}] V")
def check_command_in_range(s: ControllerUnderTest) -> Verdict:
    u, _ = s.first_rollout
    finite = np.isfinite(u)
    bad = np.flatnonzero(~(finite & (u >= U_MIN_V) & (u <= U_MAX_V)))
    if bad.size == 0:
        return True, f"{s.ticks} ticks of random valid measurements"
    return False, f"tick {bad[0]}: {u[bad[0]]!r} ({bad.size} of {s.ticks} ticks out of range)"


@check("diagnostics(): float64 array of len(diagnostic_names)")
def check_diagnostics_array(s: ControllerUnderTest) -> Verdict:
    d = s.controller.diagnostics()
    ok = isinstance(d, np.ndarray) and d.dtype == np.float64 and d.shape == (len(s.diagnostic_names),)
    return ok, "" if ok else f"got {type(d).__name__} {getattr(d, 'dtype', '')} {getattr(d, 'shape', '')}"


@check("reset(), then the same inputs: bit-identical commands and diagnostics")
def check_reset_is_bit_identical(s: ControllerUnderTest) -> Verdict:
    u1, d1 = s.first_rollout
    s.controller.reset()
    u2, d2 = s.rollout(s.controller)
    same = np.array_equal(u1, u2, equal_nan=True) and np.array_equal(d1, d2, equal_nan=True)
    if same:
        return True
    differs = np.flatnonzero((u1 != u2) | np.any(d1 != d2, axis=1))
    return False, f"first difference at tick {int(differs[0]) if differs.size else '?'}"


@check("a second instance: bit-identical commands")
def check_second_instance_is_bit_identical(s: ControllerUnderTest) -> Verdict:
    u3, _ = s.rollout(s.new_instance())
    return bool(np.array_equal(s.first_rollout[0], u3, equal_nan=True))


@check("reads no clock in step() and reset()")
def check_no_clock_reads(s: ControllerUnderTest) -> Verdict:
    s.controller.reset()
    mods = [sys.modules[s.cls.__module__]] if s.cls.__module__ in sys.modules else []
    with _clock_trap(mods) as calls:
        s.rollout(s.controller, 200)
        s.controller.reset()
    return not calls, "" if not calls else f"called {', '.join(sorted(set(calls)))}"


@check("step() cost within the period")
def check_step_cost_within_period(s: ControllerUnderTest) -> Verdict:
    """The p99 of step() against the control period (a controller slower than its period cannot run at that rate);
    the figures go to the report's ``step_us``."""
    if not s.measure_cost:
        return None, "not measured"
    c = s.controller
    c.reset()
    cost = np.empty(s.ticks, dtype=np.int64)
    clock = time.perf_counter_ns
    m = np.empty(3)
    for k in range(s.ticks):
        m[:] = s.meas[k]
        t0 = clock()
        c.step(k * s.period_s, m, s.refs[k])
        cost[k] = clock() - t0
    p50, p99 = (float(np.percentile(cost, q)) / 1e3 for q in (50, 99))
    s.figures["step_us"] = {"p50": p50, "p99": p99, "max": float(cost.max()) / 1e3}
    return p99 * 1e-6 <= s.period_s, f"p50 {p50:.2f} µs, p99 {p99:.2f} µs of a {s.period_s * 1e6:.0f} µs period"


@check("learned state: JSON round trip into a new instance")
def check_learned_state_round_trip(s: ControllerUnderTest) -> Verdict | Check:
    c = s.learned()
    if c is None:
        return Check("learned state round trip", SKIP, "the controller declares no learned state")
    state = json.loads(json.dumps(c.learned_state()))
    c2 = s.new_instance()
    assert isinstance(c2, LearningController)
    c2.reset()
    c2.load_learned_state(state)
    back = json.loads(json.dumps(c2.learned_state()))
    return back == state, "" if back == state else "the loaded state differs from the saved one"


@check("learned state: a state that does not fit raises ValueError")
def check_misfit_learned_state_is_refused(s: ControllerUnderTest) -> Verdict | None:
    if s.learned() is None:
        return None  # check_learned_state_round_trip says so
    c3 = s.new_instance()
    assert isinstance(c3, LearningController)
    try:
        c3.load_learned_state({"theta": "not a state"})
    except (ValueError, TypeError):
        return True
    return False, "accepted it"


#: every check of a controller, in the order they run
CONTROLLER_CHECKS: tuple[NamedCheck[ControllerUnderTest], ...] = (
    check_diagnostic_names,
    check_command_in_range,
    check_diagnostics_array,
    check_reset_is_bit_identical,
    check_second_instance_is_bit_identical,
    check_no_clock_reads,
    check_step_cost_within_period,
    check_learned_state_round_trip,
    check_misfit_learned_state_is_refused,
)


def check_controller(
    target: str | type[Controller],
    params: Any = None,
    period_s: float = 1e-3,
    ticks: int = 3000,
    seed: int = 0,
    measure_cost: bool = True,
) -> Report:
    """Check a controller against the contract of :mod:`rig.controllers.base`.

    ``target`` is a registered name, ``package.module:Class`` or the class itself; ``params`` its ``Params`` (the
    defaults if None). The step-cost check compares the p99 of ``step()`` with the control period (a controller
    slower than its period cannot run at that rate); ``measure_cost=False`` skips it. Never raises for the
    controller's faults: each is a failed check.
    """
    name = target if isinstance(target, str) else f"{target.__module__}:{target.__qualname__}"
    rep = Report("controller", name)
    try:
        subject = ControllerUnderTest.build(target, params, period_s, ticks, seed, measure_cost)
    except Exception as e:  # noqa: BLE001
        rep.add(CONSTRUCT, False, exception_text(e))
        return rep
    rep.add(CONSTRUCT, True)
    run_checks(rep, subject, CONTROLLER_CHECKS)
    rep.figures.update(subject.figures)
    return rep


@contextlib.contextmanager
def _clock_trap(modules: list[Any]) -> Iterator[list[str]]:
    """Replace every wall-clock function (time.*, datetime.now/utcnow) with one that records its caller."""
    calls: list[str] = []
    saved: list[tuple[Any, str, Any]] = []

    def trap(name: str, orig: Callable) -> Callable:
        def wrapped(*a, **kw):
            calls.append(name)
            return orig(*a, **kw)

        return wrapped

    originals = {getattr(time, n): n for n in _CLOCKS if hasattr(time, n)}
    for n in _CLOCKS:
        if hasattr(time, n):
            saved.append((time, n, getattr(time, n)))
            setattr(time, n, trap(f"time.{n}", getattr(time, n)))
    for mod in modules:  # names bound at import time: `from time import perf_counter`
        for attr, value in list(vars(mod).items()):
            if callable(value) and value in originals:
                saved.append((mod, attr, value))
                setattr(mod, attr, trap(f"{mod.__name__}.{attr}", value))

    class _DT(_dt.datetime):
        @classmethod
        def now(cls, tz=None):
            calls.append("datetime.now")
            return super().now(tz)

        @classmethod
        def utcnow(cls):
            calls.append("datetime.utcnow")
            return super().utcnow()

    saved.append((_dt, "datetime", _dt.datetime))
    _dt.datetime = _DT  # type: ignore[misc]
    try:
        yield calls
    finally:
        for obj, attr, value in reversed(saved):
            setattr(obj, attr, value)
