"""The supervisor: turns a request into one run and one record, whatever happens.

Four stages, each in one place:

* **plan** (:func:`plan_run`): every choice of the run — controller, backend and its options, seed, ticks, the
  reference as arrays, telemetry mode, warm start — resolved once and checked. Bad input raises
  :class:`~rig.errors.InputError` here, before any run directory exists.
* **session** (:class:`Session`): owns the backend and the controller for the duration of the run and guarantees
  the safe state on the way out — the backend is closed (its ``disarm`` writes the valve-centred command) however
  the block ends.
* **outcome** (:func:`classify`): the one mapping from how the loop ended to PASS / FAIL / ERROR / ABORTED.
* **writers** (:mod:`rig.writers`): the record's files — signals, controller state, telemetry, and whatever the
  backend contributes — registered like OpenHTF's output callbacks.

States: idle -> configured -> armed -> running -> safe-stop -> done | fault. A ``record.json`` with outcome
``RUNNING`` is written before the loop starts, so even a run killed outright leaves a trace of what it was.
"""

from __future__ import annotations

import errno
import functools
import platform
import traceback
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from rig.core.errors import Aborted, InputError, RigError, SafetyTrip
from rig.record import files as records
from rig.run.buffers import signal_columns
from rig.run.interrupts import held, interruptible
from rig.run.journal import process_identity
from rig.run.loop import LoopResult
from rig.run.outcome import classify, compute_metrics, criteria_outcome, evaluate_criteria
from rig.run.plan import RunPlan, RunRequest, RunResult, _clear_earlier_run, package_versions, plan_run
from rig.run.session import Session
from rig.run.writers import WRITERS, RunContext


def _initial_record(plan: RunPlan) -> dict[str, Any]:
    prof, spec = plan.profile, plan.spec
    return {
        "outcome": "RUNNING",
        "outcome_reason": "the run has not finished (a record left like this means the process was killed)",
        "profile": {
            "name": spec.name,
            "source": prof.source,
            "sha256": prof.sha256,
            "overrides": list(prof.overrides),
            "loaded": spec.model_dump(mode="json"),
            **({"plant_overlay": prof.plant_overlay.describe()} if prof.plant_overlay else {}),
        },
        "controller": {"name": plan.controller_name, "params": plan.params.model_dump()},
        "backend": {"name": plan.backend_name},
        "seed": plan.seed,
        "started_utc": records.utc_now(),
        "ended_utc": None,
        "realtime": plan.realtime,
        "versions": package_versions(),
        "host": {"platform": platform.platform(), "machine": platform.machine(), "node": platform.node()},
        # who is running it: rig recover must not take a live run for a dead one
        "process": process_identity(),
    }


def run(req: RunRequest | RunPlan) -> RunResult:
    """Run one profile to its record. Raises only :class:`InputError`, for choices that cannot start a run.

    From the moment the run directory exists until its record is complete, SIGINT and SIGTERM are held (noted, not
    raised) except inside the loop's block, where they stop it: no signal can fall between two stages and leave a
    record RUNNING.
    """
    plan = plan_run(req) if isinstance(req, RunRequest) else req
    with held() as signals:
        out_dir = plan.out_dir
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:  # nothing exists yet: bad input, not a failed run
            raise InputError(f"--out {out_dir}: cannot create it ({e.strerror or e})") from None
        replaced = _clear_earlier_run(out_dir)
        plan = _with_run_dir(plan, out_dir)
        ctx = RunContext(plan=plan, out_dir=out_dir, record=_initial_record(plan), writers=[w() for w in WRITERS])
        if replaced:
            ctx.event("idle", f"--overwrite: removed the earlier run's {', '.join(replaced)}")
        ctx.event("idle", f"profile {plan.spec.name} from {plan.profile.source}")
        try:
            records.write_json(out_dir / records.RECORD_FILE, ctx.record, reserve_bytes=records.RECORD_RESERVE_BYTES)
        except OSError as e:
            raise RigError(
                f"{out_dir / records.RECORD_FILE}: cannot write the record ({e.strerror or e}); the run did not start"
            ) from None
        before_start = list(signals.names)
        result: LoopResult | None = None
        try:
            if before_start:  # stopped before it began: the record says so
                first = before_start[0]
                raise KeyboardInterrupt if first == "SIGINT" else Aborted(f"stopped by signal {first}")
            with interruptible(), Session(ctx) as session:
                result = session.run()
        except BaseException as e:  # noqa: BLE001 - setup failures and aborts end in the record too
            result = result or LoopResult()
            result.error = result.error or e
        ctx.result = result
        after_loop = len(signals.names)
        res = _finish(ctx)
    res.held_signals = ctx.held_signals + signals.names[after_loop:]
    return res


def _with_run_dir(plan: RunPlan, out_dir: Path) -> RunPlan:
    return replace(plan, setup=replace(plan.setup, run_dir=out_dir))


class _Stages:
    """Each step of finishing a run may fail (a full disk, a bug) without losing the steps after it: the failure is
    recorded and makes the outcome ERROR, and the record is still written."""

    def __init__(self, record: dict) -> None:
        self.record = record
        self.errors: list[str] = []

    def run(self, what: str, fn: Callable[[], Any], default: Any = None) -> Any:
        try:
            return fn()
        except Exception as e:  # noqa: BLE001 - recorded below, never lost
            self.errors.append(f"{what}: {type(e).__name__}: {e}")
            self.record.setdefault("finish_errors", []).append(
                {"stage": what, "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc(limit=4)}
            )
            return default


def _checked(hook: Callable[[], Any], kind: type) -> Any:
    """A backend hook's value, refused (TypeError, recorded as a finish error) unless it is a ``kind``."""
    value = hook()
    if not isinstance(value, kind):
        raise TypeError(f"{hook.__qualname__}() returned {type(value).__name__}, expected a {kind.__name__}")
    return value


def _finish(ctx: RunContext) -> RunResult:  # noqa: C901 - issue 17: to split
    """Outcome, metrics and every writer's files, then the final record.json."""
    plan, record, result = ctx.plan, ctx.record, ctx.result
    assert result is not None
    stages = _Stages(record)
    backend = ctx.backend
    if backend is not None:  # again: counters and link state as they ended
        record["backend"] = stages.run("describe the backend", backend.describe, record.get("backend"))
        record.update(stages.run("the backend's record sections", lambda: _checked(backend.record_sections, dict), {}))
    buf = ctx.buffers
    rows = result.rows
    last_tick = int(buf.tick[rows - 1]) if (buf is not None and rows) else None
    last_t = last_tick * plan.period_s if last_tick is not None else None
    for t, msg in result.events:
        ctx.event("safe-stop", msg, t)
    if backend is not None:
        record["safe_stop"] = {
            "command_v": backend.safe_command(),
            "sent": backend.safe_command_sent,
            "after_tick": last_tick,
            "device_applies_v": stages.run("read back the device's command", backend.observed_command_v),
        }
    err = result.error
    outcome, reason, state = classify(err)
    ctx.event(state, reason if err is None else (f"aborted: {reason}" if outcome == "ABORTED" else reason), last_t)

    if buf is not None:
        cols = stages.run(
            "collect the signals",
            lambda: signal_columns(
                buf, 0, rows, plan.period_s, plan.refs, plan.dist_x_m, ctx.diagnostic_names, ctx.truth_names, plan.load
            ),
        )
        if cols is not None:
            ctx.columns, ctx.timing = cols
    values = {}
    if rows and ctx.columns:
        values = stages.run(
            "compute the metrics", lambda: compute_metrics(ctx.columns, ctx.timing, plan, result, rows, ctx.wall_s), {}
        )
    measurements = evaluate_criteria(plan.spec.criteria, values.get("all", {})) if values else []
    if backend is not None and rows:
        # the backend's own gate (replay: commands as recorded)
        measurements += stages.run("the backend's measurements", lambda: _checked(backend.measurements, list), [])
    if outcome is None:
        outcome, reason = criteria_outcome(measurements)
    if err is not None and not isinstance(err, (SafetyTrip, KeyboardInterrupt, Aborted)):
        record["error"] = {
            "type": type(err).__name__,
            "message": str(err),
            "traceback": "".join(traceback.format_exception(err)),
        }
    record["metrics"] = values.get("tracking", {})
    record["measurements"] = measurements
    record["loop"] = values.get("loop", {"ticks": rows, "ticks_planned": plan.n_ticks})
    record["loop"]["cpu_s"] = ctx.cpu_s  # CPU time of the control process (all its threads) during the loop
    outcome, reason = _with_stage_errors(outcome, reason, stages.errors)
    ctx.outcome = outcome
    ctx.event("done" if outcome in ("PASS", "FAIL") else "fault", f"outcome {outcome}: {reason}", last_t)

    artifacts: list[str] = []
    for w in ctx.writers:
        artifacts += stages.run(f"write {type(w).__name__}", functools.partial(w.finish, ctx), [])
    if backend is not None:
        artifacts += [
            a for a in stages.run("list the backend's files", backend.artifacts, []) if (ctx.out_dir / a).exists()
        ]
    if buf is not None:
        stages.run("release the buffers", lambda: buf.release(unlink=True))
    outcome, reason = _with_stage_errors(outcome, reason, stages.errors)
    record["outcome"] = outcome
    record["outcome_reason"] = reason
    record["ended_utc"] = records.utc_now()
    record["events"] = ctx.events
    record["artifacts"] = artifacts + [records.RECORD_FILE]
    try:
        try:
            records.write_json(ctx.out_dir / records.RECORD_FILE, record)
        except OSError as e:
            if e.errno != errno.ENOSPC:
                raise
            # the disk filled during the run: the outcome says so, written over the room the RUNNING record kept
            outcome, reason = _with_stage_errors(outcome, reason, [f"write the record: {e}"])
            record["outcome"], record["outcome_reason"] = outcome, reason
            records.write_json_over(ctx.out_dir / records.RECORD_FILE, record)
    except OSError as e:
        raise RigError(
            f"{ctx.out_dir / records.RECORD_FILE}: cannot write the record ({e}); the run ended {outcome}: {reason}"
        ) from None
    return RunResult(outcome, reason, ctx.out_dir, record)


def _with_stage_errors(outcome: str, reason: str, errors: list[str]) -> tuple[str, str]:
    """A run whose record could not be completed is an ERROR, whatever its criteria said (ABORTED stays)."""
    if not errors or reason.startswith("could not "):
        return outcome, reason
    first = errors[0] + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else "")
    if outcome == "ABORTED":
        return outcome, f"{reason}; could not {first}"
    return "ERROR", f"could not {first}; the run itself ended {outcome}: {reason}"
