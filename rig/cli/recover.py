"""``rig recover DIR``: complete the record of a run whose process died (kill -9, a crash, a power cut)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.core.errors import InputError
from rig.record.schema import EXIT_BAD_INPUT
from rig.run.journal import nothing_to_recover, recover


def register(sub) -> None:
    p = sub.add_parser(
        "recover",
        help="complete the record of a run whose process died",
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
    bad = 0
    for d in a.runs:
        try:
            rec = recover(d)
        except InputError as e:
            print(f"rig: error: {e}")
            bad += 1
            continue
        if rec is None:
            print(f"{d}: nothing to recover: {nothing_to_recover(d)}")
        else:
            print(f"{d}: {rec.outcome} — {(rec.recovered or {}).get('note') or rec.outcome_reason}")
    return EXIT_BAD_INPUT if bad else 0
