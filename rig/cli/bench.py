"""``rig bench``: speed figures, measured side by side in one invocation."""

from __future__ import annotations

import argparse
import math

from rig.bench import main
from rig.errors import InputError


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="measure the simulation speed against a solve_ivp peer",
        description="Run the 40 s sine_025hz profile with the baseline controller in lockstep and "
        "the same plant integrated by scipy's solve_ivp once per tick, interleaved, and print the "
        "medians and their ratio.",
    )
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--repeats", type=int, default=3, metavar="N", help="interleaved repeats (default 3)")
    p.add_argument(
        "--peer-s", type=float, default=2.0, metavar="S", help="simulated seconds for the (slow) peer (default 2)"
    )
    p.add_argument(
        "--can",
        dest="can_s",
        nargs="?",
        type=float,
        const=20.0,
        default=None,
        metavar="S",
        help="also S seconds (default 20) of --realtime over the virtual CAN bus with the emulator",
    )
    p.add_argument(
        "--rerun",
        dest="rerun_s",
        nargs="?",
        type=float,
        const=20.0,
        default=None,
        metavar="S",
        help="also S seconds (default 20) of --realtime with --rerun off and save, and the paper suite both ways",
    )
    p.add_argument(
        "--soak",
        dest="soak_s",
        nargs="?",
        type=float,
        const=3600.0,
        default=None,
        metavar="S",
        help="only a soak: S seconds (default 3600) of --realtime with ARNNC on the sim backend, printing missed "
        "ticks, lateness p99/max and the control process's memory (RSS) after set-up and at the end",
    )
    p.set_defaults(handler=cmd_bench)


def cmd_bench(a: argparse.Namespace) -> int:
    if a.repeats < 1:
        raise InputError(f"--repeats: must be >= 1, got {a.repeats}")
    for opt, value, most in (
        ("--peer-s", a.peer_s, 600.0),
        ("--can", a.can_s, 86400.0),
        ("--rerun", a.rerun_s, 86400.0),
    ):
        if value is not None and not (math.isfinite(value) and 0 < value <= most):
            raise InputError(f"{opt}: must be > 0 and at most {most:g} seconds, got {value}")
    return main(a.json, a.repeats, a.peer_s, a.can_s, a.rerun_s, a.soak_s)
