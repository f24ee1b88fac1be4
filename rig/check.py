"""Conformance checkers for controllers and backends, shipped with the rig (as Gymnasium ships ``check_env``).

``rig check controller NAME`` / ``rig check backend NAME`` run them from the command line; the test suite runs them
over every registered implementation; an outside author runs them on a plugin before the bench does::

    from rig.check import check_controller
    report = check_controller("mypkg.law:MyLaw")
    assert report.ok, report.format()

Each check is one :class:`Check` with a status (PASS, FAIL or SKIP) and a one-line detail. A checker never raises
for a misbehaving implementation: what it raised is the failure's detail.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig.contract import SAFE_COMMAND_V, U_MAX_V, U_MIN_V
from rig.controllers import controller_class
from rig.controllers.base import Controller, LearningController, sinusoid_trajectory
from rig.drivers import backend_class
from rig.drivers.base import Backend, RunSetup
from rig.drivers.plant_params import PlantParams
from rig.errors import BackendStateError

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"


@dataclass
class Check:
    name: str
    status: str
    detail: str = ""


@dataclass
class Report:
    """The checks run on one implementation."""

    kind: str
    target: str
    checks: list[Check] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.status != FAIL for c in self.checks)

    def add(self, name: str, ok: bool | None, detail: str = "") -> None:
        self.checks.append(Check(name, SKIP if ok is None else (PASS if ok else FAIL), detail))

    def format(self) -> str:
        lines = [f"{self.kind} {self.target}: {'conforms' if self.ok else 'DOES NOT CONFORM'}"]
        lines += [f"  {c.status:4s}  {c.name}" + (f": {c.detail}" if c.detail else "") for c in self.checks]
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "target": self.target,
            "ok": self.ok,
            "figures": self.figures,
            "checks": [c.__dict__ for c in self.checks],
        }


def _exc(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


# --------------------------------------------------------------------------------------------------------------
# controllers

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


# --------------------------------------------------------------------------------------------------------------
# backends


def _expect_state_error(rep: Report, what: str, fn: Callable[[], Any]) -> None:
    try:
        fn()
    except BackendStateError:
        rep.add(what, True)
    except Exception as e:  # noqa: BLE001
        rep.add(what, False, f"raised {_exc(e)} instead of BackendStateError")
    else:
        rep.add(what, False, "was allowed")


def check_backend(
    target: str | type[Backend],
    options: dict[str, Any] | None = None,
    ticks: int = 300,
    seed: int = 0,
    run_dir: Path | None = None,
) -> Report:
    """Check a backend against the contract of :mod:`rig.drivers.base`.

    ``options`` are the backend's options; None asks the backend for its own (``conformance_options``: e.g. the
    virtual bus with the emulator for ``socketcan``). The safe command is observed on the device's side
    (``observed_command_v``) and at the backend's own write hook, never through a field the base class sets.
    """
    name = target if isinstance(target, str) else f"{target.__module__}:{target.__qualname__}"
    rep = Report("backend", name)
    with contextlib.ExitStack() as stack:
        if run_dir is None:
            run_dir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="rig-check-")))
        try:
            cls = backend_class(target) if isinstance(target, str) else target
            if options is None:
                options = cls.conformance_options(run_dir)
            setup = RunSetup(
                plant=PlantParams(),
                period_s=1e-3,
                n_ticks=ticks,
                seed=seed,
                x0_m=-0.05,
                dist_x_m=np.zeros(ticks),
                options=dict(options),
                run_dir=run_dir,
                realtime=False,
            )
            cls.check_options(setup)
            cls.warm_up()
            b = cls.create(setup)
        except Exception as e:  # noqa: BLE001
            rep.add("create(setup)", False, _exc(e))
            return rep
        rep.add("create(setup)", True, f"options {sorted(options)}" if options else "no options")
        hook_writes: list[float] = []
        orig_write = b._write

        def spy(u_v: float) -> None:  # the backend's own hook: what it really sends to its device
            hook_writes.append(float(u_v))
            orig_write(u_v)

        b._write = spy  # type: ignore[method-assign]
        try:
            _backend_checks(rep, b, ticks, hook_writes)
        finally:
            try:
                b.close()
            except Exception as e:  # noqa: BLE001
                rep.add("close() after the checks", False, _exc(e))
    return rep


def _backend_checks(rep: Report, b: Backend, ticks: int, hook_writes: list[float]) -> None:
    _expect_state_error(rep, "read() before open() is refused", lambda: b.read(0))
    _expect_state_error(rep, "arm() before open() is refused", b.arm)
    _expect_state_error(rep, "write() before open() is refused", lambda: b.write(6.0))
    try:
        b.open()
    except Exception as e:  # noqa: BLE001
        rep.add("open()", False, _exc(e))
        return
    rep.add("open()", True)
    _expect_state_error(rep, "open() twice is refused", b.open)
    _expect_state_error(rep, "write() while open but not armed is refused", lambda: b.write(6.0))
    rep.add("no command reached the hook before arm()", not hook_writes, repr(hook_writes[:3]) if hook_writes else "")

    shapes_ok, detail = True, ""
    truth_names = tuple(b.truth_names)
    k = 0
    try:
        y = b.read(k)
        shapes_ok, detail = _shape_ok(y, b, truth_names)
        b.arm()
        rep.add("arm() after open()", True)
        cmd = 7.0
        for k in range(1, ticks // 2):
            b.write(cmd)
            y = b.read(k)
            ok, why = _shape_ok(y, b, truth_names)
            if not ok and shapes_ok:
                shapes_ok, detail = False, f"tick {k}: {why}"
    except Exception as e:  # noqa: BLE001
        rep.add("open -> read -> arm -> write/read each tick", False, f"tick {k}: {_exc(e)}")
        return
    rep.add("read(): float64 measurement of shape (3,), finite; truth() as declared", shapes_ok, detail)
    seen = b.observed_command_v()
    rep.add(
        "the device applies the commands written",
        None if seen is None else math.isclose(seen, cmd, abs_tol=1e-3),
        "cannot observe (observed_command_v() returns None)" if seen is None else f"device applies {seen:g} V",
    )
    n_before = len(hook_writes)
    try:
        b.disarm()
    except Exception as e:  # noqa: BLE001
        rep.add("disarm()", False, _exc(e))
        return
    after = hook_writes[n_before:]
    rep.add(
        f"disarm() sends the safe command {SAFE_COMMAND_V:g} V through the backend's write hook",
        bool(after) and math.isclose(after[-1], SAFE_COMMAND_V, abs_tol=1e-9),
        f"hook saw {after[-3:]!r}" if not after or after[-1] != SAFE_COMMAND_V else "",
    )
    seen = b.observed_command_v()
    rep.add(
        f"after disarm() the device applies {SAFE_COMMAND_V:g} V",
        None if seen is None else math.isclose(seen, SAFE_COMMAND_V, abs_tol=1e-3),
        "cannot observe (observed_command_v() returns None)" if seen is None else f"device applies {seen:g} V",
    )
    _expect_state_error(rep, "write() after disarm() is refused", lambda: b.write(6.0))
    try:
        b.read(ticks // 2)
        rep.add("read() still allowed after disarm()", True)
    except Exception as e:  # noqa: BLE001
        rep.add("read() still allowed after disarm()", False, _exc(e))
    try:
        b.close()
        b.close()
        rep.add("close() is idempotent", b.state == "closed")
    except Exception as e:  # noqa: BLE001
        rep.add("close() is idempotent", False, _exc(e))
    _expect_state_error(rep, "read() after close() is refused", lambda: b.read(ticks - 1))
    # what the supervisor asks of a backend when it writes the record, after the run
    for hook, kind in (("describe", dict), ("record_sections", dict), ("measurements", list), ("artifacts", list)):
        try:
            value = getattr(b, hook)()
            ok = isinstance(value, kind) and (hook != "artifacts" or all(isinstance(a, str) for a in value))
            rep.add(f"{hook}() after the run gives a {kind.__name__}", ok, "" if ok else f"gave {value!r:.80}")
        except Exception as e:  # noqa: BLE001
            rep.add(f"{hook}() after the run gives a {kind.__name__}", False, _exc(e))


def _shape_ok(y: Any, b: Backend, truth_names: tuple[str, ...]) -> tuple[bool, str]:
    if not (isinstance(y, np.ndarray) and y.dtype == np.float64 and y.shape == (3,)):
        return False, f"read() gave {type(y).__name__} {getattr(y, 'dtype', '')} {getattr(y, 'shape', '')}"
    if not np.all(np.isfinite(y)):
        return False, f"read() gave non-finite {y!r}"
    t = b.truth()
    if truth_names:
        if not (isinstance(t, np.ndarray) and t.shape == (len(truth_names),)):
            return False, f"truth() gave {getattr(t, 'shape', t)!r}, declared {len(truth_names)} truth_names"
    elif t is not None:
        return False, "truth() returned data but truth_names is empty"
    return True, ""
