"""``rig run`` (one profile) and ``rig replay`` (a recorded CAN log through a controller, open loop)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import yaml

from rig.cli.arming import Motion, arm
from rig.cli.catalog import file_kind
from rig.cli.common import (
    add_bench_args,
    add_can_args,
    add_rerun_arg,
    add_run_args,
    add_uut_args,
    can_options,
    command_line_overrides,
    plant_overlay,
    report,
    run_options,
)
from rig.cli.junit import add_junit_arg
from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT
from rig.controllers import controller_class
from rig.core.errors import InputError
from rig.core.uut import check_uut_text, uut_of
from rig.core.yamlio import load_yaml_file
from rig.profile.catalog import spec_path
from rig.profile.load import load_profile, profile_from_data
from rig.profile.overrides import apply_overrides, overrides_for_other_controllers
from rig.record.files import read_record
from rig.record.junit import junit_document, run_cases, uut_properties, write_junit_file
from rig.record.schema import Outcome
from rig.run.journal import recover
from rig.run.plan import RunRequest, plan_run, resolved_profile
from rig.run.supervisor import run
from rig.run.telemetry import stop_serving
from rig.run.viewer import hold_open


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help=COMMAND_HELP["run"],
        description="Run one test profile at 1 kHz and write its record (record.json, "
        "signals.parquet, timing.parquet, run.rrd) to logs/<UTC time>_<profile>_<controller>/ or "
        "--out.",
        epilog=EPILOG_EXIT,
    )
    p.add_argument(
        "profile",
        metavar="PROFILE",
        type=spec_path,
        help="profile YAML file, or a shipped one by name (paper/sine_025hz)",
    )
    p.add_argument(
        "--controller",
        metavar="NAME",
        help="controller: a name from rig list, an installed plugin, or package.module:Class (default: the profile's)",
    )
    add_bench_args(p)
    p.add_argument("--out", metavar="DIR", type=Path, help="run directory (default: a new one under logs/)")
    p.add_argument("--json", action="store_true", help="print the record's outcome and metrics as JSON")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no live readout during a --realtime run (by default a line rewritten a few times a second on a "
        "terminal, a line a second otherwise, on stderr)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an earlier run in --out (its record, signals, recording, bus.log and controller state are "
        "removed first; other files stay)",
    )
    add_rerun_arg(p)
    p.add_argument(
        "--warm-start",
        metavar="RUN_DIR",
        type=Path,
        help="start the adapted state (θ̂ of arc, arnnc and arnnc_plus; the network weights of arnnc and arnnc_plus) "
        "from an earlier run's controller_state.json",
    )
    add_run_args(p)
    add_junit_arg(p, "one case per criterion and one for how the run ended")
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the profile as this run would use it, as YAML, and exit without running or writing anything: "
        "every choice resolved into the profile's fields (the station's backend and plant, --plant-fit, --set, "
        "--controller and all its parameters, --seed, the plant's every parameter after its preset); saved to a "
        "file, it runs the same run (with the same --station, whose arming and start are not profile fields)",
    )
    p.set_defaults(handler=cmd_run)

    p = sub.add_parser(
        "replay",
        help=COMMAND_HELP["replay"],
        description="Play a recorded CAN log tick by tick onto a channel (a private virtual one by default; "
        "-i/-c name a real one, e.g. -i socketcan -c vcan0, so candump and cantools monitor see it), run the "
        "controller on it and compare its commands with the recorded ones after the frames' 0.2 mV "
        "quantisation (record: replay.ticks_compared, replay.mismatches, replay.max_abs_du_v). Outcome: FAIL "
        "(exit 1) if any command differs from the recorded one by more than --tolerance-v (default 0: the same "
        "controller reproduces every command exactly) or if the profile's criteria fail; PASS otherwise. "
        "RUN_DIR uses the run's own profile, controller and seed; a LOG file needs --profile and --controller. "
        "A log with a tick gap, a foreign SYNC or fewer ticks than the profile is bad input (exit 2).",
        epilog=EPILOG_EXIT,
    )
    p.add_argument("source", metavar="RUN_DIR|LOG", type=Path, help="a run directory with a bus log, or a log file")
    p.add_argument(
        "--profile", metavar="PROFILE", type=spec_path, help="profile (with a LOG file; default for RUN_DIR: the run's)"
    )
    p.add_argument("--controller", metavar="NAME", help="controller (default: the run's)")
    p.add_argument(
        "--tolerance-v",
        type=float,
        default=0.0,
        metavar="V",
        help="a command within V volts of the recorded one counts as reproduced (default 0: exact, after the "
        "frame's 0.2 mV quantisation)",
    )
    p.add_argument("--out", metavar="DIR", type=Path, help="run directory (default: a new one under logs/)")
    p.add_argument("--json", action="store_true", help="print the outcome and replay figures as JSON")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run in --out")
    add_junit_arg(p, "one case per criterion, the replay gate replay_mismatches among them, and one for how it ended")
    add_rerun_arg(p)
    add_can_args(p, emulator=False, bus_log=True)
    add_run_args(p)
    add_uut_args(p)
    p.set_defaults(handler=cmd_replay)


def _refuse_ignored_overrides(prof, controller: str | None, overrides: list[str]) -> None:
    """A ``--set controller.params.arc...`` on a run of another controller would be silently ignored: refuse it."""
    name = controller or prof.spec.controller.name
    names = {name, controller_class(name).name}
    ignored = overrides_for_other_controllers(overrides, names)
    if ignored:
        raise InputError(
            f"--set {ignored[0].split('=', 1)[0]}: this run uses controller {name}, so these parameters would be "
            f"ignored; set controller.params.{name}.… or choose the controller with --controller"
        )


def _refuse_other_kinds(path: Path) -> None:
    """A suite, study, campaign, tune or station file given to ``rig run``: say which command takes it."""
    try:
        kind = file_kind(load_yaml_file(path))
    except InputError:
        return  # load_profile says what is wrong with it
    if kind in ("suite", "study", "campaign", "tune"):
        raise InputError(f"{path}: a {kind} file, not a profile; run it with: rig {kind} {path}")
    if kind == "station":
        raise InputError(f"{path}: a station file (a backend: section only); give it as --station {path} with a "
                         "profile")  # fmt: skip


def cmd_run(a: argparse.Namespace) -> int:
    _refuse_other_kinds(Path(a.profile))
    ro = run_options(a)
    prof = load_profile(a.profile, a.overrides, plant_overlay=plant_overlay(a))
    _refuse_ignored_overrides(prof, a.controller, command_line_overrides(a))
    plan = plan_run(
        RunRequest(
            prof, controller=a.controller, seed=a.seed, out_dir=a.out, warm_start=a.warm_start, rerun=a.rerun,
            overwrite=a.overwrite, **ro,
        )
    )  # fmt: skip
    assert plan.bench is not None
    if a.print_config:
        print_config(plan, a)
        return 0
    arm(Motion("rig run", plan.bench, [prof.name], [plan.controller_name], [plan.spec.safety]), a.yes)
    res = run(plan)
    return _finish(a, res, realtime=a.realtime)


def print_config(plan, a: argparse.Namespace) -> None:
    """The resolved profile (:func:`rig.run.plan.resolved_profile`) as YAML on stdout, with where it came from."""
    prof = plan.profile
    head = [f"# the profile as `rig run` would use it (rig run --print-config); from {prof.source}"]
    if prof.overrides:
        head.append("# overrides: " + " ".join(prof.overrides))
    if prof.plant_overlay is not None:
        head.append(f"# plant: {prof.plant_overlay.describe()}")
    if getattr(a, "station", None):
        head.append(f"# station: {a.station} (its backend and plant are below; its arming and start sequence are not "
                    "profile fields: give --station again)")  # fmt: skip
    body = yaml.safe_dump(resolved_profile(plan), sort_keys=False, allow_unicode=True, width=120)
    print("\n".join(head) + "\n" + body, end="")


def _finish(a: argparse.Namespace, res, realtime: bool = False, kind: str = "run") -> int:
    """Report the run (and its JUnit file); a serve mode then keeps serving until Ctrl-C, unless a signal already
    stopped the run."""
    if getattr(a, "junit", None):
        rec = res.record
        wall_s = float((rec.get("loop") or {}).get("wall_s") or 0.0)
        cases = run_cases(rec, res.out_dir, kind)
        doc = junit_document(f"rig.{kind}", cases, time_s=wall_s, started_utc=rec.get("started_utc"),
                             properties={"record": str(res.out_dir), **uut_properties(rec)},
                             case_properties=a.junit_properties)  # fmt: skip
        write_junit_file(a.junit, doc)
    status = report(a, res, realtime=realtime)
    if res.held_signals or res.outcome == Outcome.ABORTED:
        if res.held_signals:
            print(
                f"rig: {', '.join(res.held_signals)} arrived while the record was written; the record is complete "
                f"({res.outcome}), and the command exits {res.exit_status} as interrupted",
                file=sys.stderr,
            )
        stop_serving()  # a serve run ends with its run when a signal stopped it
        return status
    sys.stdout.flush()
    hold_open(lambda m: print(f"rig: {m}", file=sys.stderr))
    return status


def run_bus_log(src: Path, rec: dict) -> Path:
    """The bus log of a run directory: the one its record names (bus.log, bus.asc, bus.blf); raises InputError."""
    be = section if isinstance(section := rec.get("backend"), dict) else {}
    named = log if isinstance(log := be.get("bus_log"), str) else None
    for name in ([named] if named else []) + ["bus.log", "bus.asc", "bus.blf"]:
        if Path(name).name == name and (src / name).is_file():
            return src / name
    raise InputError(f"{src}: the run has no bus log (only CAN runs record one)")


def cmd_replay(a: argparse.Namespace) -> int:
    if a.plant_fit:
        raise InputError("--plant-fit: a replay plays recorded frames; there is no simulated plant to calibrate")
    src = a.source
    warm = None
    offsets = None
    dut = a.dut
    if src.is_dir():
        recover(src)  # a run whose process died: complete its record first
        rec = read_record(src, need=("profile.loaded", "controller.name"))
        log = run_bus_log(src, rec)
        if a.profile:
            prof = load_profile(a.profile, a.overrides)
        else:
            data = apply_overrides(rec["profile"]["loaded"], a.overrides)
            prof = profile_from_data(
                data, f"{src}/record.json:profile", str(rec["profile"].get("sha256", "")), tuple(a.overrides)
            )
        ctl = a.controller or rec["controller"]["name"]
        seed = rec.get("seed") if a.seed is None else a.seed
        if not (seed is None or (isinstance(seed, int) and not isinstance(seed, bool))):
            raise InputError(f"{src}/record.json: seed: expected a whole number, got {seed!r}; give --seed")
        offsets = (rec.get("backend") or {}).get("sensor_offsets")
        recorded = uut_of(rec)
        if dut is None and recorded is not None and recorded["dut"] is not None:
            # the replay is of the recorded unit's run; the operator is who replays it
            dut = check_uut_text(recorded["dut"], f"{src}/record.json: uut.dut")
        ws = (rec.get("controller") or {}).get("warm_start")
        warm = Path(ws["from"]) if isinstance(ws, dict) and isinstance(ws.get("from"), str) else None
    else:
        log = src
        if not a.profile or not a.controller:
            raise InputError(f"rig replay {src}: a log file needs --profile and --controller")
        prof = load_profile(a.profile, a.overrides)
        ctl = a.controller
        seed = a.seed
    _refuse_ignored_overrides(prof, ctl, command_line_overrides(a))
    prof = replace(prof, spec=prof.spec.model_copy(update={"backend": {}}))  # the original bus is not this one
    options = can_options(a)
    for key in ("name", "emulator", "faults"):  # a station's: the replay is the backend, and the log is the DAQ
        options.pop(key, None)
    options.update({"log": str(log), "tolerance_v": a.tolerance_v})
    if isinstance(offsets, dict):  # the recorded run subtracted them from what it decoded: so does its replay
        options["sensor_offsets"] = offsets
    res = run(
        RunRequest(
            prof,
            controller=ctl,
            backend="replay",
            seed=seed,
            out_dir=a.out,
            backend_options=options,
            warm_start=warm,
            rerun=a.rerun,
            overwrite=a.overwrite,
            dut=dut,
            operator=a.operator,
        )
    )
    return _finish(a, res, kind="replay")
