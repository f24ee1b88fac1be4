"""Running a campaign: resume, dispatch to the cluster, collect the rows, write the summary."""

from __future__ import annotations

import contextlib
import shutil
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any, Optional

from tqdm import tqdm

from rig.batch.campaign.cluster import ClusterInfo, describe_workers, open_client, prepare_workers
from rig.batch.campaign.report import write_figures, write_summary
from rig.batch.campaign.rows import Journal, read_rows, rows_table
from rig.batch.campaign.spec import DONE, JOURNAL, PARQUET, PLAN_JSON, RUNS_DIR
from rig.batch.campaign.sweep import Campaign
from rig.batch.campaign.worker import _row_base, run_point
from rig.core.errors import Aborted, InputError
from rig.record import files as records
from rig.run.interrupts import interruptible


def default_out_dir(name: str) -> Path:
    return Path("logs") / f"{records.utc_stamp()}_campaign_{name}"


def check_campaign_dir(out_dir: Path, resume: bool) -> None:
    """A new campaign needs an empty or new directory; --resume needs one that holds a campaign."""
    if resume:
        if not out_dir.is_dir():
            raise InputError(f"--resume {out_dir}: no such directory")
        if not ((out_dir / PLAN_JSON).is_file() or (out_dir / PARQUET).is_file() or (out_dir / JOURNAL).is_file()):
            raise InputError(f"--resume {out_dir}: holds no campaign ({PLAN_JSON}, {PARQUET} or {JOURNAL})")
        return
    if out_dir.exists():
        if not out_dir.is_dir():
            raise InputError(f"--out {out_dir}: exists and is not a directory")
        if (out_dir / PLAN_JSON).exists() or (out_dir / JOURNAL).exists():
            raise InputError(f"--out {out_dir}: holds a campaign already; continue it with --resume {out_dir}")
        if any(out_dir.iterdir()):
            raise InputError(f"--out {out_dir}: exists and is not empty; choose a new directory")


def campaign_backends(campaign: Campaign) -> list[str]:
    names = {str((t["data"].get("backend") or {}).get("name") or "sim") for t in campaign.tasks}
    return sorted(names)


def campaign_controllers(campaign: Campaign) -> list[str]:
    return sorted({t["controller"] for t in campaign.tasks})


def run_campaign(
    campaign: Campaign,
    out_dir: Path,
    workers: Optional[int] = None,
    scheduler: Optional[str] = None,
    scheduler_file: Optional[Path] = None,
    connect_timeout_s: float = 10.0,
    resume: bool = False,
    retry_errors: bool = False,
    progress: bool = True,
    figures: bool = True,
    announce: Callable[[str], None] = lambda m: print(f"rig: {m}", file=sys.stderr, flush=True),
    checkpoint_s: float = 30.0,
) -> dict[str, Any]:
    """Run every task not yet done in ``out_dir`` on Dask; write ``campaign.parquet``, ``summary.md``,
    ``summary.json`` and the figures; return the summary. Ctrl-C (or SIGTERM) cancels what is queued and keeps
    what finished (the summary says ``interrupted``)."""
    out_dir = Path(out_dir)
    check_campaign_dir(out_dir, resume)
    out_dir.mkdir(parents=True, exist_ok=True)
    earlier = read_rows(out_dir) if resume else {}
    plan_keys = {t["key"] for t in campaign.tasks}
    done_outcomes = DONE if retry_errors else (*DONE, "ERROR")
    finished = {k: r for k, r in earlier.items() if k in plan_keys and r.get("outcome") in done_outcomes}
    stale = sum(1 for k in earlier if k not in plan_keys)
    todo = [t for t in campaign.tasks if t["key"] not in finished]
    if campaign.spec.keep != "metrics" or any(t["keep"] != "metrics" for t in todo):
        for t in todo:
            t["run_dir"] = str((out_dir / RUNS_DIR / t["key"]).resolve())
    started = records.utc_now()
    if not resume:
        shutil.copyfile(campaign.source, out_dir / "campaign.yaml")
    plan_meta = {
        "campaign": campaign.spec.name,
        "source": str(campaign.source),
        "overrides": list(campaign.overrides),
        "swept_columns": campaign.columns,
        "runs_planned": len(campaign.tasks),
        "points": campaign.n_points,
        "profiles": list(campaign.spec.profiles),
        "keep": todo[0]["keep"] if todo else campaign.spec.keep,
        "started_utc": started,
    }
    records.write_json(out_dir / PLAN_JSON, plan_meta)
    for n in campaign.notes:
        announce(n)
    if resume:
        announce(
            f"resuming {out_dir}: {len(finished)} of {len(campaign.tasks)} runs done, {len(todo)} to run"
            + (f"; {stale} earlier rows are not in this plan and are left out of {PARQUET}" if stale else "")
        )
    rows: dict[str, dict[str, Any]] = dict(finished)
    interrupted = False
    t0 = time.perf_counter()
    cluster_info: Optional[ClusterInfo] = None
    worker_reports: list[dict[str, Any]] = []
    run_wall_s = 0.0
    if todo:
        journal = Journal(out_dir / JOURNAL)
        try:
            with interruptible():
                with open_client(workers, scheduler, scheduler_file, connect_timeout_s, connect_timeout_s) as (
                    client,
                    info,
                ):
                    cluster_info = info
                    where = "LocalCluster" if info.kind == "local" else "scheduler"
                    announce(f"Dask {where} {info.address}, {info.workers} workers; dashboard {info.dashboard}")
                    worker_reports = prepare_workers(
                        client, campaign_controllers(campaign), campaign_backends(campaign), info.kind == "local"
                    )
                    announce(describe_workers(worker_reports))
                    interrupted, run_wall_s = _execute(
                        client, campaign, todo, rows, journal, progress, checkpoint_s, out_dir, announce
                    )
        except (KeyboardInterrupt, Aborted):
            interrupted = True
        finally:
            journal.close()
    wall_s = time.perf_counter() - t0
    index = {t["key"]: t["index"] for t in campaign.tasks}
    ordered = sorted(rows.values(), key=lambda r: index.get(r["key"], 1 << 60))
    records.write_table(out_dir / PARQUET, rows_table(campaign.columns, ordered))
    summary = {
        "campaign": campaign.spec.name,
        "source": str(campaign.source),
        "out_dir": str(out_dir),
        "started_utc": started,
        "wall_s": wall_s,
        "run_wall_s": run_wall_s,
        "interrupted": interrupted,
        "runs_planned": len(campaign.tasks),
        "runs_done_before": len(finished),
        "runs_this_time": len(rows) - len(finished),
        "swept_columns": campaign.columns,
        "cluster": None if cluster_info is None else cluster_info.__dict__,
        "workers": worker_reports,
        "counts": {k: sum(1 for r in ordered if r.get("outcome") == k) for k in ("PASS", "FAIL", "ERROR", "ABORTED")},
    }
    summary.update(write_summary(ordered, summary, out_dir))
    if figures:
        try:
            # one figure per swept variable (a factor, not each path it scales)
            primary = [v.name for v in campaign.variables]
            summary["figures"] = write_figures(ordered, primary, campaign.grid_columns, out_dir)
        except Exception as e:  # noqa: BLE001 - the table is written; a figure must not lose it
            announce(f"figures: {type(e).__name__}: {e}")
            summary["figures"] = []
    records.write_json(out_dir / "summary.json", summary)
    return summary


def _execute(
    client: Any,
    campaign: Campaign,
    todo: list[dict[str, Any]],
    rows: dict[str, dict[str, Any]],
    journal: Journal,
    progress: bool,
    checkpoint_s: float,
    out_dir: Path,
    announce: Callable[[str], None],
) -> tuple[bool, float]:
    """Submit every task, collect rows as they finish; returns (interrupted, wall time of the runs)."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    by_key = {}
    t_run = time.perf_counter()
    futures = client.map(run_point, todo, key=[f"rig-run-{t['key']}-{token}" for t in todo], pure=False, retries=0)
    for f, t in zip(futures, todo, strict=True):
        by_key[f.key] = t
    counts = {"PASS": 0, "FAIL": 0, "ERROR": 0, "ABORTED": 0}
    bar = tqdm(
        total=len(todo),
        desc=f"campaign {campaign.spec.name}",
        unit="run",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
        smoothing=0.1,
    )
    last_checkpoint = time.monotonic()
    pending = set(futures)
    try:
        for fut, result in as_completed(futures, loop=client.loop, with_results=True, raise_errors=False):
            pending.discard(fut)
            task = by_key[fut.key]
            if isinstance(result, dict):
                row = result
            else:  # the worker died or the task could not run: an ERROR row with the reason
                row = _row_base(task)
                row.update({"outcome": "ERROR", "reason": f"{type(result).__name__}: {result}", "worker": None})
                row["finished_utc"] = records.utc_now()
            rows[row["key"]] = row
            journal.add(row)
            counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
            bar.set_postfix_str(" ".join(f"{k} {v}" for k, v in counts.items() if v), refresh=False)
            bar.update(1)
            if time.monotonic() - last_checkpoint > checkpoint_s:
                index = {t["key"]: t["index"] for t in campaign.tasks}
                ordered = sorted(rows.values(), key=lambda r: index.get(r["key"], 1 << 60))
                records.write_table(out_dir / PARQUET, rows_table(campaign.columns, ordered))
                last_checkpoint = time.monotonic()
        return False, time.perf_counter() - t_run
    except (KeyboardInterrupt, Aborted):
        bar.close()
        announce(f"interrupted: cancelling {len(pending)} queued or running runs; the {len(rows)} finished are kept")
        with contextlib.suppress(Exception):
            client.cancel(list(pending), force=True)
        return True, time.perf_counter() - t_run
    finally:
        bar.close()


def campaign_exit_status(summary: dict[str, Any]) -> int:
    c = summary["counts"]
    if summary["interrupted"] or c["ERROR"] or c["ABORTED"]:
        return 3
    if c["FAIL"]:
        return 1
    return 0
