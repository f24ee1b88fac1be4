"""The ``rig`` command line.

Exit status: 0 every criterion passed, 1 a criterion failed, 2 bad input (profile, suite, argument),
3 error or abort (interlock trip, backend fault, exception, Ctrl-C). Bad input is one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rig.errors import InputError, RigError

REPO = Path(__file__).resolve().parent.parent

EPILOG_EXIT = "exit status: 0 pass, 1 a criterion failed, 2 bad input, 3 error or abort"


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line and exits 2."""

    def error(self, message: str):  # noqa: D401
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, metavar="N",
                   help="seed of the simulated noise and sensor offsets (default: the profile's seed, 1)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a profile field, validated like the file; repeatable "
                        "(e.g. --set plant.payload_kg=5 --set controller.params.baseline.kp_v_per_m=200)")


def _add_can_args(p: argparse.ArgumentParser, emulator: bool = True) -> None:
    g = p.add_argument_group("CAN (python-can conventions; also a station file's or the profile's backend: section)")
    g.add_argument("-i", "--interface", metavar="NAME", help="python-can interface: socketcan, virtual, pcan, ...")
    g.add_argument("-c", "--channel", metavar="NAME", help="channel: can0, vcan0, or a virtual bus name")
    g.add_argument("-b", "--bitrate", type=int, metavar="BPS", help="bitrate (default 1000000; 1 kHz needs it)")
    g.add_argument("--can-config", metavar="FILE", type=Path, help="a python-can config file (can.ini / .canrc)")
    g.add_argument("--can-context", metavar="NAME", help="a section of the python-can config file")
    g.add_argument("--station", metavar="FILE", type=Path,
                   help="station file: YAML with a backend: section (kept apart from test profiles)")
    if emulator:
        g.add_argument("--emulator", action="store_true",
                       help="run the DAQ emulator (simulated plant behind the bus) in this process, on the same "
                            "channel: the whole CAN path without hardware (-i virtual)")
        g.add_argument("--fault", dest="faults", action="append", default=[], metavar="KIND@TICK[:N]",
                       help="emulator fault: drop, delay, stuck, counter, checksum, silence, nocmd; repeatable")


def _can_options(a) -> dict:
    """Backend options from a station file and the command line (the command line wins)."""
    from rig.yamlio import load_yaml_file

    opts: dict = {}
    if getattr(a, "station", None):
        data = load_yaml_file(a.station)
        if not isinstance(data, dict) or not isinstance(data.get("backend"), dict):
            raise InputError(f"{a.station}: expected a station file with a backend: mapping")
        opts.update(data["backend"])
    for key, attr in (("interface", "interface"), ("channel", "channel"), ("bitrate", "bitrate"),
                      ("config", "can_config"), ("context", "can_context")):
        v = getattr(a, attr, None)
        if v is not None:
            opts[key] = str(v) if isinstance(v, Path) else v
    if getattr(a, "emulator", False):
        opts["emulator"] = True
    if getattr(a, "faults", None):
        opts["faults"] = list(a.faults)
    return opts


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="rig", description="Hardware-in-the-loop test rig for servo-pneumatic motion control: "
                 "runs YAML test profiles at 1 kHz on a simulated plant or real hardware and writes a record "
                 "of every run.", epilog=EPILOG_EXIT)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("run", help="run one profile and write its record",
                       description="Run one test profile at 1 kHz and write its record (record.json, "
                       "signals.parquet, timing.parquet) to logs/<UTC time>_<profile>_<controller>/ or --out.",
                       epilog=EPILOG_EXIT)
    p.add_argument("profile", metavar="PROFILE", help="profile YAML file")
    p.add_argument("--controller", metavar="NAME", help="controller (default: the profile's; see rig list)")
    p.add_argument("--backend", metavar="NAME", default=None,
                   help="I/O backend: sim, socketcan, replay (default: the profile's backend.name, else sim)")
    _add_can_args(p)
    p.add_argument("--out", metavar="DIR", type=Path, help="run directory (default: a new one under logs/)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the loop to the wall clock (absolute deadlines, SCHED_FIFO when permitted); "
                        "without it the sim backend runs in lockstep, as fast as the machine goes")
    p.add_argument("--json", action="store_true", help="print the record's outcome and metrics as JSON")
    p.add_argument("--rerun", metavar="MODE", default="save",
                   help="telemetry to Rerun: off, save (default: run.rrd in the run directory), spawn (a local "
                        "viewer, and save), connect[=URL] (a running viewer over gRPC, default "
                        "rerun+http://127.0.0.1:9876/proxy, and save), serve (gRPC and web viewer on localhost, "
                        "and save)")
    p.add_argument("--warm-start", metavar="RUN_DIR", type=Path,
                   help="start θ̂ and the network weights (arc, arnnc) from an earlier run's controller_state.json")
    _add_run_args(p)

    p = sub.add_parser("replay", help="replay a recorded run's bus.log through a controller, open loop",
                       description="Play a recorded CAN log tick by tick onto a virtual channel, run the controller "
                       "on it and compare its commands with the recorded ones (record: replay.ticks_compared, "
                       "replay.mismatches, replay.max_abs_du_v). RUN_DIR uses the run's own profile, controller "
                       "and seed; a LOG file needs --profile and --controller.", epilog=EPILOG_EXIT)
    p.add_argument("source", metavar="RUN_DIR|LOG", type=Path, help="a run directory with bus.log, or a log file")
    p.add_argument("--profile", metavar="PROFILE", help="profile (with a LOG file)")
    p.add_argument("--controller", metavar="NAME", help="controller (default: the run's)")
    p.add_argument("--out", metavar="DIR", type=Path, help="run directory (default: a new one under logs/)")
    p.add_argument("--json", action="store_true", help="print the outcome and replay figures as JSON")
    _add_run_args(p)

    p = sub.add_parser("daq-emulator", help="run the DAQ emulator (simulated plant behind a CAN bus)",
                       description="The simulated plant behind the bus, behaving like the DAQ: answers SYNC with "
                       "SENSOR, applies VALVE_CMD, centres the valve after 10 ms without a valid command. Runs "
                       "until Ctrl-C. python-can's virtual bus is in-process only: for it use rig run --emulator.")
    _add_can_args(p, emulator=False)
    p.add_argument("--preset", default="faithful", help="plant preset (default faithful)")
    p.add_argument("--payload-kg", type=float, default=0.0)
    p.add_argument("--x0-m", type=float, default=-0.09, help="initial piston position (default −0.09 m)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration-s", type=float, default=3600.0, help="plant time available (default 1 h)")
    p.add_argument("--fault", dest="faults", action="append", default=[], metavar="KIND@TICK[:N]")

    p = sub.add_parser("view", help="open saved recordings in the Rerun viewer",
                       description="Open the run.rrd of one run, or of several side by side (e.g. ARC against ARNNC "
                       "on the same profile), in the Rerun viewer with the rig's layout. Needs a display.")
    p.add_argument("runs", metavar="RUN_DIR", nargs="+", type=Path, help="run directories (or .rrd files)")
    p.add_argument("--print", dest="print_only", action="store_true",
                   help="print the viewer command instead of running it")

    p = sub.add_parser("validate", help="check profiles and suite files without running them",
                       description="Validate profile and suite files; prints one line per file. Exit 2 if any "
                       "file is invalid.")
    p.add_argument("files", metavar="FILE", nargs="+", help="profile or suite YAML files")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="validate with these overrides applied")

    p = sub.add_parser("list", help="list profiles, controllers and backends",
                       description="List the shipped profiles and suites, the controllers and the backends.")
    p.add_argument("--profiles-dir", type=Path, default=None, metavar="DIR",
                   help="where to look for profiles (default: ./profiles, else the repository's)")

    p = sub.add_parser("suite", help="run every profile × controller of a suite",
                       description="Run every profile of a suite with every controller, show progress, then a "
                       "table, and write summary.json and summary.md (and --junit) beside the run records.",
                       epilog=EPILOG_EXIT)
    p.add_argument("suite", metavar="SUITE", help="suite YAML file (e.g. profiles/paper/suite.yaml)")
    p.add_argument("--controllers", metavar="A,B,C", help="controllers to run (default: the suite's list)")
    p.add_argument("--out", metavar="DIR", type=Path, help="suite directory (default: a new one under logs/)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes (default 1)")
    p.add_argument("--junit", metavar="FILE", type=Path, help="also write a JUnit XML report")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--rerun", metavar="MODE", default="save", choices=("off", "save"),
                   help="save (default: one run.rrd per run) or off")
    _add_run_args(p)

    p = sub.add_parser("bench", help="measure the simulation speed against a solve_ivp peer",
                       description="Run the 40 s sine_025hz profile with the baseline controller in lockstep and "
                       "the same plant integrated by scipy's solve_ivp once per tick, interleaved, and print the "
                       "medians and their ratio.")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--repeats", type=int, default=3, metavar="N", help="interleaved repeats (default 3)")
    p.add_argument("--peer-s", type=float, default=2.0, metavar="S",
                   help="simulated seconds for the (slow) peer (default 2)")
    p.add_argument("--can", dest="can_s", nargs="?", type=float, const=20.0, default=None, metavar="S",
                   help="also S seconds (default 20) of --realtime over the virtual CAN bus with the emulator")
    p.add_argument("--rerun", dest="rerun_s", nargs="?", type=float, const=20.0, default=None, metavar="S",
                   help="also S seconds (default 20) of --realtime with --rerun off and save, and the paper suite "
                        "both ways")
    return ap


def _profiles_root(arg: Path | None) -> Path:
    if arg is not None:
        return arg
    here = Path("profiles")
    return here if here.is_dir() else REPO / "profiles"


def cmd_run(a) -> int:
    from rig.profile import load_profile
    from rig.supervisor import RunRequest, run

    if a.seed is not None and a.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {a.seed}")
    prof = load_profile(a.profile, a.overrides)
    from controllers import controller_class
    from drivers import backend_class

    ctl = a.controller or prof.spec.controller.name
    controller_class(ctl)
    options = _can_options(a)
    backend = a.backend or prof.spec.backend.get("name") or ("socketcan" if options else "sim")
    backend_class(backend)
    from rig.telemetry import Mode

    Mode.parse(a.rerun)
    res = run(RunRequest(prof, controller=ctl, backend=backend, seed=a.seed, out_dir=a.out,
                         realtime=a.realtime, warm_start=a.warm_start, backend_options=options, rerun=a.rerun))
    status = _report(a, res, realtime=a.realtime)
    if a.rerun == "serve":
        from rig.telemetry import hold_open

        sys.stdout.flush()
        hold_open(lambda m: print(f"rig: {m}", file=sys.stderr))
    return status


def _report(a, res, realtime: bool = False) -> int:
    rec = res.record
    if a.json:
        print(json.dumps({"outcome": res.outcome, "outcome_reason": res.reason, "out_dir": str(res.out_dir),
                          "metrics": rec.get("metrics"), "loop": rec.get("loop")}, indent=2))
        return res.exit_status
    m = rec.get("metrics") or {}
    lp = rec.get("loop") or {}
    print(f"{res.outcome}: {res.reason}")
    if m.get("s1rms_mm") is not None:
        print(f"  s1rms {m['s1rms_mm']:.4f} mm   s1m {m['s1m_mm']:.4f} mm   s1r {m['s1r_pct']:.3f} %"
              + (f"   (true position: s1rms {m['true_s1rms_mm']:.4f} mm)" if m.get("true_s1rms_mm") is not None
                 else ""))
    if lp:
        line = f"  loop: {lp.get('ticks')} ticks, {lp.get('missed', 0)} missed"
        if realtime and lp.get("late_p99_us") is not None:
            line += f", late p99 {lp['late_p99_us']:.1f} µs, work p99 {lp['work_p99_us']:.1f} µs"
        elif lp.get("speed_factor"):
            line += f", {lp['speed_factor']:.0f}× real time"
        print(line)
    for ms in rec.get("measurements", []):
        value = "n/a" if ms["value"] is None else f"{ms['value']:.4g}"
        limits = ", ".join(f"{k} {ms[k]:g}" for k in ("min", "max") if ms[k] is not None)
        print(f"  {ms['outcome']:5s} {ms['name']} = {value}  ({limits})")
    if m.get("convergence_s") is not None:
        print(f"  converged after {m['convergence_s']:.2f} s (rolling {m['convergence_window_s']:g} s rms of s1 "
              "within 1.2× the window's)")
    be = rec.get("backend") or {}
    if be.get("counts"):
        c = be["counts"]
        print(f"  CAN {be.get('interface')}/{be.get('channel')}: {c['frames_tx']} frames sent, {c['frames_rx']} "
              f"received; stale ticks {c['stale_ticks']}, counter jumps {c['counter_jumps']}, checksum failures "
              f"{c['checksum_failures']}, error frames {c['error_frames']}")
    if rec.get("replay"):
        r = rec["replay"]
        print(f"  replay: {r['ticks_compared']} ticks compared, {r['mismatches']} mismatches, "
              f"max |du| {r['max_abs_du_v']:.4g} V")
    print(f"record: {res.out_dir}")
    return res.exit_status


def cmd_replay(a) -> int:
    from rig.profile import apply_overrides, load_profile, profile_from_data
    from rig.records import read_record
    from rig.supervisor import RunRequest, run

    src = a.source
    warm = None
    if src.is_dir():
        if not (src / "record.json").is_file():
            raise InputError(f"{src}: not a run directory (no record.json)")
        rec = read_record(src)
        log = src / "bus.log"
        if not log.is_file():
            raise InputError(f"{src}: the run has no bus.log (only CAN runs record one)")
        if a.profile:
            prof = load_profile(a.profile, a.overrides)
        else:
            data = apply_overrides(rec["profile"]["loaded"], a.overrides)
            prof = profile_from_data(data, f"{src}/record.json:profile", rec["profile"].get("sha256", ""),
                                     tuple(a.overrides))
        ctl = a.controller or rec["controller"]["name"]
        seed = rec.get("seed") if a.seed is None else a.seed
        ws = (rec.get("controller") or {}).get("warm_start")
        warm = Path(ws["from"]) if ws else None
    else:
        log = src
        if not a.profile or not a.controller:
            raise InputError(f"rig replay {src}: a log file needs --profile and --controller")
        prof = load_profile(a.profile, a.overrides)
        ctl = a.controller
        seed = a.seed
    res = run(RunRequest(prof, controller=ctl, backend="replay", seed=seed, out_dir=a.out,
                         backend_options={"log": str(log)}, warm_start=warm))
    if a.json:
        print(json.dumps({"outcome": res.outcome, "outcome_reason": res.reason, "out_dir": str(res.out_dir),
                          "replay": res.record.get("replay")}, indent=2))
        return res.exit_status
    return _report(a, res)


def cmd_daq_emulator(a) -> int:
    from drivers.can_daq import validate_options
    from drivers.emulator import DaqEmulator, parse_faults
    from drivers.plant_params import PlantParams, preset_names, preset_overrides

    if a.preset not in preset_names():
        raise InputError(f"--preset: unknown plant preset {a.preset!r}; valid presets: {', '.join(preset_names())}")
    cfg = validate_options(_can_options(a), 0.001)
    params = PlantParams(**{**preset_overrides(a.preset), "payload_kg": a.payload_kg})
    emu = DaqEmulator(cfg, params, 0.001, int(a.duration_s * 1000), a.seed, a.x0_m, parse_faults(a.faults))
    print(f"daq-emulator on {cfg['interface']}/{cfg['channel']}: preset {a.preset}, seed {a.seed}; Ctrl-C stops",
          file=sys.stderr)
    try:
        emu.serve_forever()
    except KeyboardInterrupt:
        pass
    print(f"daq-emulator: stopped after {emu.tick + 1} ticks", file=sys.stderr)
    return 0


def cmd_validate(a) -> int:
    from rig.profile import load_profile
    from rig.suite import load_suite
    from rig.yamlio import load_yaml_file

    bad = 0
    for f in a.files:
        try:
            data = load_yaml_file(Path(f))
            if isinstance(data, dict) and "profiles" in data:
                s = load_suite(f, tuple(a.overrides))
                print(f"ok  {f}: suite {s.spec.name}, {len(s.profiles)} profiles, "
                      f"controllers {', '.join(s.spec.controllers)}")
            else:
                p = load_profile(f, a.overrides)
                print(f"ok  {f}: profile {p.name}, {p.spec.reference.kind}, {p.spec.duration_s:g} s")
        except InputError as e:
            bad += 1
            print(f"rig: error: {e}", file=sys.stderr)
    return 2 if bad else 0


def cmd_list(a) -> int:
    from controllers import CONTROLLERS
    from drivers import BACKENDS
    from rig.yamlio import load_yaml_file

    root = _profiles_root(a.profiles_dir)
    print(f"profiles ({root}):")
    files = sorted(root.rglob("*.yaml")) if root.is_dir() else []
    for f in files:
        try:
            d = load_yaml_file(f)
            kind = "suite  " if isinstance(d, dict) and "profiles" in d else "profile"
            desc = (d or {}).get("description", "") if isinstance(d, dict) else ""
        except InputError:
            kind, desc = "invalid", "(does not parse; run rig validate)"
        print(f"  {kind} {f}  {desc}")
    if not files:
        print("  (none)")
    print("controllers:")
    for name, (_, _, desc) in sorted(CONTROLLERS.items()):
        print(f"  {name:10s} {desc}")
    print("backends:")
    for name, (_, _, desc) in sorted(BACKENDS.items()):
        print(f"  {name:10s} {desc}")
    return 0


def cmd_suite(a) -> int:
    from controllers import controller_names
    from rig.records import utc_stamp
    from rig.suite import load_suite, run_suite, suite_exit_status, summary_table, write_junit

    if a.jobs < 1:
        raise InputError(f"--jobs: must be >= 1, got {a.jobs}")
    if a.seed is not None and a.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {a.seed}")
    suite = load_suite(a.suite, tuple(a.overrides))
    ctls = [c.strip() for c in a.controllers.split(",")] if a.controllers else list(suite.spec.controllers)
    for c in ctls:
        if c not in controller_names():
            raise InputError(f"--controllers: unknown controller {c!r}; valid controllers: "
                             f"{', '.join(controller_names())}")
    out = a.out or Path("logs") / f"{utc_stamp()}_suite_{suite.spec.name}"
    summary = run_suite(suite, ctls, out, jobs=a.jobs, seed=a.seed, progress=not a.quiet, rerun=a.rerun)
    print(summary_table(summary))
    c = summary["counts"]
    print(f"\n{len(summary['runs'])}/{summary['cases_planned']} runs: {c['PASS']} PASS, {c['FAIL']} FAIL, "
          f"{c['ERROR']} ERROR, {c['ABORTED']} ABORTED in {summary['wall_s']:.1f} s"
          + (" (interrupted)" if summary["interrupted"] else ""))
    for r in summary["runs"]:
        if r["outcome"] != "PASS":
            print(f"  {r['outcome']} {r['profile']} × {r['controller']}: {r['reason']}")
    if a.junit:
        write_junit(summary, a.junit)
        print(f"junit: {a.junit}")
    print(f"records: {out}/  (summary.json, summary.md)")
    if "table3.md" in summary.get("report", []):
        print(f"Table 3: {out / 'table3.md'}  ({len(summary['report']) - 1} figures beside it)")
    return suite_exit_status(summary)


def cmd_bench(a) -> int:
    from rig.bench import main

    if a.repeats < 1:
        raise InputError(f"--repeats: must be >= 1, got {a.repeats}")
    if not a.peer_s > 0:
        raise InputError(f"--peer-s: must be > 0, got {a.peer_s}")
    if a.can_s is not None and not a.can_s > 0:
        raise InputError(f"--can: must be > 0 seconds, got {a.can_s}")
    if a.rerun_s is not None and not a.rerun_s > 0:
        raise InputError(f"--rerun: must be > 0 seconds, got {a.rerun_s}")
    return main(a.json, a.repeats, a.peer_s, a.can_s, a.rerun_s)


def cmd_view(a) -> int:
    from rig.telemetry import open_viewer, view_command

    if a.print_only:
        print(" ".join(view_command(a.runs)))
        return 0
    return open_viewer(a.runs)


COMMANDS = {"run": cmd_run, "validate": cmd_validate, "list": cmd_list, "suite": cmd_suite, "bench": cmd_bench,
            "replay": cmd_replay, "daq-emulator": cmd_daq_emulator, "view": cmd_view}


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    if not a.command:
        ap.print_help()
        return 2
    try:
        return COMMANDS[a.command](a)
    except RigError as e:
        print(f"rig: error: {' '.join(str(e).splitlines())}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:
        print("rig: interrupted", file=sys.stderr)
        return 3
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error of the run
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
