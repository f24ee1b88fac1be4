"""The ``rig`` command line.

Each command lives in its own module under ``rig/cli/`` with a ``register(subparsers)`` function; :data:`COMMANDS`
lists them in the order ``rig --help`` shows them. A command's handler gets the parsed arguments and returns the
exit status.

Exit status: 0 every criterion passed, 1 a criterion failed, 2 bad input (profile, suite, argument), 3 error or
abort (interlock trip, backend fault, exception, Ctrl-C). Bad input is one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
from importlib import metadata

from rig.cli import bench, catalog, check, emulator, run, suite, view
from rig.cli.common import EPILOG_EXIT, Parser
from rig.errors import RigError

#: the command modules, in --help order
COMMANDS = (run, suite, catalog, check, view, emulator, bench)


def version() -> str:
    try:
        return metadata.version("rig")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog="rig",
        description="Hardware-in-the-loop test rig for servo-pneumatic motion control: "
        "runs YAML test profiles at 1 kHz on a simulated plant or real hardware and writes a record "
        "of every run.",
        epilog=EPILOG_EXIT,
    )
    ap.add_argument("--version", action="version", version=f"rig {version()}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for module in COMMANDS:
        module.register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    if not a.command:
        ap.print_help()
        return 2
    try:
        return int(a.handler(a))
    except RigError as e:
        print(f"rig: error: {' '.join(str(e).splitlines())}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:
        print("rig: interrupted", file=sys.stderr)
        return 3
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error of the run
        sys.stderr.close()
        return 0
