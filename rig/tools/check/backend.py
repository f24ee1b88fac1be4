"""Conformance checks of a backend (``rig check backend NAME``).

The checks walk one backend through its lifecycle — refused calls before open, open, a short armed run, disarm,
close, the record hooks — each step a ``check_*`` function of a :class:`BackendUnderTest`, run in the order of
:data:`BACKEND_CHECKS` by :func:`~rig.tools.check.runner.run_checks`. A step the later ones depend on (open, the
armed run, disarm) ends the checks when it raises.

On a real plant (:class:`Motion`) the armed run moves nothing unless motion is allowed: every command is the safe
5.0 V; with motion allowed it is a small command :data:`MOTION_STEP_V` from the valve's null, every reading checked
against the interlocks (a trip ends the run at once, safe command sent), paced to the wall clock.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig.core.contract import SAFE_COMMAND_V
from rig.core.errors import BackendStateError, SafetyTrip
from rig.drivers import backend_class
from rig.drivers.base import Backend, RunSetup
from rig.plant.params import PlantParams
from rig.run.loop import Interlocks
from rig.run.rest import Pace, guard
from rig.tools.check.report import Report, exception_text
from rig.tools.check.runner import NamedCheck, Stop, Verdict, check, run_checks

CREATE = "create(setup)"
LIFECYCLE = "open -> read -> arm -> write/read each tick"
#: the command the armed run writes every tick (V), away from the safe 5 V so that its arrival can be seen
COMMAND_V = 7.0
#: the command the refused writes try (V)
REFUSED_V = 6.0
#: on a real plant with motion allowed: the armed run's command is the safe command plus this (V), inside the range
#: where a proportional valve barely opens (the sim's overlap is ±0.15 V about a +0.02 V null)
MOTION_STEP_V = 0.2


@dataclass(frozen=True)
class Motion:
    """How the armed run may drive the device: ``real`` plant or not, ``allowed`` to move it, the interlocks every
    reading is checked against, and whether to pace the ticks to the wall clock (period s)."""

    real: bool = False
    allowed: bool = False
    limits: Interlocks | None = None
    period_s: float = 1e-3

    @property
    def command_v(self) -> float:
        """The armed run's command (V): 7 V on a simulated plant, the safe 5 V on a real one unless motion is
        allowed, then 5.2 V."""
        if not self.real:
            return COMMAND_V
        return SAFE_COMMAND_V + (MOTION_STEP_V if self.allowed else 0.0)

    def describe(self) -> str:
        if not self.real:
            return f"simulated plant: armed run at {COMMAND_V:g} V"
        if not self.allowed:
            return f"real plant: nothing moves (every command the safe {SAFE_COMMAND_V:g} V; --allow-motion to move)"
        return (
            f"real plant, motion allowed: armed run at {self.command_v:g} V ({MOTION_STEP_V:g} V from the centre), "
            "every reading within the interlocks, paced to the wall clock"
        )


@dataclass
class BackendUnderTest:
    """A created backend with a spy on its own write hook (``_write``: what really goes to its device), and what the
    lifecycle checks leave for the ones after them."""

    backend: Backend
    ticks: int
    motion: Motion = field(default_factory=Motion)
    hook_writes: list[float] = field(default_factory=list)  # every command (V) the hook was given
    truth_names: tuple[str, ...] = field(init=False)  # the backend's, as declared when the checks began
    shapes_ok: bool = True  # every read() so far as the contract declares it
    shapes_detail: str = ""  # the first one that was not

    def __post_init__(self) -> None:
        self.truth_names = tuple(self.backend.truth_names)
        orig_write = self.backend._write

        def spy(u_v: float) -> None:  # the backend's own hook: what it really sends to its device
            self.hook_writes.append(float(u_v))
            orig_write(u_v)

        self.backend._write = spy  # type: ignore[method-assign]
        self._pace = Pace(self.motion.period_s, realtime=True)

    def read_and_check_shape(self, tick: int) -> None:
        """read(tick) and check what it gave (and truth()) against the contract; remembers the first misfit. On a
        real plant the reading is checked against the interlocks too (SafetyTrip), paced to the wall clock."""
        if self.motion.real:
            self._pace.wait(tick)
        y = self.backend.read(tick)
        if self.motion.real and self.motion.limits is not None:
            guard(np.asarray(y, dtype=np.float64), self.motion.limits, tick * self.motion.period_s)
        ok, why = _shape_ok(y, self.backend, self.truth_names)
        if not ok and self.shapes_ok:
            self.shapes_ok, self.shapes_detail = False, why if tick == 0 else f"tick {tick}: {why}"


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


def refused(name: str, call: Callable[[BackendUnderTest], object]) -> NamedCheck[BackendUnderTest]:
    """The check that ``call`` raises BackendStateError (a call the lifecycle forbids at that point)."""

    def refuses(s: BackendUnderTest) -> Verdict:
        try:
            call(s)
        except BackendStateError:
            return True
        except Exception as e:  # noqa: BLE001 - the wrong exception is this check's failure
            return False, f"raised {exception_text(e)} instead of BackendStateError"
        return False, "was allowed"

    return check(name)(refuses)


def _device_applies(expected_v: float) -> Callable[[BackendUnderTest], Verdict]:
    def applies(s: BackendUnderTest) -> Verdict:
        seen = s.backend.observed_command_v()
        if seen is None:
            return None, "cannot observe (observed_command_v() returns None)"
        return math.isclose(seen, expected_v, abs_tol=1e-3), f"device applies {seen:g} V"

    return applies


def after_the_run(hook: str, kind: type[dict] | type[list]) -> NamedCheck[BackendUnderTest]:
    """The check that the record hook ``hook()`` gives a ``kind`` after the run (what the supervisor asks of a
    backend when it writes the record); ``artifacts()`` file names as strings."""

    def gives(s: BackendUnderTest) -> Verdict:
        value = getattr(s.backend, hook)()
        ok = isinstance(value, kind) and (hook != "artifacts" or all(isinstance(a, str) for a in value))
        return ok, "" if ok else f"gave {value!r:.80}"

    return check(f"{hook}() after the run gives a {kind.__name__}")(gives)


# ---- the checks, in the order they run ---------------------------------------------------------------------------
check_read_before_open_is_refused = refused("read() before open() is refused", lambda s: s.backend.read(0))
check_arm_before_open_is_refused = refused("arm() before open() is refused", lambda s: s.backend.arm())
check_write_before_open_is_refused = refused("write() before open() is refused", lambda s: s.backend.write(REFUSED_V))


@check("open()")
def check_open(s: BackendUnderTest) -> Verdict:
    try:
        s.backend.open()
    except Exception as e:  # noqa: BLE001 - nothing after it can run on a backend that did not open
        raise Stop("open()", exception_text(e)) from e
    return True


check_open_twice_is_refused = refused("open() twice is refused", lambda s: s.backend.open())
check_write_unarmed_is_refused = refused(
    "write() while open but not armed is refused", lambda s: s.backend.write(REFUSED_V)
)


@check("no command reached the hook before arm()")
def check_no_command_before_arm(s: BackendUnderTest) -> Verdict:
    return not s.hook_writes, repr(s.hook_writes[:3]) if s.hook_writes else ""


@check("arm() after open()")
def check_arm_after_open(s: BackendUnderTest) -> Verdict:
    try:
        s.read_and_check_shape(0)
        s.backend.arm()
    except Exception as e:  # noqa: BLE001 - the armed run below needs it
        raise Stop(LIFECYCLE, f"tick 0: {exception_text(e)}") from e
    return True


@check("read(): float64 measurement of shape (3,), finite; truth() as declared")
def check_reads_each_tick(s: BackendUnderTest) -> Verdict:
    """Write the motion policy's command and read, tick by tick, for half the ticks; every read as the contract
    declares (and, on a real plant, within the interlocks: a trip writes the safe command and ends the checks)."""
    k = 0
    try:
        for k in range(1, s.ticks // 2):
            s.backend.write(s.motion.command_v)
            s.read_and_check_shape(k)
    except SafetyTrip as e:
        with contextlib.suppress(Exception):
            s.backend.write(SAFE_COMMAND_V)
        raise Stop(LIFECYCLE, f"tick {k}: {e}") from e
    except Exception as e:  # noqa: BLE001 - the checks after it need an armed run that went through
        raise Stop(LIFECYCLE, f"tick {k}: {exception_text(e)}") from e
    return s.shapes_ok, s.shapes_detail


@check("the device applies the commands written")
def check_device_applies_the_commands(s: BackendUnderTest) -> Verdict:
    return _device_applies(s.motion.command_v)(s)


@check(f"disarm() sends the safe command {SAFE_COMMAND_V:g} V through the backend's write hook")
def check_disarm_sends_the_safe_command(s: BackendUnderTest) -> Verdict:
    n_before = len(s.hook_writes)
    try:
        s.backend.disarm()
    except Exception as e:  # noqa: BLE001 - what follows checks a disarmed backend
        raise Stop("disarm()", exception_text(e)) from e
    after = s.hook_writes[n_before:]
    ok = bool(after) and math.isclose(after[-1], SAFE_COMMAND_V, abs_tol=1e-9)
    return ok, f"hook saw {after[-3:]!r}" if not after or after[-1] != SAFE_COMMAND_V else ""


check_device_applies_the_safe_command = check(f"after disarm() the device applies {SAFE_COMMAND_V:g} V")(
    _device_applies(SAFE_COMMAND_V)
)
check_write_after_disarm_is_refused = refused("write() after disarm() is refused", lambda s: s.backend.write(REFUSED_V))


@check("read() still allowed after disarm()")
def check_read_after_disarm(s: BackendUnderTest) -> Verdict:
    s.backend.read(s.ticks // 2)
    return True


@check("close() is idempotent")
def check_close_is_idempotent(s: BackendUnderTest) -> Verdict:
    s.backend.close()
    s.backend.close()
    return s.backend.state == "closed"


check_read_after_close_is_refused = refused("read() after close() is refused", lambda s: s.backend.read(s.ticks - 1))

#: every check of a backend, in the order they run
BACKEND_CHECKS: tuple[NamedCheck[BackendUnderTest], ...] = (
    check_read_before_open_is_refused,
    check_arm_before_open_is_refused,
    check_write_before_open_is_refused,
    check_open,
    check_open_twice_is_refused,
    check_write_unarmed_is_refused,
    check_no_command_before_arm,
    check_arm_after_open,
    check_reads_each_tick,
    check_device_applies_the_commands,
    check_disarm_sends_the_safe_command,
    check_device_applies_the_safe_command,
    check_write_after_disarm_is_refused,
    check_read_after_disarm,
    check_close_is_idempotent,
    check_read_after_close_is_refused,
    after_the_run("describe", dict),
    after_the_run("record_sections", dict),
    after_the_run("measurements", list),
    after_the_run("artifacts", list),
)


def check_backend(
    target: str | type[Backend],
    options: dict[str, Any] | None = None,
    ticks: int = 300,
    seed: int = 0,
    run_dir: Path | None = None,
    motion: Motion | None = None,
) -> Report:
    """Check a backend against the contract of :mod:`rig.drivers.base`.

    ``options`` are the backend's options; None asks the backend for its own (``conformance_options``: e.g. the
    virtual bus with the emulator for ``can``). The safe command is observed on the device's side
    (``observed_command_v``) and at the backend's own write hook, never through a field the base class sets.
    ``motion``: how the armed run may drive a real plant (default: a simulated one, 7 V). Never raises for the
    backend's faults: each is a failed check.
    """
    motion = motion or Motion()
    name = target if isinstance(target, str) else f"{target.__module__}:{target.__qualname__}"
    rep = Report("backend", name)
    with contextlib.ExitStack() as stack:
        if run_dir is None:
            run_dir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="rig-check-")))
        try:
            backend, options = _create(target, options, ticks, seed, run_dir)
        except Exception as e:  # noqa: BLE001
            rep.add(CREATE, False, exception_text(e))
            return rep
        rep.add(CREATE, True, f"options {sorted(options)}" if options else "no options")
        rep.add("motion", True, motion.describe())
        try:
            run_checks(rep, BackendUnderTest(backend, ticks, motion), BACKEND_CHECKS)
        finally:
            try:
                backend.close()
            except Exception as e:  # noqa: BLE001
                rep.add("close() after the checks", False, exception_text(e))
    return rep


def _create(
    target: str | type[Backend], options: dict[str, Any] | None, ticks: int, seed: int, run_dir: Path
) -> tuple[Backend, dict[str, Any]]:
    """The backend for a ``ticks``-tick run from -50 mm, as the supervisor creates one, and the options it got."""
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
    return cls.create(setup), options
