"""``rig recover DIR``: complete the record of a run whose process died (kill -9, a crash, a power cut)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig.cli.parser import COMMAND_HELP
from rig.core.errors import RigError
from rig.record.schema import error_exit_status
from rig.run.journal import nothing_to_recover, recover


def register(sub) -> None:
    p = sub.add_parser(
        "recover",
        help=COMMAND_HELP["recover"],
        description="A run directory whose record.json still says RUNNING belongs to a process that died. This "
        "writes signals.parquet and timing.parquet from the journal that real-time runs keep (every row finished "
        "up to a fraction of a second before the process died) and completes the record with outcome ABORTED. "
        "A finished run whose signals.parquet could not be written (a full disk) gets its journal's rows back, its "
        "outcome kept. Other directories whose run finished are left alone. Commands that meet such a directory "
        "(rig run --out, rig replay) recover it first.",
    )
    p.add_argument("runs", metavar="RUN_DIR", nargs="+", type=Path, help="run directories")
    p.set_defaults(handler=cmd_recover)


def cmd_recover(a: argparse.Namespace) -> int:
    """Each directory in turn, whatever the one before it did; the worst status: 2 for one that is not a dead run's
    (or still going), 3 for one whose files could not be written (a full disk)."""
    status = 0
    for d in a.runs:
        try:
            rec = recover(d)
        except RigError as e:
            print(f"rig: error: {' '.join(str(e).splitlines())}", file=sys.stderr)
            status = max(status, error_exit_status(e))
            continue
        if rec is None:
            print(f"{d}: nothing to recover: {nothing_to_recover(d)}")
        else:
            print(f"{d}: {rec.outcome} — {(rec.recovered or {}).get('note') or rec.outcome_reason}")
    return status
