"""``rig compare``: run B against reference run A — what changed, what came out, and a gate for CI."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rig.analysis.compare import DEFAULT_METRICS, compare_runs, comparison_text, junit_cases
from rig.analysis.plots import FIGURE_SUFFIXES, run_figure
from rig.cli.junit import add_junit_arg
from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError
from rig.record.junit import junit_document, write_junit_file
from rig.record.read import open_run


def register(sub) -> None:
    p = sub.add_parser(
        "compare",
        help=COMMAND_HELP["compare"],
        description="Compare run B with reference run A: every field of the resolved profile, controller "
        "parameters, backend, plant, seed and versions that differs, then every metric with B/A and B−A. "
        "Exit 1 when a --metric regressed beyond --tolerance: for metrics where lower is better (s1rms_mm, "
        "s1m_mm, s1r_pct, convergence_s, true_*, and a real-time run's late_max_us, late_over_200us, late_over_period, "
        "missed_ticks, late_p99_us, work_p99_us) "
        "when B > A·(1 + tolerance), for others when |B − A| > tolerance·|A|; a metric B lacks counts as "
        "regressed. Also writes an overlaid figure of both runs.",
        epilog="exit status: 0 no regression, 1 a named metric regressed, 2 bad input (not a run, unknown "
        "metric, a reference without the metric)",
    )
    p.add_argument("a", metavar="RUN_A", help="the reference run (yesterday's, main's)")
    p.add_argument("b", metavar="RUN_B", help="the run under test")
    p.add_argument(
        "--metric",
        dest="metrics",
        action="append",
        metavar="NAME",
        help=f"a metric to gate on; repeatable (default: {', '.join(DEFAULT_METRICS)})",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=0.05,
        metavar="F",
        help="allowed relative worsening (default 0.05 = 5 %%; 0: any worsening fails)",
    )
    p.add_argument("--json", action="store_true", help="the comparison as JSON")
    add_junit_arg(p, "one case per gated metric; a regression a failure")
    p.add_argument("--plot", metavar="FILE.png", type=Path, help="the overlaid figure (default RUN_B/compare.png)")
    p.add_argument("--no-plot", action="store_true", help="no figure")
    p.set_defaults(handler=cmd_compare)


def cmd_compare(a: argparse.Namespace) -> int:
    ra, rb = open_run(a.a), open_run(a.b)
    c = compare_runs(ra, rb, a.metrics, a.tolerance)
    fig = None
    if not a.no_plot and ra.has_signals() and rb.has_signals():
        fig = a.plot or rb.path / "compare.png"
        if fig.suffix.lower() not in FIGURE_SUFFIXES or not fig.parent.is_dir():
            raise InputError(f"--plot {fig}: expected a {', '.join(FIGURE_SUFFIXES)} file in an existing directory")
        run_figure([ra, rb], fig, title=f"A: {ra.label}  vs  B: {rb.label}")
    if a.junit:
        props = {"a.run_dir": ra.path, "b.run_dir": rb.path, "a.outcome": ra.outcome, "b.outcome": rb.outcome}
        doc = junit_document(
            "rig.compare", junit_cases(c), time_s=0.0, properties=props, case_properties=a.junit_properties
        )
        write_junit_file(a.junit, doc)
    if a.json:
        d = c.as_dict()
        d["figure"] = str(fig) if fig else None
        print(json.dumps(d, indent=2, default=str))
    else:
        print(comparison_text(c))
        if fig:
            print(f"figure: {fig}")
    return c.exit_status
