"""``rig check controller NAME`` / ``rig check backend NAME``: the conformance checkers from the command line."""

from __future__ import annotations

import argparse
import json
import time

from rig.cli.common import add_can_args, can_options
from rig.cli.junit import add_junit_arg
from rig.controllers import controller_class, controller_names
from rig.core.errors import InputError
from rig.drivers import backend_class, backend_names
from rig.record.junit import junit_document, write_junit_file
from rig.tools.check.backend import check_backend
from rig.tools.check.controller import check_controller
from rig.tools.check.report import junit_cases


def register(sub) -> None:
    p = sub.add_parser(
        "check",
        help="check a controller or a backend against the rig's contracts",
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
    p.set_defaults(handler=cmd_check)


def cmd_check(a: argparse.Namespace) -> int:
    if a.ticks < 10:
        raise InputError(f"--ticks: must be >= 10, got {a.ticks}")
    names = a.names
    if names == ["all"]:
        names = controller_names() if a.kind == "controller" else backend_names()
    # a name that resolves to nothing is bad input (exit 2), not a plugin that fails its checks (exit 1)
    for name in names:
        (controller_class if a.kind == "controller" else backend_class)(name)
    options = can_options(a) or None
    reports = []
    t0 = time.perf_counter()
    for name in names:
        if a.kind == "controller":
            reports.append(check_controller(name, ticks=a.ticks))
        else:
            reports.append(check_backend(name, options=options))
    if a.junit:
        doc = junit_document(
            f"rig.check.{a.kind}", junit_cases(reports), time_s=time.perf_counter() - t0,
            properties={"kind": a.kind, "names": ",".join(names)},
        )  # fmt: skip
        write_junit_file(a.junit, doc)
    if a.json:
        print(json.dumps([r.as_dict() for r in reports], indent=2))
    else:
        print("\n".join(r.format() for r in reports))
    return 0 if all(r.ok for r in reports) else 1
