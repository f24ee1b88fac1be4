"""``rig daq ping`` and ``rig daq zero``: the DAQ on its bus, without moving anything."""

from __future__ import annotations

import argparse
import json
import math

from rig.cli.common import add_can_args, cli_can_options, station_arg
from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError
from rig.tools.station.ping import format_ping, ping
from rig.tools.station.scan import format_scan, scan
from rig.tools.station.session import bench_for
from rig.tools.station.zero import measure, now_utc, offsets, writable_station, write_zero


def register(sub) -> None:
    p = sub.add_parser(
        "daq",
        help=COMMAND_HELP["daq"],
        description="Bench utilities that never enable the valve: every VALVE_CMD they send is the centre (5.0 V) "
        "with the enable bit clear (on CANopen and DBC-mapped devices: every valve command is the safe 5.0 V).",
    )
    dsub = p.add_subparsers(dest="daq_command", metavar="COMMAND", parser_class=type(p))
    q = dsub.add_parser(
        "ping",
        help="heartbeat, a SENSOR sample, status bits, counters, bus state, the SYNC → SENSOR round trip",
        description="Open the bus, wait for the DAQ's heartbeat, send --count SYNCs and read the SENSOR frames "
        "that answer them; print the heartbeat, the last sample and its status bits, the rig's counters, the "
        "bus state and the round trip. The valve is never enabled. Exit 0 when the DAQ answered, 3 when not.",
    )
    add_can_args(q, emulator=True)
    q.add_argument("--count", type=int, default=20, metavar="N", help="SYNCs to send (default 20)")
    q.add_argument("--json", action="store_true", help="print the figures as JSON")
    q.set_defaults(handler=cmd_ping)
    z = dsub.add_parser(
        "zero",
        help="measure the sensors' offsets at rest, valve centred, and write them into the station file",
        description="Hold the valve centred (disabled), wait until the position and both pressures settle (the "
        "station's start: tolerances), average them over --hold-s and write the offsets against the true values "
        "you give (--position-m: where the piston is now; --pressure-pa: what both chambers hold now, e.g. "
        "101325 with the supply off and the chambers vented) into the station file's zero: line — the rest of the "
        "file, comments included, is kept. Later runs on the station subtract them and record them. Refused (exit "
        "3) when the piston moves or the pressures do not settle within --timeout-s.",
    )
    add_can_args(z, emulator=True)
    z.add_argument("--position-m", type=float, metavar="M", help="where the piston is now (m)")
    z.add_argument("--pressure-pa", type=float, metavar="PA", help="the pressure both chambers hold now (Pa)")
    z.add_argument("--hold-s", type=float, default=1.0, metavar="S", help="averaging window once settled (default 1)")
    z.add_argument("--timeout-s", type=float, default=20.0, metavar="S", help="give up settling after (default 20)")
    z.add_argument("--dry-run", action="store_true", help="measure and print; write nothing")
    z.add_argument("--json", action="store_true", help="print the zero as JSON")
    z.set_defaults(handler=cmd_zero)
    sc = dsub.add_parser(
        "scan",
        help="the CANopen nodes on the bus: NMT state from their heartbeats, identity and device type by SDO",
        description="Listen --listen-s for boot-up and heartbeat frames, read 0x1000 (the device type) of every "
        "node id 1..127 by SDO (unless --no-probe; paced to the interface's transmit queue), then read each found "
        "node's device type (0x1000), identity (0x1018) and name (0x1008). Nothing is started, stopped or "
        "configured. A station with emulator: true puts the CANopen emulator on the bus first. Exit 0 when a node "
        "answered, 3 when none did.",
    )
    add_can_args(sc, emulator=True)
    sc.add_argument("--listen-s", type=float, default=1.0, metavar="S", help="listen this long (default 1 s)")
    sc.add_argument("--no-probe", action="store_true", help="only listen: send no SDO probe to unknown node ids")
    sc.add_argument("--json", action="store_true", help="print the nodes as JSON")
    sc.set_defaults(handler=cmd_scan)
    p.set_defaults(handler=lambda a: _no_subcommand(p))


def _no_subcommand(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2


def cmd_ping(a: argparse.Namespace) -> int:
    if not 1 <= a.count <= 100000:
        raise InputError(f"--count: must be between 1 and 100000, got {a.count}")
    bench = bench_for(station_arg(a), cli_can_options(a), "rig daq ping")
    r = ping(bench, a.count)
    print(json.dumps(r, indent=2) if a.json else format_ping(r))
    return 0


def cmd_scan(a: argparse.Namespace) -> int:
    if not (math.isfinite(a.listen_s) and 0 < a.listen_s <= 60):
        raise InputError(f"--listen-s: expected seconds in (0, 60], got {a.listen_s}")
    bench = bench_for(station_arg(a), cli_can_options(a), "rig daq scan")
    r = scan(bench, a.listen_s, probe=not a.no_probe)
    print(json.dumps(r, indent=2) if a.json else format_scan(r))
    return 0 if r["nodes"] else 3


def cmd_zero(a: argparse.Namespace) -> int:
    for opt, v in (("--position-m", a.position_m), ("--pressure-pa", a.pressure_pa)):
        if v is not None and not math.isfinite(v):
            raise InputError(f"{opt}: expected a number, got {v}")
    if a.position_m is None and a.pressure_pa is None:
        raise InputError("rig daq zero: give --position-m and/or --pressure-pa: what the sensors should read now")
    if a.pressure_pa is not None and not 0 <= a.pressure_pa <= 1.2e6:
        raise InputError(f"--pressure-pa: expected an absolute pressure in Pa (0 … 1.2e6), got {a.pressure_pa:g}")
    if not (math.isfinite(a.hold_s) and 0.05 <= a.hold_s <= 60):
        raise InputError(f"--hold-s: must be between 0.05 and 60 s, got {a.hold_s}")
    if not (math.isfinite(a.timeout_s) and a.hold_s <= a.timeout_s <= 600):
        raise InputError(f"--timeout-s: must be between --hold-s and 600 s, got {a.timeout_s}")
    station = station_arg(a)
    if station is None and not a.dry_run:
        raise InputError("rig daq zero: writes the offsets into a station file: give --station FILE (or --dry-run)")
    if station is not None and not a.dry_run:
        writable_station(station.path)  # settling takes up to --timeout-s: a file it cannot write is refused first
    bench = bench_for(station, cli_can_options(a), "rig daq zero", zero=False)
    figures = measure(bench, a.hold_s, a.timeout_s)
    zero = offsets(figures, a.position_m, a.pressure_pa, station.zero if station else None, now_utc())
    if station is not None and not a.dry_run:
        write_zero(station.path, zero)
    if a.json:
        print(json.dumps({"zero": zero.model_dump(), "settled": figures}, indent=2))
    else:
        print(
            f"at rest on {bench.plan.where} after {figures['plant_s']:.2f} s: x {figures['position_m'] * 1e3:+.4f} mm, "
            f"pa {figures['pa_pa'] / 1e3:.3f} kPa, pb {figures['pb_pa'] / 1e3:.3f} kPa"
        )
        print(
            f"offsets: position {zero.position_m * 1e3:+.4f} mm, pa {zero.pa_pa:+.1f} Pa, pb {zero.pb_pa:+.1f} Pa"
            + ("" if station is None or a.dry_run else f"  → {station.path} (zero:)")
        )
    return 0
