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
import json
import os
import platform
import shutil
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from rig import metrics as M
from rig import records
from rig.buffers import Buffers, signal_columns
from rig.controllers import controller_class
from rig.controllers.base import Controller, ControllerParams, LearningController, Trajectory
from rig.drivers import backend_class
from rig.drivers.base import Backend, RunSetup
from rig.errors import Aborted, InputError, RigError, SafetyTrip
from rig.journal import JOURNAL_FILE, process_identity, recover, still_running
from rig.loop import Interlocks, LoopResult, run_loop
from rig.pacing import Lockstep, Realtime, RealtimeSettings, realtime_setup, realtime_teardown
from rig.profile import Profile
from rig.provenance import git_state
from rig.reference import amplitude_m, disturbance_x_m, evaluate, load_force, trajectory
from rig.reference import period_s as ref_period_s
from rig.signals import held, interruptible
from rig.telemetry import RRD_FILE, Mode
from rig.writers import CONTROLLER_STATE_FILE, WRITERS, RunContext

OUTCOME_EXIT = {"PASS": 0, "FAIL": 1, "ERROR": 3, "ABORTED": 3}
PACKAGES = (
    "rig",
    "numpy",
    "scipy",
    "numba",
    "llvmlite",
    "pyarrow",
    "pydantic",
    "PyYAML",
    "python-can",
    "cantools",
    "rerun-sdk",
)

Announce = Callable[[str], None]


def _stderr(msg: str) -> None:
    print(f"rig: {msg}", file=sys.stderr)


@dataclass
class RunRequest:
    """One run as asked for: a profile and what the command line chose (None = the profile's own choice)."""

    profile: Profile
    controller: str | None = None
    backend: str | None = None  # None: the profile's backend.name; else socketcan if CAN options are given, else sim
    seed: int | None = None
    out_dir: Path | None = None
    realtime: bool = False
    logs_root: Path = Path("logs")
    backend_options: dict[str, Any] = field(default_factory=dict)
    announce: Announce | None = None
    warm_start: Path | None = None  # an earlier run directory (overrides the profile's controller.warm_start)
    rerun: str = "save"  # telemetry mode: off, save, spawn, connect[=URL], serve (rig.telemetry)
    telemetry_debug: dict[str, Any] = field(default_factory=dict)  # tests: e.g. a slow sender
    overwrite: bool = False  # replace an earlier run in out_dir (its files are removed first)


@dataclass(frozen=True)
class RunPlan:
    """Every choice of one run, resolved and checked (:func:`plan_run`)."""

    profile: Profile
    controller_name: str
    controller_cls: type[Controller]
    params: ControllerParams
    backend_name: str
    backend_cls: type[Backend]
    setup: RunSetup  # run_dir is set when the session starts
    seed: int
    period_s: float
    n_ticks: int
    refs: np.ndarray  # (n_ticks, 4): x, v, a, j of the reference at every tick
    dist_x_m: np.ndarray  # (n_ticks,): the sensor disturbance of every tick (m)
    load: np.ndarray | None  # (n_ticks, 2): load force (N) and spring stiffness (N/m) of every tick; None: no load
    trajectory: Trajectory
    telemetry: Mode
    warm_state: dict | None
    warm_dir: Path | None
    out_dir: Path
    realtime: bool
    announce: Announce
    telemetry_debug: dict[str, Any]

    @property
    def spec(self):
        return self.profile.spec


@dataclass
class RunResult:
    outcome: str
    reason: str
    out_dir: Path
    record: dict
    #: SIGINT / SIGTERM that arrived while the safe state was reached or the record written: the run's record is
    #: complete, and the caller should stop as if interrupted now (a suite stops, the CLI exits 3)
    held_signals: list[str] = field(default_factory=list)

    @property
    def exit_status(self) -> int:
        return OUTCOME_EXIT.get(self.outcome, 3)


# ---------------------------------------------------------------------------------------------------------------
# plan


def package_versions() -> dict[str, Any]:
    """The versions of Python and of the packages a record names, and, from a git checkout, ``rig_commit`` and
    ``rig_dirty`` (looked up once per process: ~1 ms each)."""
    return dict(_package_versions())


@functools.lru_cache(maxsize=1)
def _package_versions() -> tuple[tuple[str, Any], ...]:
    out: list[tuple[str, Any]] = [("python", platform.python_version())]
    for name in PACKAGES:
        try:
            out.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            out.append((name, "not installed"))
    git = git_state()
    if git is not None:
        out += [("rig_commit", git["commit"]), ("rig_dirty", git["dirty"])]
    return tuple(out)


def default_run_dir(logs_root: Path, profile: str, controller: str) -> Path:
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in controller)
    return Path(logs_root) / f"{records.utc_stamp()}_{profile}_{safe}"


#: the files the supervisor and its writers may leave in a run directory; an --overwrite removes these and the files
#: the earlier record lists among its artefacts (a backend's own, such as bus.log), and nothing else
RUN_FILES = (
    records.RECORD_FILE,
    records.SIGNALS_FILE,
    records.TIMING_FILE,
    CONTROLLER_STATE_FILE,
    RRD_FILE,
    JOURNAL_FILE,
)


def check_out_dir(out_dir: Path, overwrite: bool = False) -> Path:
    """Refuse (InputError) an ``--out`` that is a file, lies under a file, is a non-empty directory holding no
    earlier run, or holds an earlier run and ``overwrite`` is not set."""
    out_dir = Path(out_dir)
    first = next((p for p in (out_dir, *out_dir.absolute().parents) if p.exists()), None)
    if first is not None and first != out_dir and not first.is_dir():
        raise InputError(f"--out {out_dir}: cannot be created, {first} is a file")
    if out_dir.exists():
        if not out_dir.is_dir():
            raise InputError(f"--out {out_dir}: exists and is not a directory")
        if any(out_dir.iterdir()) and not (out_dir / records.RECORD_FILE).exists():
            raise InputError(f"--out {out_dir}: exists, is not empty and holds no record.json; choose a new directory")
        if (out_dir / records.RECORD_FILE).exists():
            try:
                old = records.read_record(out_dir)
            except InputError:
                old = None
            # a live run is never replaced, whatever --overwrite says: its process would write over ours
            if isinstance(old, dict) and old.get("outcome") == "RUNNING" and still_running(old):
                raise InputError(
                    f"--out {out_dir}: a run is still going there (process {old['process']['pid']}); "
                    "choose a new directory"
                )
            if overwrite:
                return out_dir
            try:
                recover(out_dir)  # a run whose process died: complete its record first
                old = records.read_record(out_dir)
                what = f"outcome {old.get('outcome')}, started {old.get('started_utc')}"
            except InputError:
                what = "an unreadable record.json"
            raise InputError(
                f"--out {out_dir}: holds an earlier run ({what}); choose a new directory, or --overwrite to replace it"
            )
    return out_dir


def _clear_earlier_run(out_dir: Path) -> list[str]:
    """Remove the files an earlier run left in ``out_dir`` (only the rig's own); returns their names."""
    removed = []
    try:
        listed = [a for a in records.read_record(out_dir).get("artifacts") or [] if isinstance(a, str)]
    except InputError:
        listed = []
    names = dict.fromkeys([*RUN_FILES, *(a for a in listed if a and Path(a).name == a and not a.startswith("."))])
    for name in names:
        p = out_dir / name
        if p.is_file():
            p.unlink()
            removed.append(name)
    for tmp in out_dir.glob(".*.tmp"):  # a write cut short
        tmp.unlink()
    return removed


def load_warm_start(
    run_dir: Path, ctl_cls: type[Controller], params: ControllerParams, period_s: float, traj: Trajectory
) -> dict:
    """The learned state an earlier run saved, checked against this controller; raises InputError if unusable."""
    run_dir = Path(run_dir)
    path = run_dir / CONTROLLER_STATE_FILE
    if not path.is_file():
        raise InputError(
            f"--warm-start {run_dir}: no {CONTROLLER_STATE_FILE} there (only controllers that "
            "learn, such as arc and arnnc, save one)"
        )
    try:
        state = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"--warm-start {path}: not a readable JSON file ({e})") from None
    probe = ctl_cls(params, period_s, traj)
    if not isinstance(probe, LearningController) or probe.learned_state() is None:
        raise InputError(f"--warm-start: controller {ctl_cls.name} learns nothing to start from; use arc or arnnc")
    if not isinstance(state, dict):
        raise InputError(f"--warm-start {path}: expected a JSON object")
    try:
        probe.load_learned_state(state)
    except (ValueError, TypeError) as e:
        raise InputError(f"--warm-start {path}: cannot start {ctl_cls.name} from it: {e}") from None
    return state


#: bytes per tick on disk, upper bounds from measured runs: signals.parquet holds ~130 B/tick compressed (8 B per
#: column uncompressed), run.rrd ~550 B/tick; a backend adds its own (Backend.disk_bytes_per_tick)
RRD_BYTES_PER_TICK = 600


def _available_memory_bytes() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def estimate_resources(
    n_ticks: int, n_diag: int, n_truth: int, telemetry: bool, backend_bytes_per_tick: int = 0
) -> tuple[int, int]:
    """(memory, disk) in bytes that a run of ``n_ticks`` needs: the per-tick buffers, the columns built from them
    and the arrays prepared before the loop; the record's files at their uncompressed size."""
    n_cols = 12 + n_diag + n_truth + 1
    memory = Buffers.nbytes(n_ticks, n_diag, n_truth) + n_ticks * 8 * (n_cols + 4 + 1 + 3 + 3)
    disk = n_ticks * (8 * n_cols + 24) + (n_ticks * RRD_BYTES_PER_TICK if telemetry else 0)
    disk += n_ticks * backend_bytes_per_tick
    return memory, disk


def _mb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e9 else f"{n / 1e6:.0f} MB"


def check_resources(plan: RunPlan) -> None:
    """Refuse (InputError) a run that cannot fit in memory or on the disk of its run directory."""
    memory, disk = estimate_resources(
        plan.n_ticks,
        len(plan.controller_cls.diagnostic_names),
        len(plan.backend_cls.truth_names),
        plan.telemetry.name != "off",
        plan.backend_cls.disk_bytes_per_tick,
    )
    avail = _available_memory_bytes()
    hint = "shorten duration_s or split the run"
    if avail is not None and memory > 0.8 * avail:
        raise InputError(
            f"duration_s {plan.spec.duration_s:g}: {plan.n_ticks} ticks need about {_mb(memory)} of memory, "
            f"{_mb(avail)} is available; {hint}"
        )
    where = next((p for p in (plan.out_dir, *plan.out_dir.absolute().parents) if p.exists()), None)
    if where is not None:
        free = shutil.disk_usage(where).free
        if disk > free:
            raise InputError(
                f"--out {plan.out_dir}: the run writes up to {_mb(disk)}, {_mb(free)} is free on {where}; "
                f"{hint}, choose another disk{' or --rerun off' if plan.telemetry.name != 'off' else ''}"
            )


def resolve_backend_name(req: RunRequest) -> str:
    """--backend, else the profile's ``backend.name``, else ``socketcan`` when CAN options are given, else ``sim``."""
    named = req.backend or req.profile.spec.backend.get("name")
    if named:
        return str(named)
    return "socketcan" if req.backend_options else "sim"


def plan_run(req: RunRequest) -> RunPlan:
    """Resolve every choice of the run once; raises :class:`InputError` for choices that cannot start a run."""
    prof = req.profile
    spec = prof.spec
    for what, value in (("--controller", req.controller), ("--backend", req.backend)):
        if value is not None and not str(value).strip():
            raise InputError(f"{what}: an empty name; give one from rig list, or leave the option out")
    ctl_name = req.controller or spec.controller.name
    ctl_cls = controller_class(ctl_name)
    be_name = resolve_backend_name(req)
    be_cls = backend_class(be_name)
    be_options = {k: v for k, v in spec.backend.items() if k != "name"}
    be_options.update(req.backend_options)
    if req.seed is not None and req.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {req.seed}")
    seed = spec.seed if req.seed is None else int(req.seed)
    period_s = spec.period_s
    n_ticks = int(round(spec.duration_s / period_s)) + 1  # t = 0 .. duration_s inclusive
    t_all = np.arange(n_ticks) * period_s
    refs = np.ascontiguousarray(evaluate(spec.reference, t_all))
    dist = disturbance_x_m(spec.disturbances, t_all)
    load = load_force(spec.disturbances, t_all)
    setup = RunSetup(
        plant=prof.plant,
        period_s=period_s,
        n_ticks=n_ticks,
        seed=seed,
        x0_m=float(refs[0, 0]),
        dist_x_m=dist,
        options=be_options,
        realtime=bool(req.realtime),
        load_force_n=None if load is None else load[0],
        load_stiffness_n_m=None if load is None else load[1],
    )
    if setup.has_load and not be_cls.applies_load_forces:
        kinds = sorted({d.kind for d in spec.disturbances if d.kind in ("force_step", "force_sine", "spring")})
        raise InputError(
            f"{prof.source}: disturbances: backend {be_name} cannot apply load forces ({', '.join(kinds)}); "
            "they need a simulated plant (sim, or socketcan with --emulator)"
        )
    be_cls.check_options(setup)
    params = prof.params_for(ctl_name, ctl_cls)
    traj = trajectory(spec.reference, spec.duration_s)
    tmode = Mode.parse(req.rerun)
    warm_dir = req.warm_start or (Path(spec.controller.warm_start) if spec.controller.warm_start else None)
    warm = load_warm_start(warm_dir, ctl_cls, params, period_s, traj) if warm_dir else None
    out_dir = check_out_dir(req.out_dir or default_run_dir(req.logs_root, spec.name, ctl_name), req.overwrite)
    plan = RunPlan(
        profile=prof,
        controller_name=ctl_name,
        controller_cls=ctl_cls,
        params=params,
        backend_name=be_name,
        backend_cls=be_cls,
        setup=setup,
        seed=seed,
        period_s=period_s,
        n_ticks=n_ticks,
        refs=refs,
        dist_x_m=dist,
        load=None if load is None else np.column_stack(load),
        trajectory=traj,
        telemetry=tmode,
        warm_state=warm,
        warm_dir=warm_dir,
        out_dir=out_dir,
        realtime=bool(req.realtime),
        announce=req.announce or _stderr,
        telemetry_debug=dict(req.telemetry_debug),
    )
    check_resources(plan)
    return plan


# ---------------------------------------------------------------------------------------------------------------
# session


class Session:
    """Owns the backend and the controller of one run; leaving the block always closes the backend, whose
    ``disarm`` writes the safe command (valve centred) first.

    ``with Session(ctx) as s: s.run()`` — setup failures raise out of the block after the backend is closed; the
    loop's own failures come back as data in :class:`~rig.loop.LoopResult`.
    """

    def __init__(self, ctx: RunContext) -> None:
        self.ctx = ctx
        self.plan: RunPlan = ctx.plan
        self.backend: Backend | None = None
        self.controller: Controller | None = None
        self._rt: RealtimeSettings | None = None

    def __enter__(self) -> Session:
        ctx, plan = self.ctx, self.plan
        plan.controller_cls.warm_up()  # compile or load the kernels now, not in the first tick
        plan.backend_cls.warm_up()
        backend = plan.backend_cls.create(plan.setup)
        self.backend = ctx.backend = backend
        ctx.record["backend"] = backend.describe()
        controller = plan.controller_cls(plan.params, plan.period_s, plan.trajectory)
        self.controller = ctx.controller = controller
        ctx.record["controller"] = controller.describe()
        ctx.event(
            "configured",
            f"controller {plan.controller_name}, backend {plan.backend_name}, seed {plan.seed}, {plan.n_ticks} ticks",
        )
        ctx.buffers = Buffers.allocate(
            plan.n_ticks, len(controller.diagnostic_names), len(backend.truth_names), shared=ctx.wants_shared_buffers()
        )
        return self

    def run(self) -> LoopResult:
        """Open, arm, start the writers, run the loop; returns how the loop ended."""
        ctx, plan = self.ctx, self.plan
        backend, controller = self.backend, self.controller
        assert backend is not None and controller is not None and ctx.buffers is not None
        for w in ctx.writers:
            w.start(ctx)
        backend.open()
        controller.reset()
        if plan.warm_state is not None:
            assert isinstance(controller, LearningController)
            controller.load_learned_state(plan.warm_state)
            ctx.record["controller"]["warm_start"] = {"from": str(plan.warm_dir), "theta": plan.warm_state.get("theta")}
            ctx.event("configured", f"warm start from {plan.warm_dir}")
        backend.arm()
        ctx.event("armed", "backend armed")
        safety = plan.spec.safety
        limits = Interlocks(
            safety.x_limit_m, safety.p_min_pa, safety.p_max_pa, safety.max_missed_ticks, safety.max_late_s
        )
        pacer = Realtime(plan.period_s) if plan.realtime else Lockstep(plan.period_s)
        if plan.realtime:
            self._rt = rt = realtime_setup(announce=plan.announce)
            ctx.record["realtime_settings"] = {
                "sched_fifo": rt.sched_fifo,
                "affinity_cpu": rt.affinity_cpu,
                "timer_slack_ns": rt.timer_slack_ns,
                "notes": rt.notes,
            }
        ctx.event("running", "loop started", 0.0)
        w0 = time.perf_counter()
        c0 = time.process_time()
        try:
            return run_loop(
                backend,
                controller,
                plan.refs,
                None if backend.injects_sensor_disturbance else plan.dist_x_m,
                plan.n_ticks,
                plan.period_s,
                pacer,
                limits,
                ctx.buffers,
            )
        finally:
            ctx.wall_s = time.perf_counter() - w0
            ctx.cpu_s = time.process_time() - c0
            self._teardown_realtime()

    def _teardown_realtime(self) -> None:
        if self._rt is not None:
            realtime_teardown(self._rt)
            self._rt = None

    def __exit__(self, *exc: object) -> None:
        with held() as h:  # a second Ctrl-C must not cut the safe command short
            self._teardown_realtime()
            if self.backend is not None:
                try:
                    self.backend.close()  # disarm writes the safe command first
                except BaseException as e:  # noqa: BLE001 - the record must still be written
                    self.ctx.event("fault", f"closing the backend failed: {e!r}")
        self.ctx.held_signals += h.names


# ---------------------------------------------------------------------------------------------------------------
# outcome


def classify(err: BaseException | None) -> tuple[str | None, str, str]:
    """How a run ended: (outcome or None when the criteria decide, reason, the event's state).

    None: the loop ran to its end (PASS or FAIL by the criteria). A safety trip or any error of the rig: ERROR with
    its message. Ctrl-C or a signal: ABORTED. Anything else is a bug somewhere: ERROR with the exception's type.
    """
    if err is None:
        return None, "loop finished; safe command written", "safe-stop"
    if isinstance(err, (KeyboardInterrupt, Aborted)):
        return "ABORTED", str(err) or "interrupted (Ctrl-C)", "fault"
    if isinstance(err, RigError):
        return "ERROR", str(err), "fault"
    return "ERROR", f"{type(err).__name__}: {err}", "fault"


def evaluate_criteria(criteria: dict, values: dict) -> list[dict]:
    """Each criterion of the profile as a measurement: value, limits and PASS / FAIL / UNSET."""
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


def criteria_outcome(meas: list[dict]) -> tuple[str, str]:
    failed = [m for m in meas if m["outcome"] != "PASS"]
    if not meas:
        return "PASS", "run completed; the profile sets no criteria"
    if not failed:
        return "PASS", f"all {len(meas)} criteria passed"
    parts = []
    for m in failed:
        if m.get("detail"):
            parts.append(m["detail"])
        elif m["outcome"] == "UNSET":
            parts.append(f"{m['name']} not available")
        else:
            lim = " and ".join(
                s
                for s in (
                    f">= {m['min']}" if m["min"] is not None else "",
                    f"<= {m['max']}" if m["max"] is not None else "",
                )
                if s
            )
            parts.append(f"{m['name']} = {m['value']:.4g}, expected {lim}")
    return "FAIL", "; ".join(parts)


def compute_metrics(
    cols: dict, timing: dict, plan: RunPlan, result: LoopResult | None, rows: int, wall_s: float
) -> dict:
    """Tracking metrics (measured and, on sim, true position), loop timing, and the values criteria may limit."""
    spec = plan.spec
    period_s = plan.period_s
    amp = amplitude_m(spec.reference, plan.refs[:, 0])
    t = cols["t_s"]
    period = ref_period_s(spec.reference, spec.duration_s)  # None: aperiodic, the default window alone
    roll = spec.metrics.convergence_window_s or max(M.ROLLING_WINDOW_S, period or 0.0)
    roll = min(roll, spec.duration_s)  # a window longer than the run measures nothing
    tracking = M.tracking_metrics(t, cols["s1_mm"] / 1e3, spec.metrics.window_s, amp, spec.duration_s, rolling_s=roll)
    if "true_s1_mm" in cols:
        tracking.update(
            M.tracking_metrics(
                t, cols["true_s1_mm"] / 1e3, spec.metrics.window_s, amp, spec.duration_s, prefix="true_", rolling_s=roll
            )
        )
    tracking["convergence_window_s"] = roll
    late_ns = timing["late_us"] * 1e3
    work_ns = timing["work_us"] * 1e3
    sim_s = rows * period_s
    loop = {
        "ticks": rows,
        "ticks_planned": plan.n_ticks,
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
    # valve activity: rms of the command about the centre, over the metric window
    tracking["du_rms_v"] = float(np.sqrt(np.mean((u[window] - 5.0) ** 2))) if np.any(window) else None
    values = dict(tracking)
    values["missed_ticks"] = loop["missed"]
    values["late_p99_us"] = loop["late_p99_us"]
    values["work_p99_us"] = loop["work_p99_us"]
    return {"tracking": tracking, "loop": loop, "all": values}


# ---------------------------------------------------------------------------------------------------------------
# the run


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


def _finish(ctx: RunContext) -> RunResult:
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
