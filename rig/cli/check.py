"""``rig check controller NAME`` / ``rig check backend NAME``: the conformance checkers from the command line."""

from __future__ import annotations

import argparse
import json
import time

from rig.cli.arming import Motion as Arming
from rig.cli.arming import arm
from rig.cli.common import add_can_args, cli_can_options, station_arg
from rig.cli.junit import add_junit_arg
from rig.cli.parser import COMMAND_HELP
from rig.controllers import controller_class, controller_names
from rig.core.errors import InputError
from rig.drivers import backend_class, backend_names
from rig.profile.models import SafetySection
from rig.record.junit import junit_document, write_junit_file
from rig.run.rest import interlocks_of
from rig.run.station import resolve_station, station_options
from rig.tools.check.backend import MOTION_STEP_V, Motion, check_backend
from rig.tools.check.controller import check_controller
from rig.tools.check.report import junit_cases


def register(sub) -> None:
    p = sub.add_parser(
        "check",
        help=COMMAND_HELP["check"],
        description="Run the conformance checks a controller or backend must pass before it runs "
        "on a bench: for a controller, bit-identical output after reset(), no clock reads, stable "
        "diagnostics, a finite command in [0, 10] V for random valid inputs, step() cost within the "
        "period, learned-state round trip; for a backend, the lifecycle order, writes refused "
        "unless armed, the safe command arriving at the device on disarm, idempotent close, reads "
        "shaped as declared. NAME is a built-in name, an installed plugin or package.module:Class; "
        "'all' checks every registered one. Exit 0 if everything conforms, 1 otherwise, 2 for a name that "
        "resolves to nothing.",
    )
    p.add_argument("kind", choices=("controller", "backend"), help="what to check")
    p.add_argument("names", metavar="NAME", nargs="+", help="a name from rig list, package.module:Class, or all")
    p.add_argument("--ticks", type=int, default=3000, metavar="N", help="controller ticks per rollout (default 3000)")
    p.add_argument("--json", action="store_true", help="print the reports as JSON")
    add_junit_arg(p, "one case per check; FAIL a failure, SKIP skipped")
    add_can_args(p, emulator=True)
    p.add_argument(
        "--allow-motion",
        action="store_true",
        help=f"on a real plant, let the armed run move the piston: a command {MOTION_STEP_V:g} V from the valve's "
        "centre, every reading within the default interlocks (without it every command is the safe 5.0 V); asks "
        "to be armed, or --yes",
    )
    p.add_argument("--yes", action="store_true", help="with --allow-motion: arm a real cylinder without asking")
    p.set_defaults(handler=cmd_check)


def _motion(a: argparse.Namespace, name: str, options: dict | None, station) -> Motion:
    """How the armed run of backend ``name`` may drive its device: on a real plant nothing moves without
    --allow-motion, and with it only after arming (a terminal's yes, or --yes)."""
    if options is None:
        return Motion()
    cls = backend_class(name)
    cls.check_options(_setup(options))
    bench = resolve_station(name, cls, options, station, realtime=True)
    if not bench.real_plant:
        return Motion()
    safety = SafetySection()
    if a.allow_motion:
        doing = f"the backend's conformance checks with a {MOTION_STEP_V:g} V command from the centre for 0.15 s"
        arm(Arming(f"rig check backend {name}", bench, safety=[safety], doing=doing), a.yes)
    return Motion(real=True, allowed=bool(a.allow_motion), limits=interlocks_of(safety))


def _setup(options: dict):
    import numpy as np

    from rig.drivers.base import RunSetup
    from rig.plant.params import PlantParams

    return RunSetup(plant=PlantParams(), period_s=1e-3, n_ticks=1, seed=0, x0_m=0.0, dist_x_m=np.zeros(1),
                    options=dict(options))  # fmt: skip


def cmd_check(a: argparse.Namespace) -> int:
    if a.ticks < 10:
        raise InputError(f"--ticks: must be >= 10, got {a.ticks}")
    names = a.names
    if names == ["all"]:
        names = controller_names() if a.kind == "controller" else backend_names()
    # a name that resolves to nothing is bad input (exit 2), not a plugin that fails its checks (exit 1)
    for name in names:
        (controller_class if a.kind == "controller" else backend_class)(name)
    station = station_arg(a)
    options = {**station_options(station), **cli_can_options(a)} or None
    reports = []
    t0 = time.perf_counter()
    for name in names:
        if a.kind == "controller":
            reports.append(check_controller(name, ticks=a.ticks))
        else:
            reports.append(check_backend(name, options=options, motion=_motion(a, name, options, station)))
    if a.junit:
        doc = junit_document(
            f"rig.check.{a.kind}", junit_cases(reports), time_s=time.perf_counter() - t0,
            properties={"kind": a.kind, "names": ",".join(names)}, case_properties=a.junit_properties,
        )  # fmt: skip
        write_junit_file(a.junit, doc)
    if a.json:
        print(json.dumps([r.as_dict() for r in reports], indent=2))
    else:
        print("\n".join(r.format() for r in reports))
    return 0 if all(r.ok for r in reports) else 1
