"""``rig view``: open saved recordings in the Rerun viewer."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.cli.parser import COMMAND_HELP
from rig.run.viewer import open_viewer, view_command


def register(sub) -> None:
    p = sub.add_parser(
        "view",
        help=COMMAND_HELP["view"],
        description="Open the run.rrd of one run, or of several side by side (e.g. ARC against ARNNC "
        "on the same profile), in the Rerun viewer with the rig's layout. Needs a display.",
    )
    p.add_argument("runs", metavar="RUN_DIR", nargs="+", type=Path, help="run directories (or .rrd files)")
    p.add_argument(
        "--print", dest="print_only", action="store_true", help="print the viewer command instead of running it"
    )
    p.set_defaults(handler=cmd_view)


def cmd_view(a: argparse.Namespace) -> int:
    if a.print_only:
        print(" ".join(view_command(a.runs)))
        return 0
    return open_viewer(a.runs)
