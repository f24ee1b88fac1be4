"""The plan of a run: every choice resolved once and checked before any directory exists.

Bad input raises :class:`~rig.core.errors.InputError` here.
"""

from __future__ import annotations

import functools
import json
import os
import platform
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from rig.controllers import controller_class
from rig.controllers.base import Controller, ControllerParams, LearningController, Trajectory
from rig.core import host
from rig.core.contract import LOOP_ENGINES
from rig.core.errors import InputError
from rig.core.naming import stamped_dir
from rig.core.provenance import git_state
from rig.core.uut import check_uut_text, uut_section
from rig.drivers import backend_class
from rig.drivers.base import Backend, RunSetup
from rig.profile.load import Profile
from rig.profile.reference import disturbance_x_m, evaluate, load_force, trajectory
from rig.profile.stations import Station
from rig.record import files as records
from rig.record.schema import Outcome, RunRecord, exit_status, signal_exit_status
from rig.run.buffers import Buffers
from rig.run.cpus import LoopSched
from rig.run.journal import JOURNAL_FILE, recover, still_running
from rig.run.layout import SignalLayout
from rig.run.loop import refusal
from rig.run.station import StationPlan, resolve_station, station_options
from rig.run.telemetry import RRD_FILE, Mode
from rig.run.writers import CONTROLLER_STATE_FILE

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
    backend: str | None = None  # None: the profile's backend.name; else can if CAN options are given, else sim
    seed: int | None = None
    out_dir: Path | None = None
    realtime: bool = False
    logs_root: Path = Path("logs")
    backend_options: dict[str, Any] = field(default_factory=dict)
    announce: Announce | None = None
    warm_start: Path | None = None  # an earlier run directory (overrides the profile's controller.warm_start)
    rerun: str = "save"  # telemetry mode: off, save, spawn, connect[=URL], serve (rig.run.telemetry)
    telemetry_debug: dict[str, Any] = field(default_factory=dict)  # tests: e.g. a slow sender
    overwrite: bool = False  # replace an earlier run in out_dir (its files are removed first)
    #: the station file the run is on: its backend options beneath ``backend_options``, what it declares about its
    #: plant (real or simulated, real time required), its declared start and its sensor offsets
    station: Station | None = None
    #: the live readout during a real-time run: "off", or "auto" (rewritten line on a terminal, else one a second)
    readout: str = "off"
    #: skip the station's declared start (``rig jog``: the jog is itself the move)
    skip_start: bool = False
    #: run a real plant even where SCHED_FIFO is refused or the kernel is not preemptible (--allow-unfit-platform)
    allow_unfit_platform: bool = False
    #: the unit under test's serial (--dut; None: the station's dut:, else none) and who runs it (--operator)
    dut: str | None = None
    operator: str | None = None
    #: False: no signals.parquet or timing.parquet (a campaign's ``keep: metrics`` runs: the metrics come from the
    #: rows in memory, and nothing would read the files); a real-time run keeps them whatever this says
    keep_signals: bool = True
    #: which loop runs the ticks (:data:`rig.run.loop.LOOP_ENGINES`; ``auto``: the compiled one wherever it serves)
    loop_engine: str = "auto"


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
    layout: SignalLayout  # the reference, disturbance and load of every tick, and the recorded columns
    trajectory: Trajectory
    telemetry: Mode
    warm_state: dict | None
    warm_dir: Path | None
    out_dir: Path
    realtime: bool
    announce: Announce
    telemetry_debug: dict[str, Any]
    bench: StationPlan | None = None
    readout: str = "off"
    #: the loop thread's CPU, priority and policy as the station names them (None: chosen at the start)
    loop_sched: LoopSched | None = None
    #: what this machine lacks for a real plant, said when the run starts (:func:`check_platform`)
    platform_warnings: tuple[str, ...] = ()
    #: the record's ``uut`` section: DUT serial, operator, station (:func:`resolve_uut`; every key, None if unnamed)
    uut: dict[str, Any] = field(default_factory=uut_section)
    #: write signals.parquet and timing.parquet (:attr:`RunRequest.keep_signals`; always on a real-time run)
    keep_signals: bool = True
    #: :attr:`RunRequest.loop_engine`, checked against the run (``compiled`` is refused in real time)
    loop_engine: str = "auto"

    @property
    def spec(self):
        return self.profile.spec

    @property
    def refs(self) -> np.ndarray:
        """(n_ticks, 4): x (m), v (m/s), a (m/s²), j (m/s³) of the reference at every tick."""
        return self.layout.refs

    @property
    def dist_x_m(self) -> np.ndarray:
        """(n_ticks,): the sensor disturbance of every tick (m)."""
        return self.layout.dist_x_m

    @property
    def load(self) -> np.ndarray | None:
        """(n_ticks, 2): load force (N) and spring stiffness (N/m) of every tick; None: no load."""
        return self.layout.load


@dataclass
class RunResult:
    """How one run ended: its outcome and reason, its directory and its record (typed, and as written)."""

    outcome: Outcome
    reason: str
    out_dir: Path
    run_record: RunRecord
    #: the record as record.json holds it (a JSON object: plain strings, numbers, lists and dicts)
    record: dict[str, Any]
    #: SIGINT / SIGTERM that arrived while the safe state was reached or the record written: the run's record is
    #: complete (its outcome its own), and the caller stops as if interrupted now (a suite stops, the CLI exits with
    #: the signal's status)
    held_signals: list[str] = field(default_factory=list)

    @property
    def exit_status(self) -> int:
        """The exit status of this run (:data:`rig.record.schema.EXIT_STATUS`): its outcome's, or the status of a
        signal held while its record was written (130, 143)."""
        if self.held_signals:
            return signal_exit_status(self.held_signals[0])
        return exit_status(self.outcome, self.run_record.ended_by)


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
    return stamped_dir(profile, controller, root=logs_root)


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
            if isinstance(old, dict) and old.get("outcome") == Outcome.RUNNING and still_running(old.get("process")):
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


def clear_earlier_run(out_dir: Path) -> list[str]:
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


def available_memory_bytes() -> int | None:
    """The memory available to a new process (bytes: MemAvailable), None where the system does not say."""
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


def estimate_resources(layout: SignalLayout, telemetry: bool, backend_bytes_per_tick: int = 0) -> tuple[int, int]:
    """(memory, disk) in bytes that a run of this layout needs: the per-tick buffers, the columns built from them
    and the arrays prepared before the loop; the record's files at their uncompressed size."""
    n_ticks = layout.n_ticks
    n_cols = 12 + len(layout.diagnostic_names) + len(layout.truth_names) + 1
    memory = Buffers.nbytes(layout) + n_ticks * 8 * (n_cols + 4 + 1 + 3 + 3)
    disk = n_ticks * (8 * n_cols + 24) + (n_ticks * RRD_BYTES_PER_TICK if telemetry else 0)
    disk += n_ticks * backend_bytes_per_tick
    return memory, disk


def _mb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e9 else f"{n / 1e6:.0f} MB"


def check_resources(plan: RunPlan) -> None:
    """Refuse (InputError) a run that cannot fit in memory or on the disk of its run directory."""
    memory, disk = estimate_resources(plan.layout, plan.telemetry.name != "off", plan.backend_cls.disk_bytes_per_tick)
    avail = available_memory_bytes()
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
    """--backend, else the station's ``backend.name``, else the profile's, else ``can`` when CAN options are given
    (on the command line or by the station), else ``sim``."""
    station_backend = req.station.backend if req.station is not None else {}
    named = req.backend or station_backend.get("name") or req.profile.spec.backend.get("name")
    if named:
        return str(named)
    return "can" if (req.backend_options or station_options(req.station)) else "sim"


def backend_options(req: RunRequest) -> dict[str, Any]:
    """The backend's options: the profile's ``backend:`` section, the station's over it, the command line's over
    both (``name`` chooses the backend, it is not an option)."""
    opts = {k: v for k, v in req.profile.spec.backend.items() if k != "name"}
    opts.update(station_options(req.station))
    opts.update(req.backend_options)
    opts.pop("name", None)
    return opts


def plan_station(req: RunRequest) -> StationPlan:
    """The bench of the run ``req`` asks for (:func:`rig.run.station.resolve_station`), its backend options checked
    first; raises InputError before anything opens (a real plant without --realtime, bad options)."""
    be_name = resolve_backend_name(req)
    be_cls = backend_class(be_name)
    opts = backend_options(req)
    spec = req.profile.spec
    n_ticks = int(round(spec.duration_s / spec.period_s)) + 1
    setup = RunSetup(plant=req.profile.plant, period_s=spec.period_s, n_ticks=n_ticks, seed=0, x0_m=0.0,
                     dist_x_m=np.zeros(1), options=opts, realtime=bool(req.realtime))  # fmt: skip
    be_cls.check_options(setup)
    return resolve_station(be_name, be_cls, opts, req.station, bool(req.realtime))


#: the one flag that runs a real plant on a machine that cannot keep its timing
UNFIT_FLAG = "--allow-unfit-platform"


def check_platform(req: RunRequest, bench: StationPlan) -> tuple[LoopSched | None, tuple[str, ...]]:
    """The station's scheduling of the loop thread, checked against this machine; on a real plant, this machine
    checked too. Raises InputError (one line) for a station CPU this process may not use, and — on a real plant,
    without ``allow_unfit_platform`` — where SCHED_FIFO is refused or the kernel is not preemptible, naming
    --allow-unfit-platform; with it, or for the other findings (VM, no isolation, IRQs, ...), a warning, returned
    with the scheduling (said when the run starts, not before a refusal that comes later: arming)."""
    station = bench.station
    sched = station.scheduling if station is not None else None
    want = LoopSched(sched.cpu, sched.priority, sched.policy) if sched is not None else None
    if want is not None and want.cpu is not None and want.cpu not in host.allowed_cpus():
        raise InputError(
            f"{station.path}: scheduling.cpu: expected one of the CPUs this process may use "  # type: ignore[union-attr]
            f"({host.format_cpu_list(host.allowed_cpus())}), got {want.cpu}"
        )
    if not bench.real_plant:
        return want, ()
    facts = host.static_facts(want.cpu if want is not None else None)
    refusals, warnings = host.assess(facts, (want.priority if want is not None else None) or 50)
    if refusals and not req.allow_unfit_platform:
        raise InputError(
            f"{bench.where}: a real plant needs a real-time platform: {'; '.join(refusals)}; {UNFIT_FLAG} runs it "
            "anyway (rig doctor checks this machine)"
        )
    lines = [f"platform: {line} ({UNFIT_FLAG})" for line in refusals] + [f"platform: {line}" for line in warnings]
    return want, tuple(lines)


def resolved_profile(plan: RunPlan) -> dict[str, Any]:
    """The profile as the run of ``plan`` uses it, every choice written into its own fields: the controller and all
    its parameters, the seed, the backend and its options (profile, station and command line merged), every plant
    parameter after the preset, ``--plant-fit`` or a station's plant, and ``--set``. Run as a profile (with the same
    station, whose arming and start sequence are no profile fields), it is the same run, bit for bit on the simulated
    plant (``rig run --print-config`` prints it; tests/cli/test_print_config.py runs it back).
    """
    d = plan.spec.model_dump(mode="json")
    d["seed"] = plan.seed
    plant = plan.setup.plant.model_dump(mode="json")
    d["plant"] = {
        "preset": d["plant"]["preset"],
        "payload_kg": plant.pop("payload_kg"),
        "params": {k: v for k, v in plant.items() if v is not None},  # None: "the model's default" (x0_m)
    }
    d["controller"] = {
        "name": plan.controller_name,
        "params": {plan.controller_name: plan.params.model_dump(mode="json")},
        "warm_start": None if plan.warm_dir is None else str(plan.warm_dir),
    }
    # options as JSON would hold them (a path as its text): the printed YAML must load back
    d["backend"] = {"name": plan.backend_name, **json.loads(json.dumps(plan.setup.options, default=str))}
    return d


def resolve_uut(dut: str | None, operator: str | None, station: Station | None) -> dict[str, Any]:
    """The run's ``uut`` section: the DUT from ``--dut``, else the station file's ``dut:``; the operator from
    ``--operator`` only (never guessed from the login: a record must not name someone who did not say it was them);
    the station's name (its id; None without a station file). Raises InputError naming the option for a value that
    is not a valid serial or name (:func:`rig.core.uut.check_uut_text`)."""
    if dut is not None:
        dut = check_uut_text(dut, "--dut")
    elif station is not None:
        dut = station.dut  # validated with its file
    return uut_section(
        dut=dut,
        operator=None if operator is None else check_uut_text(operator, "--operator"),
        station=None if station is None else station.name,
    )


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
    be_options = backend_options(req)
    if req.seed is not None and req.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {req.seed}")
    uut = resolve_uut(req.dut, req.operator, req.station)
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
            "they need a simulated plant (sim, or can with --emulator)"
        )
    be_cls.check_options(setup)
    bench = resolve_station(be_name, be_cls, be_options, req.station, bool(req.realtime))
    if req.skip_start and bench.start is not None:
        bench = replace(bench, start=None)
    if req.readout not in ("off", "auto"):
        raise InputError(f"readout: expected off or auto, got {req.readout!r}")
    if req.loop_engine not in LOOP_ENGINES:
        raise InputError(f"--loop: expected one of {', '.join(LOOP_ENGINES)}, got {req.loop_engine!r}")
    if req.loop_engine == "compiled" and (why := refusal(be_cls, ctl_cls, req.realtime, spec.criteria)):
        raise InputError(f"--loop compiled: {why}, so it runs on the Python loop (--loop auto or python)")
    loop_sched, platform_warnings = check_platform(req, bench) if req.realtime else (None, ())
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
        layout=SignalLayout(
            period_s=period_s,
            refs=refs,
            dist_x_m=dist,
            diagnostic_names=tuple(ctl_cls.diagnostic_names),
            truth_names=tuple(be_cls.truth_names),
            load=None if load is None else np.column_stack(load),
            io_instants=bool(req.realtime),
        ),
        trajectory=traj,
        telemetry=tmode,
        warm_state=warm,
        warm_dir=warm_dir,
        out_dir=out_dir,
        realtime=bool(req.realtime),
        announce=req.announce or _stderr,
        telemetry_debug=dict(req.telemetry_debug),
        bench=bench,
        readout=req.readout if req.realtime else "off",
        loop_sched=loop_sched,
        platform_warnings=platform_warnings,
        uut=uut,
        keep_signals=bool(req.keep_signals) or bool(req.realtime),
        loop_engine=req.loop_engine,
    )
    check_resources(plan)
    return plan
