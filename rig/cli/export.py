"""``rig export``: a run's signals as CSV, MATLAB .mat or one Parquet file, for a colleague's tools."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.analysis.export import FORMATS, export_run
from rig.cli.parser import COMMAND_HELP
from rig.core.formats import comma_names
from rig.record.read import open_run


def register(sub) -> None:
    p = sub.add_parser(
        "export",
        help=COMMAND_HELP["export"],
        description="Write a run's signals (every tick) for analysis elsewhere. csv: a header row of the column "
        "names (the unit is in each name), then one row per tick, numbers in shortest round-trip form (floats "
        "always with a point or an exponent, so they read back as floats). mat (scipy.io.savemat): one column "
        "vector per signal, a 'units' struct, a 'record' struct (profile, controller, seed, outcome, metrics, ...) "
        "and 'record_json'. parquet: the signals in one file with the record in its metadata. mf4 (asammdf; pip "
        "install 'rig[mdf]'): ASAM MDF 4.10, one channel per signal with its unit, for measurement tools. Default "
        "file: RUN_DIR/<run name>.<format>.",
        epilog="exit status: 0 written, 2 bad input (not a run, unknown column, unwritable --out), 3 error",
    )
    p.add_argument("run", metavar="RUN_DIR", help="a run directory")
    p.add_argument("--format", "-f", choices=FORMATS, default="csv", help="csv (default), mat, parquet or mf4")
    p.add_argument("--out", "-o", metavar="FILE", type=Path, help="the file (or a directory) to write")
    p.add_argument(
        "--columns", metavar="A,B,...", help="only these columns, in this order (default: all; see rig show --json)"
    )
    p.add_argument("--timing", action="store_true", help="add each tick's lateness and work (late_us, work_us)")
    p.set_defaults(handler=cmd_export)


def cmd_export(a: argparse.Namespace) -> int:
    run = open_run(a.run)
    cols = comma_names(a.columns, "--columns", "column names (rig show --json lists them)")
    path, n_cols, n_rows = export_run(run, a.format, a.out, cols, a.timing)
    print(f"{path}: {n_cols} signals × {n_rows} ticks ({a.format}, {path.stat().st_size / 1e6:.1f} MB)")
    return 0
