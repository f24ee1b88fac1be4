"""``rig report``: one self-contained HTML page of a run, a suite or a campaign (and a PDF of it)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.analysis.report import REPORT_HTML, headless_chromium, write_report
from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help=COMMAND_HELP["report"],
        description="Write DIR/report.html: for a run its verdict, criteria, metrics, loop figures, signals figure, "
        "resolved profile, backend (station) and versions; for a suite or a campaign its summary (and Table 3) "
        "with every figure of the directory and the versions. Figures are embedded; the page loads nothing from "
        "the network. --pdf also prints it to PDF with headless Chromium (Debian: apt install chromium).",
        epilog="exit status: 0 written, 2 bad input (not a run, suite or campaign directory; no Chromium for --pdf; "
        "a run's signals.parquet missing or damaged: the page is still written, and says so where the figure would "
        "be)",
    )
    p.add_argument("dir", metavar="DIR", type=Path, help="a run, suite or campaign directory")
    p.add_argument(
        "--out",
        "-o",
        metavar="FILE.html",
        type=Path,
        help=f"the page to write, or a directory for {REPORT_HTML} in it (default DIR/{REPORT_HTML})",
    )
    p.add_argument("--pdf", action="store_true", help="also FILE.pdf beside the page, printed by headless Chromium")
    p.set_defaults(handler=cmd_report)


def cmd_report(a: argparse.Namespace) -> int:
    if a.out is not None and a.out.is_dir():  # --out DIR, as rig run and rig export take it
        a.out = a.out / REPORT_HTML
    if a.out is not None and (a.out.suffix.lower() != ".html" or not a.out.absolute().parent.is_dir()):
        raise InputError(f"--out {a.out}: expected a .html file in an existing directory")
    if not a.dir.is_dir():
        raise InputError(f"{a.dir}: not a directory")
    page, problems = write_report(a.dir, a.out)
    print(f"report: {page}")
    if a.pdf:
        pdf = page.with_suffix(".pdf")
        headless_chromium(page, pdf=pdf)
        print(f"pdf: {pdf}")
    if problems:
        # a damaged record is bad input (rig plot and rig export exit 2 on it too); the page is written all the
        # same, the rest of the run's record being worth reading, and it says what is damaged where it shows
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise InputError(f"{problems[0]}{more}; the page {page} says so")
    return 0
