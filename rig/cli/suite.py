"""``rig suite``: every profile × controller of a suite file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rig.batch.suite import (
    SUMMARY_JSON,
    Suite,
    load_suite,
    run_suite,
    selected_cases,
    suite_exit_status,
    summary_table,
)
from rig.cli.arming import bench_of_batch, serialised_jobs
from rig.cli.common import (
    add_bench_args,
    add_run_args,
    add_selection_args,
    command_line_overrides,
    plant_overlay,
    run_options,
    spec_of_kind,
)
from rig.cli.junit import add_junit_arg
from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT
from rig.controllers import controller_class
from rig.core.errors import InputError
from rig.core.formats import comma_names, count_of, runs_line
from rig.core.naming import stamped_dir
from rig.core.writable import make_out_dir
from rig.profile.catalog import spec_path
from rig.profile.overrides import overrides_for_other_controllers
from rig.record.schema import Outcome
from rig.run.plan import RunRequest


def register(sub) -> None:
    p = sub.add_parser(
        "suite",
        help=COMMAND_HELP["suite"],
        description="Run every profile of a suite with every controller, show progress, then a "
        "table, and write summary.json and summary.md (and --junit) beside the run records.",
        epilog=EPILOG_EXIT,
    )
    p.add_argument(
        "suite", metavar="SUITE", type=spec_path, help="suite YAML file, or a shipped one by name (paper/suite)"
    )
    p.add_argument("--controllers", metavar="A,B,C", help="controllers to run (default: the suite's list)")
    p.add_argument("--out", metavar="DIR", type=Path, help="suite directory (default: a new one under logs/)")
    p.add_argument(
        "--jobs",
        "--workers",
        dest="jobs",
        type=int,
        default=1,
        metavar="N",
        help="worker processes (default 1); --workers is the same option, the name rig campaign and rig tune use",
    )
    add_selection_args(p, "suite")
    add_junit_arg(p, "a case per run; FAIL a failure, ERROR an error, what an interrupt cut off skipped")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no live readout")
    p.add_argument("--json", action="store_true", help="print the summary (counts, every run's outcome, reason, "
                   "metrics and record) as JSON instead of the table")  # fmt: skip
    p.add_argument("--dry-run", action="store_true", help="validate the suite and print the runs it would do "
                   "(after -k); run and write nothing")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="replace an earlier suite (and its runs) in --out")
    p.add_argument(
        "--rerun",
        metavar="MODE",
        default="off",
        choices=("off", "save"),
        help="off (default) or save: one run.rrd per run for rig view (~22 MB per 40 s run; the paper suite "
        "then writes ~1.2 GB instead of ~290 MB)",
    )
    add_run_args(p)
    add_bench_args(p)
    p.set_defaults(handler=cmd_suite)


def _megabytes(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def cmd_suite(a: argparse.Namespace) -> int:
    _check_args(a)
    ro = run_options(a)
    a.suite = spec_of_kind(a.suite, "suite")
    suite = load_suite(a.suite, tuple(a.overrides), plant_overlay(a))
    ctls = _controllers(a, suite)
    cases, _ = selected_cases(suite, ctls, a.k, a.maxfail)  # bad -k or --maxfail: one line before anything is written
    if a.dry_run:
        for prof, ctl in cases:
            print(f"{prof.name}[{ctl}]  {prof.source}  {prof.spec.duration_s:g} s")
        print(f"{count_of(len(cases), 'run')} of suite {suite.spec.name}; nothing run (--dry-run)")
        return 0
    bench = bench_of_batch(f"rig suite {suite.spec.name}", [RunRequest(p, **ro) for p in suite.profiles], ctls, a.yes)
    jobs = serialised_jobs(bench, a.jobs, "--jobs")
    out = a.out or stamped_dir("suite", suite.spec.name)
    _check_out(out, a.overwrite)
    summary = run_suite(
        suite, ctls, out, jobs=jobs, seed=a.seed, progress=not a.quiet and not (a.realtime and jobs == 1),
        rerun=a.rerun, overwrite=a.overwrite, junit=a.junit, junit_properties=a.junit_properties, run_options=ro,
        select=a.k, maxfail=a.maxfail,
    )  # fmt: skip
    if a.json:
        print(json.dumps(summary, indent=2, default=str))
        return suite_exit_status(summary)
    _print_summary(summary)
    for e in summary.get("report_errors", []):
        print(f"rig: suite: the report's {e['stage']} was not written: {e['error']}"[:500], file=sys.stderr)
    if a.junit:
        print(f"junit: {a.junit}")
    print(f"records: {out}/  (summary.json, summary.md; {_megabytes(out):.0f} MB written)")
    if "table3.md" in summary.get("report", []):
        print(f"Table 3: {out / 'table3.md'}  ({len(summary['report']) - 1} figures beside it)")
    return suite_exit_status(summary)


def _check_args(a: argparse.Namespace) -> None:
    if a.jobs < 1:
        raise InputError(f"--jobs: must be >= 1, got {a.jobs}")
    if a.seed is not None and a.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {a.seed}")


def _controllers(a: argparse.Namespace, suite: Suite) -> list[str]:
    """--controllers (or the suite's); a --set for a controller the suite does not run would be silently ignored,
    so it is refused (an overrides file may name several)."""
    ctls = comma_names(a.controllers, "--controllers", "controller names") or list(suite.spec.controllers)
    names = set(ctls)
    for c in ctls:
        try:
            names.add(controller_class(c).name)
        except InputError as e:
            raise InputError(f"--controllers: {e}") from None
    ignored = overrides_for_other_controllers(command_line_overrides(a), names)
    if ignored:
        raise InputError(
            f"--set {ignored[0].split('=', 1)[0]}: this suite runs {', '.join(ctls)}, so these parameters would be "
            "ignored; add the controller with --controllers or drop the --set"
        )
    return ctls


def _check_out(out: Path, overwrite: bool) -> None:
    if out.is_file():
        raise InputError(f"--out {out}: exists and is not a directory")
    if (out / SUMMARY_JSON).exists() and not overwrite:
        raise InputError(f"--out {out}: holds an earlier suite; choose a new directory, or --overwrite to replace it")
    make_out_dir(out)


def _print_summary(summary: dict) -> None:
    print(summary_table(summary))
    c = summary["counts"]
    print(
        f"\n{runs_line(len(summary['runs']), summary['cases_planned'], c)} in {summary['wall_s']:.1f} s"
        + (" (interrupted)" if summary["interrupted"] else "")
    )
    sel = summary.get("selection") or {}
    if sel.get("k") is not None:
        print(f"  -k {sel['k']}: {count_of(sel['deselected'], 'run')} deselected")
    if sel.get("stopped_at_maxfail"):
        left = summary["cases_planned"] - len(summary["runs"])
        print(f"  stopped at --maxfail {sel['maxfail']}: {count_of(left, 'run')} not run")
    for r in summary["runs"]:
        if r["outcome"] != Outcome.PASS:
            print(f"  {r['outcome']} {r['profile']} × {r['controller']}: {r['reason']}")
