"""The supervisor: turns a request into one run and one record, whatever happens.

Four stages, each in one place:

* **plan** (:func:`plan_run`): every choice of the run — controller, backend and its options, seed, ticks, the
  reference as arrays, telemetry mode, warm start — resolved once and checked. Bad input raises
  :class:`~rig.core.errors.InputError` here, before any run directory exists.
* **session** (:class:`Session`): owns the backend and the controller for the duration of the run and guarantees
  the safe state on the way out — the backend is closed (its ``disarm`` writes the valve-centred command) however
  the block ends.
* **outcome** (:func:`classify`): the one mapping from how the loop ended to PASS / FAIL / ERROR / ABORTED.
* **writers** (:mod:`rig.run.writers`): the record's files — signals, controller state, telemetry, and whatever the
  backend contributes — registered like OpenHTF's output callbacks.

States: idle -> configured -> armed -> running -> safe-stop -> done | fault. A ``record.json`` with outcome
``RUNNING`` is written before the loop starts, so even a run killed outright leaves a trace of what it was. The
record is a :class:`~rig.record.schema.RunRecord`, built here and by the writers, written as ``record.json``.
"""

from __future__ import annotations

import errno
import functools
import platform
import traceback
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from rig.core.errors import Aborted, InputError, RigError, SafetyTrip
from rig.drivers.base import Backend
from rig.record import files as records
from rig.record.schema import FINISHED, EndedBy, Measurement, Outcome, RunRecord
from rig.run.interrupts import held, interruptible
from rig.run.journal import process_identity
from rig.run.loop import LoopResult
from rig.run.outcome import classify, compute_metrics, criteria_outcome, evaluate_criteria, timing_outcome
from rig.run.plan import RunPlan, RunRequest, RunResult, clear_earlier_run, package_versions, plan_run
from rig.run.session import Session
from rig.run.writers import WRITERS, RunContext


def _initial_record(plan: RunPlan) -> RunRecord:
    prof, spec = plan.profile, plan.spec
    rec = RunRecord(
        outcome=Outcome.RUNNING,
        outcome_reason="the run has not finished (a record left like this means the process was killed)",
        profile={
            "name": spec.name,
            "source": prof.source,
            "sha256": prof.sha256,
            "overrides": list(prof.overrides),
            "loaded": spec.model_dump(mode="json"),
            **({"plant_overlay": prof.plant_overlay.describe()} if prof.plant_overlay else {}),
        },
        controller={"name": plan.controller_name, "params": plan.params.model_dump()},
        backend={"name": plan.backend_name},
        seed=plan.seed,
        uut=dict(plan.uut),
        started_utc=records.utc_now(),
        ended_utc=None,
        realtime=plan.realtime,
        versions=package_versions(),
        host={"platform": platform.platform(), "machine": platform.machine(), "node": platform.node()},
        # who is running it: rig recover must not take a live run for a dead one
        process=process_identity(),
    )
    if plan.bench is not None and (
        plan.bench.station is not None or plan.bench.real_plant or plan.bench.external_plant
    ):
        rec.add_sections({"bench": plan.bench.describe()})
    return rec


def run(req: RunRequest | RunPlan) -> RunResult:
    """Run one profile to its record. Raises only :class:`InputError`, for choices that cannot start a run.

    From the moment the run directory exists until its record is complete, SIGINT and SIGTERM are held (noted, not
    raised) except inside the loop's block, where they stop it: no signal can fall between two stages and leave a
    record RUNNING.
    """
    plan = plan_run(req) if isinstance(req, RunRequest) else req
    with held() as signals:
        ctx = _start(plan)
        before_start = list(signals.names)
        result: LoopResult | None = None
        try:
            if before_start:  # stopped before it began: the record says so
                first = before_start[0]
                raise KeyboardInterrupt if first == "SIGINT" else Aborted(f"stopped by signal {first}", signal=first)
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


def _start(plan: RunPlan) -> RunContext:
    """The run directory (an earlier run's files removed on --overwrite) and the RUNNING record in it."""
    out_dir = plan.out_dir
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # nothing exists yet: bad input, not a failed run
        raise InputError(f"--out {out_dir}: cannot create it ({e.strerror or e})") from None
    replaced = clear_earlier_run(out_dir)
    plan = replace(plan, setup=replace(plan.setup, run_dir=out_dir))
    ctx = RunContext(plan=plan, out_dir=out_dir, record=_initial_record(plan), writers=[w() for w in WRITERS])
    if replaced:
        ctx.event("idle", f"--overwrite: removed the earlier run's {', '.join(replaced)}")
    ctx.event("idle", f"profile {plan.spec.name} from {plan.profile.source}")
    try:
        records.write_json(
            out_dir / records.RECORD_FILE, ctx.record.to_json_dict(), reserve_bytes=records.RECORD_RESERVE_BYTES
        )
    except OSError as e:
        raise RigError(
            f"{out_dir / records.RECORD_FILE}: cannot write the record ({e.strerror or e}); the run did not start"
        ) from None
    return ctx


class _Stages:
    """Each step of finishing a run may fail (a full disk, a bug) without losing the steps after it: the failure is
    recorded and makes the outcome ERROR, and the record is still written."""

    def __init__(self, record: RunRecord) -> None:
        self.record = record
        self.errors: list[str] = []
        self.os_error = False  # a step failed on the disk or the OS (the bench's), not by a bug (the rig's)

    def run(self, what: str, fn: Callable[[], Any], default: Any = None) -> Any:
        try:
            return fn()
        except Exception as e:  # noqa: BLE001 - recorded below, never lost
            self.os_error = self.os_error or isinstance(e, OSError)
            self.errors.append(f"{what}: {type(e).__name__}: {e}")
            if self.record.finish_errors is None:
                self.record.finish_errors = []
            self.record.finish_errors.append(
                {"stage": what, "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc(limit=4)}
            )
            return default


def _checked(hook: Callable[[], Any], kind: type) -> Any:
    """A backend hook's value, refused (TypeError, recorded as a finish error) unless it is a ``kind``."""
    value = hook()
    if not isinstance(value, kind):
        raise TypeError(f"{hook.__qualname__}() returned {type(value).__name__}, expected a {kind.__name__}")
    return value


def _finish(ctx: RunContext) -> RunResult:
    """Outcome, metrics and every writer's files, then the final record.json."""
    assert ctx.result is not None
    stages = _Stages(ctx.record)
    rows = ctx.result.rows
    last_tick = int(ctx.buffers.tick[rows - 1]) if (ctx.buffers is not None and rows) else None
    last_t = last_tick * ctx.plan.period_s if last_tick is not None else None
    if ctx.backend is not None:  # again: counters and link state as they ended
        _describe_backend(ctx.record, ctx.backend, stages)
    for t, msg in ctx.result.events:
        ctx.event("safe-stop", msg, t)
    if ctx.backend is not None:
        ctx.record.safe_stop = _safe_stop(ctx.backend, stages, last_tick)
    outcome, reason = _judge(ctx, stages, last_t)
    outcome, reason = _with_stage_errors(outcome, reason, stages.errors)
    ctx.outcome = outcome
    ctx.event("done" if outcome in FINISHED else "fault", f"outcome {outcome}: {reason}", last_t)
    artifacts = _write_files(ctx, stages)
    outcome, reason = _with_stage_errors(outcome, reason, stages.errors)
    record = ctx.record
    if stages.errors and outcome == Outcome.ERROR and record.ended_by in (EndedBy.CRITERIA, EndedBy.INTERLOCK):
        record.ended_by = EndedBy.BENCH if stages.os_error else EndedBy.RIG  # the record could not be completed
    record.outcome = outcome
    record.outcome_reason = reason
    record.ended_utc = records.utc_now()
    record.events = ctx.events
    record.artifacts = artifacts + [records.RECORD_FILE]
    return _write_final_record(ctx)


def _describe_backend(record: RunRecord, backend: Backend, stages: _Stages) -> None:
    record.backend = stages.run("describe the backend", backend.describe, record.backend)
    record.add_sections(
        stages.run("the backend's record sections", lambda: _checked(backend.record_sections, dict), {})
    )


def _safe_stop(backend: Backend, stages: _Stages, last_tick: int | None) -> dict[str, Any]:
    """The record's ``safe_stop``: the command left on the valve (V), whether it was sent, after which tick."""
    return {
        "command_v": backend.safe_command(),
        "sent": backend.safe_command_sent,
        "after_tick": last_tick,
        "device_applies_v": stages.run("read back the device's command", backend.observed_command_v),
    }


def _judge(ctx: RunContext, stages: _Stages, last_t: float | None) -> tuple[Outcome, str]:
    """How the run ended (an error, an abort), else what its criteria say; the signals, metrics, measurements and
    loop figures go into the record on the way."""
    plan, record, result = ctx.plan, ctx.record, ctx.result
    assert result is not None
    err = result.error
    outcome, reason, state, record.ended_by = classify(err)
    ctx.event(
        state, reason if err is None else (f"aborted: {reason}" if outcome == Outcome.ABORTED else reason), last_t
    )
    buf, rows = ctx.buffers, result.rows
    if buf is not None:
        cols = stages.run("collect the signals", lambda: ctx.layout.columns(buf, 0, rows))
        if cols is not None:
            ctx.columns, ctx.timing = cols
    values = {}
    if rows and ctx.columns:
        values = stages.run(
            "compute the metrics", lambda: compute_metrics(ctx.columns, ctx.timing, plan, result, rows, ctx.wall_s), {}
        )
    measurements = evaluate_criteria(plan.spec.criteria, values.get("all", {})) if values else []
    if ctx.backend is not None and rows:
        # the backend's own gate (replay: commands as recorded)
        measurements += stages.run(
            "the backend's measurements", functools.partial(_backend_measurements, ctx.backend), []
        )
    if outcome is None:
        outcome, reason = criteria_outcome(measurements)
    timing = values.get("timing")
    if timing is not None:
        judged = outcome
        outcome, reason = timing_outcome(outcome, reason, timing)
        if outcome != judged:
            record.ended_by = EndedBy.BENCH  # the machine's timing decided it, not the unit under test
    if err is not None and not isinstance(err, (SafetyTrip, KeyboardInterrupt, Aborted)):
        record.error = {
            "type": type(err).__name__,
            "message": str(err),
            "traceback": "".join(traceback.format_exception(err)),
        }
    record.metrics = values.get("tracking", {})
    record.measurements = measurements
    record.loop = values.get("loop", {"ticks": rows, "ticks_planned": plan.n_ticks})
    record.loop["cpu_s"] = ctx.cpu_s  # CPU time of the control process (all its threads) during the loop
    if timing is not None:  # real time only: a lockstep run has no deadlines, and its record no timing section
        record.timing = timing
    return outcome, reason


def _backend_measurements(backend: Backend) -> list[Measurement]:
    return [Measurement.model_validate(m) for m in _checked(backend.measurements, list)]


def _write_files(ctx: RunContext, stages: _Stages) -> list[str]:
    """Every writer's files, then the backend's, then the buffers released; returns the files' names."""
    artifacts: list[str] = []
    for w in ctx.writers:
        artifacts += stages.run(f"write {type(w).__name__}", functools.partial(w.finish, ctx), [])
    backend, buf = ctx.backend, ctx.buffers
    if backend is not None:
        artifacts += [
            a for a in stages.run("list the backend's files", backend.artifacts, []) if (ctx.out_dir / a).exists()
        ]
    if buf is not None:
        stages.run("release the buffers", lambda: buf.release(unlink=True))
    return artifacts


def _write_final_record(ctx: RunContext) -> RunResult:
    """record.json, over the RUNNING one; a disk that filled during the run still takes it, in the room kept."""
    record, path = ctx.record, ctx.out_dir / records.RECORD_FILE
    try:
        try:
            records.write_json(path, record.to_json_dict())
        except OSError as e:
            if e.errno != errno.ENOSPC:
                raise
            # the disk filled during the run: the outcome says so, written over the room the RUNNING record kept
            outcome, reason = _with_stage_errors(record.outcome, record.outcome_reason, [f"write the record: {e}"])
            if outcome != record.outcome:
                record.ended_by = EndedBy.BENCH
            record.outcome, record.outcome_reason = outcome, reason
            records.write_json_over(path, record.to_json_dict())
    except OSError as e:
        raise RigError(
            f"{path}: cannot write the record ({e}); the run ended {record.outcome}: {record.outcome_reason}"
        ) from None
    return RunResult(record.outcome, record.outcome_reason, ctx.out_dir, record, record.to_json_dict())


def _with_stage_errors(outcome: Outcome, reason: str, errors: list[str]) -> tuple[Outcome, str]:
    """A run whose record could not be completed is an ERROR, whatever its criteria said (ABORTED stays)."""
    if not errors or reason.startswith("could not "):
        return outcome, reason
    first = errors[0] + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else "")
    if outcome == Outcome.ABORTED:
        return outcome, f"{reason}; could not {first}"
    return Outcome.ERROR, f"could not {first}; the run itself ended {outcome}: {reason}"
