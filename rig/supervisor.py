"""The supervisor: turns a validated profile into one run and one record, whatever happens.

States: idle -> configured -> armed -> running -> safe-stop -> done | fault. Every way out of ``running`` —
completion, an interlock trip, an exception, Ctrl-C or SIGTERM — goes through the same path: the safe command
(5.0 V) is written, the backend is closed, and ``record.json`` plus the signals are written with the outcome and
its reason. A ``record.json`` with outcome ``RUNNING`` is written before the loop starts, so even a run killed
outright leaves a trace of what it was.
"""

from __future__ import annotations

import contextlib
import platform
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

import numpy as np

from controllers import controller_class
from drivers import backend_class
from rig import metrics as M
from rig import records
from rig.errors import Aborted, InputError, RigError, SafetyTrip
from rig.loop import Buffers, Interlocks, LoopResult, run_loop, signal_columns
from rig.pacing import Lockstep, Realtime, realtime_setup, realtime_teardown
from rig.profile import Profile
from rig.reference import disturbance_x_m, evaluate
from rig.telemetry import RRD_FILE, LiveSender, Mode, write_recording
from rig.reference import period_s as ref_period_s

OUTCOME_EXIT = {"PASS": 0, "FAIL": 1, "ERROR": 3, "ABORTED": 3}
CONTROLLER_STATE_FILE = "controller_state.json"
PACKAGES = ("rig", "numpy", "scipy", "numba", "llvmlite", "pyarrow", "pydantic", "PyYAML")


@dataclass
class RunRequest:
    """One run: a profile and what the command line chose (None = the profile's own choice)."""

    profile: Profile
    controller: str | None = None
    backend: str | None = None  # None: the profile's backend.name, else sim
    seed: int | None = None
    out_dir: Path | None = None
    realtime: bool = False
    logs_root: Path = Path("logs")
    backend_options: dict[str, Any] = field(default_factory=dict)
    announce: Callable[[str], None] | None = None
    warm_start: Path | None = None  # an earlier run directory (overrides the profile's controller.warm_start)
    rerun: str = "save"  # telemetry mode: off, save, spawn, connect[=URL], serve (rig.telemetry)
    telemetry_debug: dict[str, Any] = field(default_factory=dict)  # tests: e.g. a slow sender


@dataclass
class RunResult:
    outcome: str
    reason: str
    out_dir: Path
    record: dict

    @property
    def exit_status(self) -> int:
        return OUTCOME_EXIT.get(self.outcome, 3)


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def default_run_dir(logs_root: Path, profile: str, controller: str) -> Path:
    return Path(logs_root) / f"{records.utc_stamp()}_{profile}_{controller}"


def prepare_out_dir(out_dir: Path) -> Path:
    """Create ``out_dir``; refuse (InputError) a non-empty directory that is not an earlier run's record."""
    out_dir = Path(out_dir)
    if out_dir.exists():
        if not out_dir.is_dir():
            raise InputError(f"--out {out_dir}: exists and is not a directory")
        if any(out_dir.iterdir()) and not (out_dir / records.RECORD_FILE).exists():
            raise InputError(f"--out {out_dir}: exists, is not empty and holds no record.json; "
                             "choose a new directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def load_warm_start(run_dir: Path, ctl_cls, params, period_s: float, reference) -> dict:
    """The learned state an earlier run saved, checked against this controller; raises InputError if unusable."""
    import json

    run_dir = Path(run_dir)
    path = run_dir / CONTROLLER_STATE_FILE
    if not path.is_file():
        raise InputError(f"--warm-start {run_dir}: no {CONTROLLER_STATE_FILE} there (only ARC and ARNNC runs "
                         "save one)")
    try:
        state = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"--warm-start {path}: not a readable JSON file ({e})") from None
    probe = ctl_cls(params, period_s, reference)
    if not hasattr(probe, "load_learned_state") or probe.learned_state() is None:
        raise InputError(f"--warm-start: controller {ctl_cls.name} learns nothing to start from; "
                         "use arc or arnnc")
    if not isinstance(state, dict):
        raise InputError(f"--warm-start {path}: expected a JSON object")
    try:
        probe.load_learned_state(state)
    except (ValueError, TypeError) as e:
        raise InputError(f"--warm-start {path}: cannot start {ctl_cls.name} from it: {e}") from None
    return state


@contextlib.contextmanager
def _sigterm_aborts():
    """Turn SIGTERM into :class:`Aborted` for the duration of a run (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Aborted(f"stopped by signal {signal.Signals(signum).name}")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _evaluate_criteria(criteria: dict, values: dict) -> list[dict]:
    out = []
    for name, lim in criteria.items():
        v = values.get(name)
        if v is None:
            status = "UNSET"
        else:
            ok = (lim.min is None or v >= lim.min) and (lim.max is None or v <= lim.max)
            status = "PASS" if ok else "FAIL"
        out.append({"name": name, "value": v, "min": lim.min, "max": lim.max, "outcome": status})
    return out


def _criteria_reason(meas: list[dict]) -> tuple[str, str]:
    failed = [m for m in meas if m["outcome"] != "PASS"]
    if not meas:
        return "PASS", "run completed; the profile sets no criteria"
    if not failed:
        return "PASS", f"all {len(meas)} criteria passed"
    parts = []
    for m in failed:
        if m["outcome"] == "UNSET":
            parts.append(f"{m['name']} not available")
        else:
            lim = " and ".join(s for s in (f">= {m['min']}" if m["min"] is not None else "",
                                           f"<= {m['max']}" if m["max"] is not None else "") if s)
            parts.append(f"{m['name']} = {m['value']:.4g}, expected {lim}")
    return "FAIL", "; ".join(parts)


def run(req: RunRequest) -> RunResult:
    """Run one profile to its record. Raises only :class:`InputError` for choices that cannot start a run."""
    prof = req.profile
    spec = prof.spec
    ctl_name = req.controller or spec.controller.name
    ctl_cls = controller_class(ctl_name)
    be_section = dict(spec.backend)
    be_name = req.backend or be_section.get("name") or "sim"
    be_section.pop("name", None)
    be_options = {**be_section, **req.backend_options}
    be_cls = backend_class(be_name)
    be_cls.check_options(prof, be_options)
    seed = spec.seed if req.seed is None else int(req.seed)
    period_s = spec.period_s
    n_ticks = int(round(spec.duration_s / period_s)) + 1  # t = 0 .. duration_s inclusive
    t_all = np.arange(n_ticks) * period_s
    refs = np.ascontiguousarray(evaluate(spec.reference, t_all))
    dist = disturbance_x_m(spec.disturbances, t_all)
    params = prof.params_for(ctl_name)
    tmode = Mode.parse(req.rerun)
    warm_dir = req.warm_start or (Path(spec.controller.warm_start) if spec.controller.warm_start else None)
    warm = load_warm_start(warm_dir, ctl_cls, params, period_s, spec.reference) if warm_dir else None

    out_dir = prepare_out_dir(req.out_dir or default_run_dir(req.logs_root, spec.name, ctl_name))
    events: list[dict] = []

    sender: LiveSender | None = None

    def event(state: str, msg: str, t_s: float | None = None) -> None:
        events.append({"t_s": t_s, "state": state, "message": msg})
        if sender is not None:
            sender.event(events[-1])

    record: dict[str, Any] = {
        "outcome": "RUNNING",
        "outcome_reason": "the run has not finished (a record left like this means the process was killed)",
        "profile": {"name": spec.name, "source": prof.source, "sha256": prof.sha256,
                    "overrides": list(prof.overrides), "loaded": spec.model_dump(mode="json")},
        "controller": {"name": ctl_name, "params": params.model_dump()},
        "backend": {"name": be_name},
        "seed": seed,
        "started_utc": records.utc_now(),
        "ended_utc": None,
        "realtime": bool(req.realtime),
        "versions": package_versions(),
        "host": {"platform": platform.platform(), "machine": platform.machine()},
    }
    event("idle", f"profile {spec.name} from {prof.source}")
    records.write_json(out_dir / records.RECORD_FILE, record)

    backend = None
    controller = None
    result = None
    rt = None
    wall_s = 0.0
    cpu_s = None
    buf = None
    try:
        with _sigterm_aborts():
            ctl_cls.warm_up()  # compile or load the kernels now, not in the first tick
            be_cls.warm_up()
            x0_m = float(refs[0, 0])
            native = be_cls.injects_sensor_disturbance  # else the loop adds the disturbance in software
            backend = be_cls.create(prof, seed=seed, n_ticks=n_ticks, dist_x_m=dist if native else None,
                                    x0_m=x0_m, options=be_options, run_dir=out_dir, realtime=req.realtime)
            record["backend"] = backend.describe()
            controller = ctl_cls(params, period_s, spec.reference)
            record["controller"] = controller.describe()
            event("configured", f"controller {ctl_name}, backend {be_name}, seed {seed}, {n_ticks} ticks")
            live = req.realtime and tmode.name != "off"
            buf = Buffers.allocate(n_ticks, len(ctl_cls.diagnostic_names), len(backend.truth_names), shared=live)
            if live:
                sender = LiveSender(out_dir / RRD_FILE, tmode, out_dir.name, buf, refs, dist, period_s,
                                    ctl_cls.diagnostic_names, backend.truth_names, **req.telemetry_debug)
                if not sender.start(announce=req.announce or _stderr):
                    record["telemetry_notes"] = sender.notes
                    sender.finish(0, timeout_s=5.0)
                    sender = None
                else:
                    for ev in events:
                        sender.event(ev)
            backend.open()
            controller.reset()
            if warm is not None:
                controller.load_learned_state(warm)
                record["controller"]["warm_start"] = {"from": str(warm_dir), "theta": warm.get("theta")}
                event("configured", f"warm start from {warm_dir}")
            backend.arm()
            event("armed", "backend armed")
            limits = Interlocks(spec.safety.x_limit_m, spec.safety.p_min_pa, spec.safety.p_max_pa,
                                spec.safety.max_missed_ticks, spec.safety.max_late_s)
            pacer = Realtime(period_s) if req.realtime else Lockstep(period_s)
            if req.realtime:
                rt = realtime_setup(announce=req.announce)
                record["realtime_settings"] = {"sched_fifo": rt.sched_fifo, "affinity_cpu": rt.affinity_cpu,
                                               "timer_slack_ns": rt.timer_slack_ns, "notes": rt.notes}
            event("running", "loop started", 0.0)
            w0 = time.perf_counter()
            c0 = time.process_time()
            result = run_loop(backend, controller, refs,
                              None if backend.injects_sensor_disturbance else dist,
                              n_ticks, period_s, pacer, limits, buf)
            wall_s = time.perf_counter() - w0
            cpu_s = time.process_time() - c0
            if rt is not None:
                realtime_teardown(rt)
                rt = None
    except BaseException as e:  # noqa: BLE001 - setup failures end in the record too
        result = result or LoopResult(error=e)
        if result.error is None:
            result.error = e
    finally:
        if rt is not None:
            realtime_teardown(rt)
        if backend is not None:
            try:
                backend.close()  # disarm writes the safe command first
            except BaseException as e:  # noqa: BLE001
                event("fault", f"closing the backend failed: {e!r}")

    if backend is not None:
        record["backend"] = backend.describe()  # again: counters and link state as they ended
        if "replay" in record["backend"]:
            record["replay"] = record["backend"]["replay"]
    rows = result.rows if result else 0
    last_t = float(buf.tick[rows - 1] * period_s) if (buf is not None and rows) else None
    for t, msg in (result.events if result else []):
        event("safe-stop", msg, t)

    # outcome --------------------------------------------------------------------------------------------------
    err = result.error if result else None
    if err is None:
        event("safe-stop", "loop finished; safe command written", last_t)
    elif isinstance(err, SafetyTrip):
        event("fault", str(err), last_t)
    elif isinstance(err, (KeyboardInterrupt, Aborted)):
        event("fault", f"aborted: {err or 'Ctrl-C'}", last_t)
    else:
        event("fault", f"{type(err).__name__}: {err}", last_t)

    cols, timing = signal_columns(buf, 0, rows, period_s, refs, dist, ctl_cls.diagnostic_names,
                                  backend.truth_names if backend is not None else ()) if buf is not None else ({}, {})
    values = _metrics(cols, timing, spec, result, rows, wall_s, period_s) if rows else {}
    measurements = _evaluate_criteria(spec.criteria, values.get("all", {})) if values else []
    if err is None:
        outcome, reason = _criteria_reason(measurements)
    elif isinstance(err, SafetyTrip):
        outcome, reason = "ERROR", str(err)
    elif isinstance(err, (KeyboardInterrupt, Aborted)):
        outcome, reason = "ABORTED", str(err) or "interrupted (Ctrl-C)"
    elif isinstance(err, RigError):
        outcome, reason = "ERROR", str(err)
    else:
        outcome, reason = "ERROR", f"{type(err).__name__}: {err}"
    if err is not None and not isinstance(err, (SafetyTrip, KeyboardInterrupt, Aborted)):
        record["error"] = {"type": type(err).__name__, "message": str(err),
                           "traceback": "".join(traceback.format_exception(err))}
    event("done" if outcome in ("PASS", "FAIL") else "fault", f"outcome {outcome}: {reason}", last_t)

    record["outcome"] = outcome
    record["outcome_reason"] = reason
    record["ended_utc"] = records.utc_now()
    record["metrics"] = values.get("tracking", {})
    record["measurements"] = measurements
    record["loop"] = values.get("loop", {"ticks": rows, "ticks_planned": n_ticks})
    record["loop"]["cpu_s"] = cpu_s  # CPU time of the control process (all its threads) during the loop
    record["events"] = events
    artifacts = []
    learned = controller.learned_state() if controller is not None and hasattr(controller, "learned_state") else None
    if learned is not None:
        learned["run"] = {"profile": spec.name, "seed": seed, "ticks": rows, "outcome": outcome}
        records.write_json(out_dir / CONTROLLER_STATE_FILE, learned)
        artifacts.append(CONTROLLER_STATE_FILE)
    if cols:
        records.write_parquet(out_dir / records.SIGNALS_FILE, cols,
                              {"rig.profile": spec.name, "rig.controller": ctl_name, "rig.seed": str(seed)})
        records.write_parquet(out_dir / records.TIMING_FILE, timing)
        artifacts += [records.SIGNALS_FILE, records.TIMING_FILE]
    if (out_dir / "bus.log").exists():
        artifacts.append("bus.log")
    if tmode.name != "off" and buf is not None:
        record["telemetry"] = _telemetry(tmode, out_dir, buf, rows, period_s, refs, dist, ctl_cls, backend, events,
                                         sender, req)
        if (out_dir / RRD_FILE).exists():
            artifacts.append(RRD_FILE)
    if buf is not None:
        buf.release(unlink=True)
    record["artifacts"] = artifacts + [records.RECORD_FILE]
    records.write_json(out_dir / records.RECORD_FILE, record)
    return RunResult(outcome, reason, out_dir, record)


def _telemetry(tmode, out_dir, buf, rows, period_s, refs, dist, ctl_cls, backend, events, sender, req) -> dict:
    """Finish the live sender, or send the whole run now; never raises (telemetry must not fail a run)."""
    truth_names = backend.truth_names if backend is not None else ()

    def columns_fn(a, b):
        return signal_columns(buf, a, b, period_s, refs, dist, ctl_cls.diagnostic_names, truth_names)

    notes = []
    try:
        if sender is not None:
            report = sender.finish(rows)
            if report is not None and report.get("rrd") and report["rows_sent"] + report["rows_dropped"] >= rows:
                return report
            notes.append("the live sender did not finish; the recording was written again after the run")
            notes += (report or {}).get("notes", [])
        rep = write_recording(out_dir / RRD_FILE, tmode if sender is None else Mode("save"), out_dir.name, buf,
                              rows, columns_fn, period_s, events, req.announce or _stderr)
        rep.notes = notes + rep.notes
        return rep.as_dict()
    except Exception as e:  # noqa: BLE001 - the run's record and signals are already safe on disk
        return {"mode": tmode.name, "error": f"{type(e).__name__}: {e}", "notes": notes}


def _stderr(msg: str) -> None:
    print(f"rig: {msg}", file=sys.stderr)


def _metrics(cols: dict, timing: dict, spec, result, rows: int, wall_s: float, period_s: float) -> dict:
    amp = spec.reference.amplitude_m
    t = cols["t_s"]
    roll = spec.metrics.convergence_window_s or max(M.ROLLING_WINDOW_S, ref_period_s(spec.reference))
    tracking = M.tracking_metrics(t, cols["s1_mm"] / 1e3, spec.metrics.window_s, amp, spec.duration_s,
                                  rolling_s=roll)
    if "true_s1_mm" in cols:
        tracking.update(M.tracking_metrics(t, cols["true_s1_mm"] / 1e3, spec.metrics.window_s, amp,
                                           spec.duration_s, prefix="true_", rolling_s=roll))
    tracking["convergence_window_s"] = roll
    late_ns = timing["late_us"] * 1e3
    work_ns = timing["work_us"] * 1e3
    sim_s = rows * period_s
    loop = {
        "ticks": rows,
        "ticks_planned": int(round(spec.duration_s / period_s)) + 1,
        "period_s": period_s,
        "rate_hz": (rows / wall_s) if wall_s > 0 else None,
        "wall_s": wall_s,
        "speed_factor": (sim_s / wall_s) if wall_s > 0 else None,
        "missed": int(result.missed) if result else 0,
        "late_p50_us": M.percentile_us(late_ns, 50),
        "late_p99_us": M.percentile_us(late_ns, 99),
        "late_p999_us": M.percentile_us(late_ns, 99.9),
        "late_max_us": (float(np.max(late_ns)) / 1e3) if rows else None,
        "work_p50_us": M.percentile_us(work_ns, 50),
        "work_p99_us": M.percentile_us(work_ns, 99),
        "work_max_us": (float(np.max(work_ns)) / 1e3) if rows else None,
    }
    u = cols["u_v"]
    window = M.in_window(t, spec.duration_s, spec.metrics.window_s)
    all_values = dict(tracking)
    # valve activity: rms of the command about the centre, over the metric window
    all_values["du_rms_v"] = float(np.sqrt(np.mean((u[window] - 5.0) ** 2))) if np.any(window) else None
    all_values["missed_ticks"] = loop["missed"]
    all_values["late_p99_us"] = loop["late_p99_us"]
    all_values["work_p99_us"] = loop["work_p99_us"]
    tracking["du_rms_v"] = all_values["du_rms_v"]
    return {"tracking": tracking, "loop": loop, "all": all_values}
