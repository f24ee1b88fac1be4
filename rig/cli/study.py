"""``rig study``: every reading of a study file over its cases, controllers and seeds (``readings.md``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.batch.study.runner import ALL_SECTIONS, plan, report_again, run_study
from rig.batch.study.spec import READINGS_MD, STUDY_JSON, load_study
from rig.cli.common import add_set_args, spec_of_kind
from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT
from rig.core.errors import InputError
from rig.core.naming import stamped_dir
from rig.profile.catalog import spec_path
from rig.record.schema import aggregate_exit_status, ran_to_end


def register(sub) -> None:
    p = sub.add_parser(
        "study",
        help=COMMAND_HELP["study"],
        description="Run every reading of a study file (profiles/paper/study.yaml) over its cases × controllers × "
        "seeds in worker processes, then write readings.md (per reading: ordering ARNNC < ARC < DRC per seed, "
        "ARNNC at or below the paper, runs within 2x of the paper, ERROR runs, a physical reason per failing "
        "case, and the winner under the study's rule) and study.json beside the run records. Run records keep "
        "record.json and controller_state.json; signals are dropped after their signature is taken unless "
        "--keep-signals.",
        epilog=EPILOG_EXIT,
    )
    p.add_argument("study", metavar="STUDY", type=spec_path, help="study YAML file, or a shipped one (paper/study)")
    p.add_argument("--out", metavar="DIR", type=Path, help="study directory (default: a new one under logs/)")
    p.add_argument("--jobs", "--workers", dest="jobs", type=int, default=2, metavar="N",
                   help="worker processes (default 2); --workers is the same option")  # fmt: skip
    p.add_argument(
        "--sections",
        metavar="A,B",
        default=",".join(ALL_SECTIONS),
        help=f"which sections to run (default all: {','.join(ALL_SECTIONS)})",
    )
    p.add_argument("--keep-signals", action="store_true", help="keep every run's signals.parquet (~7 MB a run)")
    p.add_argument("--dry-run", action="store_true", help="check the study and print how many runs it plans")
    p.add_argument(
        "--report",
        metavar="DIR",
        type=Path,
        help="run nothing: analyse DIR/study.json of an earlier study again and rewrite DIR/readings.md",
    )
    add_set_args(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=cmd_study)


def cmd_study(a: argparse.Namespace) -> int:
    if a.jobs < 1:
        raise InputError(f"--jobs: must be >= 1, got {a.jobs}")
    sections = tuple(s.strip() for s in a.sections.split(",") if s.strip())
    bad = [s for s in sections if s not in ALL_SECTIONS]
    if bad or not sections:
        raise InputError(f"--sections: expected some of {', '.join(ALL_SECTIONS)}, got {a.sections!r}")
    a.study = spec_of_kind(a.study, "study")
    study = load_study(a.study, tuple(a.overrides or ()))
    tasks = plan(study, sections)
    if a.dry_run:
        # the sections this study has runs in: one it does not define plans nothing and is not named
        counts = {s: len(plan(study, (s,))) for s in sections}
        held = ", ".join(f"{s} {n}" for s, n in counts.items() if n) or "none"
        print(f"study {study.spec.name}: {len(tasks)} runs planned ({held})")
        return 0
    if a.report:
        res = report_again(study, a.report)
        out = a.report
    else:
        out = a.out or stamped_dir("study", study.spec.name)
        res = run_study(study, out, jobs=a.jobs, sections=sections, keep_signals=a.keep_signals, progress=not a.quiet)
    an = res["analysis"]
    errors = sum(1 for r in res["runs"] if not ran_to_end(r["outcome"], r.get("ended_by")))
    n = len(res["runs"])
    print(
        f"study {study.spec.name}: {n}/{res['runs_planned']} runs in {res['wall_s']:.1f} s wall with "
        f"{res.get('jobs', a.jobs)} "  # the jobs it ran with: --report shows an earlier run, not this command's
        f"jobs ({n / max(res['wall_s'], 1e-9):.2f} runs/s; the runs' own wall times add up to "
        f"{res.get('run_wall_sum_s', 0.0):.0f} s, median {res.get('run_wall_median_s', 0.0):.2f} s a run); "
        f"{errors} stopped early (ERROR or an interlock)" + (" (interrupted)" if res["interrupted"] else "")
    )
    if an.get("winner"):
        s = an["readings"][an["winner"]]
        print(
            f"winner under the rule: {an['winner']} (ordering {s['ordering']}, within 2x {s['within_2x']}/"
            f"{s['runs']}, ERROR {s['errors']})"
            + (
                ""
                if not an.get("shipped_differs")
                else f"; profiles as shipped differ in {len(an['shipped_differs'])} parameters"
            )
        )
    print(f"readings: {out / READINGS_MD}  (all runs: {out / STUDY_JSON})")
    # a study's runs are its data (a reading whose runs fail is a finding): its status says whether it ran to the end
    return aggregate_exit_status([], res["interrupted"], res.get("interrupted_by"))
