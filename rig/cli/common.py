"""What several commands share: the argument parser class, the run and CAN options, the result report."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from rig.core.contract import LOOP_ENGINES
from rig.core.errors import InputError
from rig.core.uut import UUT_TEXT_EXPECTED, uut_text_problem
from rig.profile.catalog import spec_path
from rig.profile.overlays import PlantOverlay, load_plant_overlay, merge_overlays, plant_overlay_from_data
from rig.profile.overrides import load_overrides_file
from rig.profile.stations import Station, read_station, station_of
from rig.record.timing import timing_tail, timing_verdict_text

if TYPE_CHECKING:  # rig list and rig --help import this module, not a run's machinery
    from rig.run.plan import RunResult


class SetFileAction(argparse.Action):
    """``--set-file FILE``: the overrides of an overrides file, added where the option stands among the ``--set``
    options (a later ``--set`` wins); a bad file is one line and exit 2."""

    def __call__(self, parser, namespace, values, option_string=None):
        try:
            items = load_overrides_file(Path(values))
        except InputError as e:
            parser.error(f"{option_string}: {e}")
        current = list(getattr(namespace, self.dest, None) or [])
        setattr(namespace, self.dest, current + list(items))
        namespace.set_file_items = list(getattr(namespace, "set_file_items", None) or []) + list(items)


def command_line_overrides(a: argparse.Namespace) -> list[str]:
    """The ``--set`` overrides typed on the command line, without those an overrides file brought: a file of gains
    (``rig tune``'s best.yaml) may name several controllers, as a suite's overrides do."""
    out = list(getattr(a, "overrides", []) or [])
    for item in getattr(a, "set_file_items", None) or []:
        if item in out:
            out.remove(item)
    return out


def add_set_args(p: argparse.ArgumentParser) -> None:
    """``--set KEY.PATH=VALUE`` and ``--set-file FILE``, both into ``overrides`` in command-line order."""
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a profile field, validated like the file; repeatable "
        "(e.g. --set plant.payload_kg=5 --set controller.params.baseline.kp_v_per_m=200)",
    )
    p.add_argument(
        "--set-file",
        dest="overrides",
        action=SetFileAction,
        metavar="FILE",
        help="apply the overrides of an overrides file (YAML: overrides: [KEY.PATH=VALUE, ...], as rig tune "
        "writes its best gains) at this point among the --set options; repeatable",
    )


def add_selection_args(p: argparse.ArgumentParser, what: str) -> None:
    """``-k EXPR`` and ``--maxfail N``, as pytest has them, on ``rig suite`` and ``rig campaign``."""
    p.add_argument(
        "-k",
        metavar="EXPR",
        help=f"run only the {what}'s runs whose names match EXPR, as pytest's -k: names joined by and, or, not and "
        "parentheses, each a case-insensitive part of the run's profile, controller or profile[controller] "
        "(e.g. -k 'sine and not arnnc'); the rest are deselected",
    )
    after = (
        "the runs under way finish (at most --jobs - 1), the rest are listed as not run (JUnit: skipped)"
        if what == "suite"
        else "what is queued or running is cancelled and stays in the plan: --resume runs it"
    )
    p.add_argument(
        "--maxfail",
        type=int,
        metavar="N",
        help=f"start no further run once N runs have not passed (FAIL or ERROR); {after}",
    )


def add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--seed",
        type=int,
        metavar="N",
        help="seed of the simulated noise and sensor offsets (default: the profile's seed, 1)",
    )
    add_set_args(p)
    p.add_argument(
        "--plant-fit",
        metavar="FILE",
        type=Path,
        help="a plant overlay (rig identify's plant_fit.yaml: plant: {params: ...}) whose values replace the "
        "profile's plant.params; --set still wins",
    )


def _station(a: argparse.Namespace) -> dict | None:
    return read_station(a.station) if getattr(a, "station", None) else None


def plant_overlay(a: argparse.Namespace) -> PlantOverlay | None:
    """The station file's plant: section, then --plant-fit (which wins); None if neither."""
    station = _station(a)
    from_station = plant_overlay_from_data(station["plant"], str(a.station)) if station and "plant" in station else None
    from_file = load_plant_overlay(a.plant_fit) if getattr(a, "plant_fit", None) else None
    return merge_overlays(from_station, from_file)


def add_rerun_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rerun",
        metavar="MODE",
        default="save",
        help="telemetry to Rerun: off, save (default: run.rrd in the run directory), spawn (a local "
        "viewer, and save), connect[=URL] (a running viewer over gRPC, default "
        "rerun+http://127.0.0.1:9876/proxy, and save), serve[=IP] (a gRPC server on 127.0.0.1 or IP for viewers "
        "to connect to, kept open after the run until Ctrl-C, and save), serve-web[=IP] (serve plus rerun's web "
        "viewer, which rerun-sdk binds to every interface)",
    )


def add_can_args(p: argparse.ArgumentParser, emulator: bool = True, bus_log: bool = False) -> None:
    g = p.add_argument_group("CAN (python-can conventions; also a station file's or the profile's backend: section)")
    g.add_argument("-i", "--interface", metavar="NAME", help="python-can interface: socketcan, virtual, pcan, ...")
    g.add_argument("-c", "--channel", metavar="NAME", help="channel: can0, vcan0, or a virtual bus name")
    g.add_argument("-b", "--bitrate", type=int, metavar="BPS", help="bitrate (default 1000000; 1 kHz needs it)")
    g.add_argument("--can-config", metavar="FILE", type=Path, help="a python-can config file (can.ini / .canrc)")
    g.add_argument("--can-context", metavar="NAME", help="a section of the python-can config file")
    g.add_argument(
        "--station",
        metavar="FILE",
        type=spec_path,
        help="station file: YAML with a backend: section (kept apart from test profiles), or a shipped one by name "
        "(stations/virtual_demo)",
    )
    if bus_log:
        g.add_argument(
            "--bus-log",
            metavar="NAME",
            help="the bus log's file name in the run directory; its extension chooses the format, as "
            "python -m can.logger -f does: bus.log (candump -L, the default), bus.asc (Vector ASC) or bus.blf "
            "(Vector BLF)",
        )
    if emulator:
        g.add_argument(
            "--emulator",
            action="store_true",
            help="run the DAQ emulator (simulated plant behind the bus) in this process, on the same "
            "channel: the whole CAN path without hardware (-i virtual)",
        )
        g.add_argument(
            "--fault",
            dest="faults",
            action="append",
            default=[],
            metavar="KIND@TICK[:N]",
            help="emulator fault: drop, delay, stuck, counter, checksum, silence, nocmd; repeatable",
        )


def _uut_text(text: str) -> str:
    """An argparse ``type`` for ``--dut`` and ``--operator``: raises :class:`argparse.ArgumentTypeError` (argparse
    names the option) for a value that is not a valid serial or name (:func:`rig.core.uut.uut_text_problem`)."""
    problem = uut_text_problem(text)
    if problem is not None:
        raise argparse.ArgumentTypeError(problem)
    return text


def add_uut_args(p: argparse.ArgumentParser) -> None:
    """``--dut SERIAL`` and ``--operator NAME``: who and what every run's record is for (:mod:`rig.core.uut`)."""
    g = p.add_argument_group("unit under test (recorded in record.json's uut, the summaries, JUnit properties)")
    g.add_argument(
        "--dut",
        metavar="SERIAL",
        type=_uut_text,
        help=f"the serial of the unit under test (default: the station file's dut:, else none); {UUT_TEXT_EXPECTED}",
    )
    g.add_argument(
        "--operator",
        metavar="NAME",
        type=_uut_text,
        help="who runs it (default: none recorded; never guessed from the login); the same rule as --dut",
    )


def add_bench_args(p: argparse.ArgumentParser, emulator: bool = True, bus_log: bool = True) -> None:
    """The options that choose where runs go, the same on ``rig run``, ``rig suite``, ``rig campaign``, ``rig tune``
    and ``rig jog``: ``--backend``, the CAN options with ``--station``, ``--realtime``, ``--yes`` (arming), and
    ``--dut`` and ``--operator`` (:func:`add_uut_args`)."""
    p.add_argument(
        "--backend",
        metavar="NAME",
        default=None,
        help="I/O backend: sim, can (alias socketcan), replay, a plugin or package.module:Class (default: the "
        "station's backend.name, else the profile's, else can when CAN options are given, else sim)",
    )
    add_can_args(p, emulator=emulator, bus_log=bus_log)
    p.add_argument(
        "--realtime",
        action="store_true",
        help="pace the loop to the wall clock (absolute deadlines, SCHED_FIFO when permitted); required on a real "
        "plant (any CAN interface but python-can's in-process virtual bus, unless the station declares "
        "simulated_plant: true); without it the sim backend runs in lockstep, as fast as the machine goes",
    )
    p.add_argument(
        "--loop",
        dest="loop_engine",
        choices=LOOP_ENGINES,
        default="auto",
        help="the loop that runs the ticks: compiled (one numba call per 5000 ticks, the same signals byte for "
        "byte; lockstep runs of the sim backend with a built-in controller), python (the reference loop, which "
        "times every tick), auto (compiled wherever it serves; default). The record's loop.engine says which ran",
    )
    p.add_argument(
        "--allow-unfit-platform",
        action="store_true",
        help="run a real plant even where SCHED_FIFO is refused or the kernel is not preemptible (refused without "
        "it, exit 2; rig doctor checks the machine)",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="arm a real cylinder without asking (needed where there is no terminal to ask on; on a simulated "
        "plant it changes nothing)",
    )
    add_uut_args(p)


def station_arg(a: argparse.Namespace) -> Station | None:
    """The ``--station`` file, validated (None without one); raises InputError naming the file."""
    return station_of(a.station) if getattr(a, "station", None) else None


def cli_can_options(a: argparse.Namespace) -> dict:
    """The CAN options typed on the command line (a station file's come beneath them, in the plan)."""
    opts: dict = {}
    for key, attr in (
        ("interface", "interface"),
        ("channel", "channel"),
        ("bitrate", "bitrate"),
        ("config", "can_config"),
        ("context", "can_context"),
        ("bus_log", "bus_log"),
    ):
        v = getattr(a, attr, None)
        if v is not None:
            opts[key] = str(v) if isinstance(v, Path) else v
    if getattr(a, "emulator", False):
        opts["emulator"] = True
    if getattr(a, "faults", None):
        opts["faults"] = list(a.faults)
    return opts


def run_options(a: argparse.Namespace) -> dict:
    """What a run's request takes from these options (:func:`add_bench_args`): backend, backend options, station,
    real time, the live readout (off with ``--quiet``), the DUT and the operator. The precedence, for every command
    that runs: the command line over the station file over the profile."""
    return {
        "backend": getattr(a, "backend", None),
        "backend_options": cli_can_options(a),
        "station": station_arg(a),
        "realtime": bool(getattr(a, "realtime", False)),
        "readout": "off" if getattr(a, "quiet", False) else "auto",
        "allow_unfit_platform": bool(getattr(a, "allow_unfit_platform", False)),
        "dut": getattr(a, "dut", None),
        "operator": getattr(a, "operator", None),
        "loop_engine": getattr(a, "loop_engine", "auto"),
    }


def can_options(a: argparse.Namespace) -> dict:
    """Backend options from a station file's backend: section and the command line (the command line wins)."""
    opts: dict = {}
    station = _station(a)
    if station and isinstance(station.get("backend"), dict):
        opts.update(station["backend"])
    opts.update(cli_can_options(a))
    return opts


def report(a: argparse.Namespace, res: RunResult, realtime: bool = False) -> int:
    """Print a run's outcome (or its JSON with --json) and return its exit status."""
    rec = res.record
    if getattr(a, "json", False):
        print(
            json.dumps(
                {
                    "outcome": res.outcome,
                    "outcome_reason": res.reason,
                    "out_dir": str(res.out_dir),
                    "metrics": rec.get("metrics"),
                    "loop": rec.get("loop"),
                    "timing": rec.get("timing"),
                    "replay": rec.get("replay"),
                },
                indent=2,
            )
        )
        return res.exit_status
    m = rec.get("metrics") or {}
    lp = rec.get("loop") or {}
    print(f"{res.outcome}: {res.reason}")
    if m.get("s1rms_mm") is not None:
        print(
            f"  s1rms {m['s1rms_mm']:.4f} mm   s1m {m['s1m_mm']:.4f} mm"
            + (f"   s1r {m['s1r_pct']:.3f} %" if m.get("s1r_pct") is not None else "")
            + (f"   (true position: s1rms {m['true_s1rms_mm']:.4f} mm)" if m.get("true_s1rms_mm") is not None else "")
        )
    if lp:
        line = f"  loop: {lp.get('ticks')} ticks, {lp.get('missed', 0)} missed"
        if realtime and lp.get("late_max_us") is not None:
            line += f", {timing_tail(lp)}, work p99 {lp['work_p99_us']:.1f} µs"
        elif lp.get("speed_factor"):
            line += f", {lp['speed_factor']:.0f}× real time"
        print(line)
    if rec.get("timing"):
        print(f"  timing: {timing_verdict_text(rec['timing'])}")
    for ms in rec.get("measurements", []):
        value = "n/a" if ms["value"] is None else f"{ms['value']:.4g}"
        limits = ", ".join(f"{k} {ms[k]:g}" for k in ("min", "max") if ms[k] is not None)
        print(f"  {ms['outcome']:5s} {ms['name']} = {value}  ({limits})")
    if m.get("convergence_s") is not None:
        print(
            f"  converged after {m['convergence_s']:.2f} s (rolling {m['convergence_window_s']:g} s rms of s1 "
            "within 1.2× the window's)"
        )
    elif m.get("s1rms_mm") is not None and m.get("convergence_window_s") is not None:
        print(
            f"  not converged by the end (the rolling {m['convergence_window_s']:g} s rms of s1 is not within 1.2× "
            f"the window's for {m['convergence_window_s']:g} s before the run ends)"
        )
    be = rec.get("backend") or {}
    if be.get("counts"):
        c = be["counts"]
        print(
            f"  CAN {be.get('interface')}/{be.get('channel')}: {c['frames_tx']} frames sent, {c['frames_rx']} "
            f"received; stale ticks {c['stale_ticks']}, counter jumps {c['counter_jumps']}, checksum failures "
            f"{c['checksum_failures']}, error frames {c['error_frames']}"
        )
    if rec.get("replay"):
        r = rec["replay"]
        print(
            f"  replay: {r['ticks_compared']} ticks compared, {r['mismatches']} mismatches, "
            f"max |du| {r['max_abs_du_v']:.4g} V"
        )
    print(f"record: {res.out_dir}")
    return res.exit_status


def spec_of_kind(path: Path | str, kind: str) -> Path:
    """``path`` when it exists; else one line naming it with the shipped files *of that kind* (suite, campaign,
    study, tune) that look like it, and the YAML files beside it: a misspelt suite is offered suites, not
    profiles. Raises InputError."""
    p = Path(path)
    if p.exists():
        return p
    from rig.cli.catalog import file_kind
    from rig.core.suggest import did_you_mean
    from rig.core.yamlio import load_yaml_file
    from rig.profile.catalog import shipped_files, shipped_name

    names = []
    for f in shipped_files():
        try:
            if file_kind(load_yaml_file(f)) == kind:
                names.append(shipped_name(f) or str(f))
        except InputError:
            continue
    if p.parent.is_dir():
        names += [str(p.parent / f.name) if str(p.parent) != "." else f.name for f in sorted(p.parent.glob("*.y*ml"))]
    stem = str(p)[: -len(p.suffix)] if p.suffix in (".yaml", ".yml") else str(p)
    hint = did_you_mean(str(p), names) or did_you_mean(stem, names)
    raise InputError(f"{path}: no such {kind} file{hint}")
