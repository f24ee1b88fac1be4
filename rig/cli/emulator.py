"""``rig daq-emulator``: the simulated plant behind a CAN bus, behaving like the DAQ."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from pydantic import ValidationError

from rig.cli.common import add_can_args, can_options
from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError
from rig.drivers.can.backend import validate_options
from rig.drivers.can.device_emulator import DemoIoEmulator
from rig.drivers.can.device_emulator import parse_faults as io_faults
from rig.drivers.can.emulator import DaqEmulator, parse_faults
from rig.drivers.can.options import BUS_KEYS
from rig.drivers.canopen.emulator import CANopenEmulator
from rig.drivers.canopen.emulator import parse_faults as co_faults
from rig.drivers.sim import SimBackend
from rig.plant.params import PlantParams, preset_names, preset_overrides
from rig.profile.messages import validation_message


def register(sub) -> None:
    p = sub.add_parser(
        "daq-emulator",
        help=COMMAND_HELP["daq-emulator"],
        description="The simulated plant behind the bus, behaving like the DAQ: answers SYNC with "
        "SENSOR, applies VALVE_CMD, centres the valve after 10 ms without a valid command. --canopen: a CiA 401 "
        "analog I/O module instead (node --node-id, durand's CiA 301 stack: boot-up, heartbeat, SDO server, "
        "SYNC-triggered TPDOs, EMCY; its EDS is the rig's drivers/canopen/rig_daq401.eds); --demo-io: the "
        "DBC-mapped demo I/O box of drivers/can/demo_io.dbc. Runs until Ctrl-C. python-can's virtual bus is "
        "in-process only: for it use rig run --emulator.",
    )
    add_can_args(p, emulator=False)
    p.add_argument("--preset", default="faithful", help="plant preset (default faithful)")
    p.add_argument("--payload-kg", type=float, default=0.0)
    p.add_argument("--x0-m", type=float, default=-0.09, help="initial piston position (default −0.09 m)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration-s", type=float, default=3600.0, help="plant time available (default 1 h)")
    p.add_argument("--fault", dest="faults", action="append", default=[], metavar="KIND@TICK[:N]")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--canopen", action="store_true", help="a CANopen CiA 401 module (faults: hbloss, emcy, …)")
    kind.add_argument("--demo-io", action="store_true", help="the DBC-mapped demo I/O box (demo_io.dbc)")
    p.add_argument("--node-id", type=int, default=None, metavar="N",
                   help="--canopen: the node id (1..127; default the station's, else 5)")  # fmt: skip
    p.add_argument("--serial", type=lambda v: int(v, 0), default=0x401, metavar="N",
                   help="--canopen: the serial number in 0x1018 (default 0x401)")  # fmt: skip
    p.add_argument("--trigger", choices=("sync", "free"), default=None,
                   help="--demo-io: sample on IO_TRIGGER (sync, the default) or after each output (free)")  # fmt: skip
    p.set_defaults(handler=cmd_daq_emulator)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _device_from_station(a: argparse.Namespace, options: dict) -> None:
    """A station's backend: the emulator is the DAQ side of any; a canopen or dbc (demo_io.dbc) station says which
    device it is, its node id and trigger, unless the command line does (``options`` loses the backend's name)."""
    backend = options.pop("name", None)
    if backend == "canopen" and not a.demo_io:
        a.canopen = True
    elif backend == "dbc" and Path(str(options.get("dbc", ""))).name == "demo_io.dbc" and not a.canopen:
        a.demo_io = True
    if a.node_id is None:
        a.node_id = options.get("node_id", 5) if backend == "canopen" else 5
        if not isinstance(a.node_id, int) or isinstance(a.node_id, bool):
            raise InputError(f"backend.node_id: expected a CANopen node id (1..127), got {a.node_id!r}")
    if a.trigger is None:
        a.trigger = options.get("trigger", "sync") if backend == "dbc" else "sync"
        if a.trigger not in ("sync", "free"):
            raise InputError(f"backend.trigger: expected sync or free, got {a.trigger!r}")


def cmd_daq_emulator(a: argparse.Namespace) -> int:
    if a.preset not in preset_names():
        raise InputError(f"--preset: unknown plant preset {a.preset!r}; valid presets: {', '.join(preset_names())}")
    if not (math.isfinite(a.duration_s) and 0 < a.duration_s <= 7 * 86400):
        raise InputError(f"--duration-s: must be > 0 and at most a week (604800), got {a.duration_s}")
    if a.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {a.seed}")
    options = can_options(a)
    _device_from_station(a, options)
    cfg = validate_options({k: v for k, v in options.items() if k in BUS_KEYS or k == "config"}, 0.001)
    try:
        params = PlantParams(**{**preset_overrides(a.preset), "payload_kg": a.payload_kg, "x0_m": a.x0_m})
    except ValidationError as e:
        raise InputError(validation_message(e, "rig daq-emulator", model=PlantParams)) from None
    n_ticks = int(a.duration_s * 1000)
    emu: CANopenEmulator | DemoIoEmulator | DaqEmulator
    if a.canopen:
        if not 1 <= a.node_id <= 127:
            raise InputError(f"--node-id: expected a CANopen node id (1..127), got {a.node_id}")
        if not 0 <= a.serial <= 0xFFFFFFFF:
            raise InputError(f"--serial: expected a 32-bit number, got {a.serial}")
        emu = CANopenEmulator(cfg, params, 0.001, n_ticks, a.seed, a.x0_m, co_faults(a.faults), node_id=a.node_id,
                              serial=a.serial)  # fmt: skip
        what = f"CANopen CiA 401 node {a.node_id}"
    elif a.demo_io:
        emu = DemoIoEmulator(cfg, params, 0.001, n_ticks, a.seed, a.x0_m, io_faults(a.faults), trigger=a.trigger)
        what = f"demo I/O box (demo_io.dbc, trigger {a.trigger})"
    else:
        emu = DaqEmulator(cfg, params, 0.001, n_ticks, a.seed, a.x0_m, parse_faults(a.faults))
        what = "DAQ (daq.dbc)"
    # a Ctrl-C at any point after the bus opened (even before serving began) stops the emulator and its bus; so does
    # SIGTERM, a service manager's or a script's stop (a shell starts its background jobs with SIGINT ignored)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        SimBackend.warm_up()  # the plant's kernels loaded before it says it serves: its first answer is in time
        emu.start()  # the bus is open before the user is told it serves (a bus that cannot open is one line)
        print(
            f"daq-emulator on {cfg['interface']}/{cfg['channel']}: {what}, preset {a.preset}, seed {a.seed}; Ctrl-C "
            "stops",
            file=sys.stderr,
        )
        emu.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    print(f"daq-emulator: stopped after {emu.tick + 1} ticks", file=sys.stderr)
    return 0
