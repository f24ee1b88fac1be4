"""Conformance checks of a backend (``rig check backend NAME``)."""

from __future__ import annotations

import contextlib
import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rig.core.contract import SAFE_COMMAND_V
from rig.core.errors import BackendStateError
from rig.drivers import backend_class
from rig.drivers.base import Backend, RunSetup
from rig.plant.params import PlantParams
from rig.tools.check.report import Report, _exc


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
