"""Conformance checks of a controller (``rig check controller NAME``)."""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from rig.controllers import controller_class
from rig.controllers.base import Controller, LearningController, sinusoid_trajectory
from rig.core.contract import U_MAX_V, U_MIN_V
from rig.tools.check.report import Report, _exc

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
    slower than its period cannot run at that rate); ``measure_cost=False`` skips it.
    """
    name = target if isinstance(target, str) else f"{target.__module__}:{target.__qualname__}"
    rep = Report("controller", name)
    try:
        cls = controller_class(target) if isinstance(target, str) else target
        cls.warm_up()
        params = params if params is not None else cls.Params()
        make = lambda: cls(params, period_s, sinusoid_trajectory())  # noqa: E731
        c = make()
    except Exception as e:  # noqa: BLE001
        rep.add("construct with default Params and a sinusoid trajectory", False, _exc(e))
        return rep
    rep.add("construct with default Params and a sinusoid trajectory", True)
    names = tuple(getattr(cls, "diagnostic_names", ()))
    ok = all(isinstance(n, str) and n for n in names) and len(set(names)) == len(names)
    rep.add("diagnostic_names: unique non-empty strings", ok, f"{len(names)} names" if ok else repr(names))

    meas, refs = _inputs(ticks, seed, period_s)
    try:
        c.reset()
        u1, d1 = _rollout(c, meas, refs, period_s)
    except Exception as e:  # noqa: BLE001
        rep.add("step() on valid inputs", False, _exc(e) + " | " + traceback.format_exc(limit=2).splitlines()[-1])
        return rep
    finite = np.isfinite(u1)
    in_range = finite & (u1 >= U_MIN_V) & (u1 <= U_MAX_V)
    bad = np.flatnonzero(~in_range)
    rep.add(
        f"step() returns a finite command in [{U_MIN_V:g}, {U_MAX_V:g}] V",
        bad.size == 0,
        f"{ticks} ticks of random valid measurements"
        if bad.size == 0
        else f"tick {bad[0]}: {u1[bad[0]]!r} ({bad.size} of {ticks} ticks out of range)",
    )
    try:
        d = c.diagnostics()
        ok = isinstance(d, np.ndarray) and d.dtype == np.float64 and d.shape == (len(names),)
        rep.add(
            "diagnostics(): float64 array of len(diagnostic_names)",
            ok,
            "" if ok else f"got {type(d).__name__} {getattr(d, 'dtype', '')} {getattr(d, 'shape', '')}",
        )
    except Exception as e:  # noqa: BLE001
        rep.add("diagnostics(): float64 array of len(diagnostic_names)", False, _exc(e))

    try:
        c.reset()
        u2, d2 = _rollout(c, meas, refs, period_s)
        same = np.array_equal(u1, u2, equal_nan=True) and np.array_equal(d1, d2, equal_nan=True)
        differs = np.flatnonzero((u1 != u2) | np.any(d1 != d2, axis=1))
        rep.add(
            "reset(), then the same inputs: bit-identical commands and diagnostics",
            same,
            "" if same else f"first difference at tick {int(differs[0]) if differs.size else '?'}",
        )
        u3, _ = _rollout(make(), meas, refs, period_s)
        rep.add("a second instance: bit-identical commands", np.array_equal(u1, u3, equal_nan=True))
    except Exception as e:  # noqa: BLE001
        rep.add("reset(), then the same inputs: bit-identical commands and diagnostics", False, _exc(e))

    try:
        c.reset()
        mods = [sys.modules[cls.__module__]] if cls.__module__ in sys.modules else []
        with _clock_trap(mods) as calls:
            _rollout(c, meas[:200], refs[:200], period_s)
            c.reset()
        rep.add(
            "reads no clock in step() and reset()",
            not calls,
            "" if not calls else f"called {', '.join(sorted(set(calls)))}",
        )
    except Exception as e:  # noqa: BLE001
        rep.add("reads no clock in step() and reset()", False, _exc(e))

    if measure_cost:
        c.reset()
        cost = np.empty(ticks, dtype=np.int64)
        clock = time.perf_counter_ns
        m = np.empty(3)
        for k in range(ticks):
            m[:] = meas[k]
            t0 = clock()
            c.step(k * period_s, m, refs[k])
            cost[k] = clock() - t0
        p50, p99 = (float(np.percentile(cost, q)) / 1e3 for q in (50, 99))
        rep.figures["step_us"] = {"p50": p50, "p99": p99, "max": float(cost.max()) / 1e3}
        rep.add(
            "step() cost within the period",
            p99 * 1e-6 <= period_s,
            f"p50 {p50:.2f} µs, p99 {p99:.2f} µs of a {period_s * 1e6:.0f} µs period",
        )
    else:
        rep.add("step() cost within the period", None, "not measured")

    if isinstance(c, LearningController) and c.learned_state() is not None:
        try:
            state = json.loads(json.dumps(c.learned_state()))
            c2 = make()
            assert isinstance(c2, LearningController)
            c2.reset()
            c2.load_learned_state(state)
            back = json.loads(json.dumps(c2.learned_state()))
            rep.add(
                "learned state: JSON round trip into a new instance",
                back == state,
                "" if back == state else "the loaded state differs from the saved one",
            )
        except Exception as e:  # noqa: BLE001
            rep.add("learned state: JSON round trip into a new instance", False, _exc(e))
        try:
            c3 = make()
            assert isinstance(c3, LearningController)
            c3.load_learned_state({"theta": "not a state"})
            rep.add("learned state: a state that does not fit raises ValueError", False, "accepted it")
        except (ValueError, TypeError):
            rep.add("learned state: a state that does not fit raises ValueError", True)
        except Exception as e:  # noqa: BLE001
            rep.add("learned state: a state that does not fit raises ValueError", False, _exc(e))
    else:
        rep.add("learned state round trip", None, "the controller declares no learned state")
    return rep
