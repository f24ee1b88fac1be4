"""``rig daq-emulator``: the simulated plant behind a CAN bus, behaving like the DAQ."""

from __future__ import annotations

import argparse
import math
import signal
import sys

from pydantic import ValidationError

from rig.cli.common import add_can_args, can_options
from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError
from rig.drivers.can.backend import validate_options
from rig.drivers.can.emulator import DaqEmulator, parse_faults
from rig.plant.params import PlantParams, preset_names, preset_overrides
from rig.profile.messages import validation_message


def register(sub) -> None:
    p = sub.add_parser(
        "daq-emulator",
        help=COMMAND_HELP["daq-emulator"],
        description="The simulated plant behind the bus, behaving like the DAQ: answers SYNC with "
        "SENSOR, applies VALVE_CMD, centres the valve after 10 ms without a valid command. Runs "
        "until Ctrl-C. python-can's virtual bus is in-process only: for it use rig run --emulator.",
    )
    add_can_args(p, emulator=False)
    p.add_argument("--preset", default="faithful", help="plant preset (default faithful)")
    p.add_argument("--payload-kg", type=float, default=0.0)
    p.add_argument("--x0-m", type=float, default=-0.09, help="initial piston position (default −0.09 m)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration-s", type=float, default=3600.0, help="plant time available (default 1 h)")
    p.add_argument("--fault", dest="faults", action="append", default=[], metavar="KIND@TICK[:N]")
    p.set_defaults(handler=cmd_daq_emulator)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def cmd_daq_emulator(a: argparse.Namespace) -> int:
    if a.preset not in preset_names():
        raise InputError(f"--preset: unknown plant preset {a.preset!r}; valid presets: {', '.join(preset_names())}")
    if not (math.isfinite(a.duration_s) and 0 < a.duration_s <= 7 * 86400):
        raise InputError(f"--duration-s: must be > 0 and at most a week (604800), got {a.duration_s}")
    if a.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {a.seed}")
    options = can_options(a)
    options.pop("name", None)  # a station file's backend name: the emulator is the DAQ side of any
    cfg = validate_options(options, 0.001)
    try:
        params = PlantParams(**{**preset_overrides(a.preset), "payload_kg": a.payload_kg, "x0_m": a.x0_m})
    except ValidationError as e:
        raise InputError(validation_message(e, "rig daq-emulator", model=PlantParams)) from None
    emu = DaqEmulator(cfg, params, 0.001, int(a.duration_s * 1000), a.seed, a.x0_m, parse_faults(a.faults))
    # a Ctrl-C at any point after the bus opened (even before serving began) stops the emulator and its bus; so does
    # SIGTERM, a service manager's or a script's stop (a shell starts its background jobs with SIGINT ignored)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        emu.start()  # the bus is open before the user is told it serves (a bus that cannot open is one line)
        print(
            f"daq-emulator on {cfg['interface']}/{cfg['channel']}: preset {a.preset}, seed {a.seed}; Ctrl-C stops",
            file=sys.stderr,
        )
        emu.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    print(f"daq-emulator: stopped after {emu.tick + 1} ticks", file=sys.stderr)
    return 0
