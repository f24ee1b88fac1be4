"""``rig campaign``: a sweep × controllers × seeds on Dask, collected in ``campaign.parquet``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rig.batch.campaign.cluster import scheduler_address
from rig.batch.campaign.report import query_hint, stats_table, this_time
from rig.batch.campaign.runner import campaign_exit_status, check_selection, removed_on_bad_input, run_campaign
from rig.batch.campaign.spec import PARQUET
from rig.batch.campaign.sweep import load_campaign
from rig.cli.arming import bench_of_batch, serialised_jobs
from rig.cli.common import add_bench_args, add_selection_args, add_set_args, run_options, spec_of_kind, station_arg
from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT
from rig.core.errors import InputError
from rig.core.formats import runs_line
from rig.core.naming import stamped_dir
from rig.profile.catalog import spec_path
from rig.profile.load import profile_from_data
from rig.run.plan import RunRequest, resolve_uut
from rig.run.station import StationPlan


def add_cluster_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group(
        "Dask (default: an embedded LocalCluster on 127.0.0.1, one worker per core; a batch whose runs would take "
        "less than the cluster's start saves, a few seconds of work, runs in this process instead, and says so)"
    )
    g.add_argument(
        "--workers",
        "--jobs",
        dest="workers",
        type=int,
        metavar="N",
        help="LocalCluster worker processes, one thread each (default: cores); --jobs is the same option, the name "
        "rig suite and rig study use",
    )
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="submit to an existing Dask scheduler (tcp://HOST:8786), whose workers have the rig installed; "
        "start them with `dask scheduler` and `dask worker ADDRESS --nthreads 1` (one thread per process)",
    )
    g.add_argument("--scheduler-file", metavar="FILE", type=Path, help="the scheduler's --scheduler-file instead")
    g.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to reach the scheduler, and again to see its first worker (default 10)",
    )


def cluster_choice(a: argparse.Namespace) -> dict:
    given = [
        n
        for n, v in (("--workers", a.workers), ("--scheduler", a.scheduler), ("--scheduler-file", a.scheduler_file))
        if v is not None
    ]
    if len(given) > 1:
        raise InputError(f"{' and '.join(given)}: give only one (workers belong to a LocalCluster)")
    if a.workers is not None and a.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {a.workers}")
    if a.scheduler is not None and not a.scheduler.strip():
        raise InputError("--scheduler: empty address")
    if not 0 < a.connect_timeout < float("inf"):
        raise InputError(f"--connect-timeout: must be > 0, got {a.connect_timeout}")
    if a.scheduler is not None or a.scheduler_file is not None:  # before anything is written
        scheduler_address(a.scheduler, a.scheduler_file, a.connect_timeout)
    return {
        "workers": a.workers,
        "scheduler": a.scheduler,
        "scheduler_file": a.scheduler_file,
        "connect_timeout_s": a.connect_timeout,
    }


def on_bench(a: argparse.Namespace, command: str, tasks: list[dict], cluster: dict) -> tuple[StationPlan, dict]:
    """The bench of a campaign's (or a tune's) runs from the command line's options, checked (a real plant without
    --realtime is refused) and armed before anything starts, and the run options every task takes (empty: the
    profiles' own choice). On a bench with one plant outside the runs they go one after another in this process
    (said once when workers were asked for)."""
    ro = run_options(a)
    first: dict[str, dict] = {}
    for t in tasks:
        first.setdefault(str(t["source"]), t)
    requests = [
        RunRequest(profile_from_data(t["data"], t["source"], t.get("sha256", ""), tuple(t["overrides"])), **ro)
        for t in first.values()
    ]
    bench = bench_of_batch(command, requests, sorted({t["controller"] for t in tasks}), a.yes)
    if bench.serialised:
        asked = cluster.get("workers") or (2 if cluster.get("scheduler") or cluster.get("scheduler_file") else None)
        serialised_jobs(bench, asked, "--workers" if cluster.get("workers") else "--scheduler")
    else:
        ro["readout"] = "off"  # runs on Dask workers: no terminal of theirs to show it on
    chosen = any(v for k, v in ro.items() if k != "readout" and (k, v) != ("loop_engine", "auto"))
    return bench, (ro if chosen else {})


def register(sub) -> None:
    p = sub.add_parser(
        "campaign",
        help=COMMAND_HELP["campaign"],
        description="Expand the campaign's sweep (grid, zip, random / lhs / sobol over any profile field), "
        "validate every run, run them on Dask (an embedded LocalCluster, or --scheduler) with a progress bar, "
        "and write campaign.parquet (one row per run: key, swept values, controller, seed, outcome, metrics, "
        "wall time, worker), summary.md, summary.json and figures. Ctrl-C cancels what is queued and keeps what "
        "finished; --resume DIR runs only what is missing.",
        epilog=EPILOG_EXIT,
    )
    p.add_argument(
        "campaign",
        metavar="CAMPAIGN",
        type=spec_path,
        help="campaign YAML file, or a shipped one (campaigns/robustness)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--out", metavar="DIR", type=Path, help="campaign directory (default: a new one under logs/)")
    g.add_argument("--resume", metavar="DIR", type=Path, help="continue the campaign in DIR: run only missing keys")
    p.add_argument("--retry-errors", action="store_true", help="with --resume: run ERROR rows again too")
    p.add_argument(
        "--keep",
        choices=("metrics", "signals", "all"),
        help="per-run files: metrics (the row only; the default unless the file says keep:), signals "
        "(DIR/runs/KEY/ with record.json, signals.parquet, timing.parquet), all (also run.rrd)",
    )
    p.add_argument("--dry-run", action="store_true", help="validate and print the plan; run nothing")
    p.add_argument("--json", action="store_true", help="print the summary (counts, per-controller statistics, the "
                   "cluster, the selection) as JSON instead of the table")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar, no live readout")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    add_selection_args(p, "campaign")
    add_set_args(p)
    add_cluster_args(p)
    add_bench_args(p)
    p.set_defaults(handler=cmd_campaign)


def cmd_campaign(a: argparse.Namespace) -> int:
    if a.retry_errors and not a.resume:
        raise InputError("--retry-errors: only with --resume DIR")
    cluster = cluster_choice(a)
    a.campaign = spec_of_kind(a.campaign, "campaign")
    campaign = load_campaign(a.campaign, tuple(a.overrides), keep=a.keep)
    n_ctl = len({t["controller"] for t in campaign.tasks})
    print(
        f"campaign {campaign.spec.name}: {campaign.n_points} points × {len(campaign.spec.profiles)} profiles, "
        f"{n_ctl} controllers, {len(campaign.tasks)} runs"
        + (f" (swept: {', '.join(campaign.columns)})" if campaign.columns else ""),
        file=sys.stderr if a.json else sys.stdout,  # --json: stdout holds the JSON only
    )
    check_selection(campaign, a.k, a.maxfail)
    if a.dry_run:  # before the bench is armed: a dry run moves nothing and asks nothing
        for note in campaign.notes:
            print(f"  note: {note}")
        return 0
    bench, ro = on_bench(a, f"rig campaign {campaign.spec.name}", campaign.tasks, cluster)
    uut = resolve_uut(a.dut, a.operator, station_arg(a))
    for t in campaign.tasks:
        if ro:
            t["run_options"] = ro
        t["uut"] = uut  # every row says whose run it was, one that never started too
    out = a.resume or a.out or stamped_dir("campaign", campaign.spec.name)
    with removed_on_bad_input(out, a.resume is not None):
        summary = run_campaign(
            campaign,
            out,
            resume=a.resume is not None,
            retry_errors=a.retry_errors,
            progress=not a.quiet,
            figures=not a.no_figures,
            serial=bench.serialised,
            select=a.k,
            maxfail=a.maxfail,
            uut=uut,
            **cluster,
        )
    if a.json:
        print(json.dumps(summary, indent=2, default=str))
        return campaign_exit_status(summary)
    print(stats_table(summary["controllers"], fmt="simple") if summary["controllers"] else "(no runs)")
    c = summary["counts"]
    print(
        f"\n{runs_line(sum(c.values()), summary['runs_planned'], c)}; {this_time(summary)}"
        + (" (interrupted)" if summary["interrupted"] else "")
    )
    sel = summary.get("selection") or {}
    if sel.get("stopped_at_maxfail"):
        print(f"stopped at --maxfail {sel['maxfail']}")
    if summary["interrupted"] or sel.get("stopped_at_maxfail") or sel.get("deselected"):
        print(f"the rest: rig campaign {a.campaign} --resume {out}")
    print(f"table: {out / PARQUET}   summary: {out / 'summary.md'}   figures: {len(summary.get('figures', []))}")
    print(f"query: {query_hint(out / PARQUET)}")
    return campaign_exit_status(summary)
