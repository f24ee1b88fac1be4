"""Running a campaign: resume, dispatch to the cluster, collect the rows, write the summary."""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from rig.batch.campaign.cluster import ClusterInfo, describe_workers, in_process_note, open_client, prepare_workers
from rig.batch.campaign.report import write_figures, write_summary
from rig.batch.campaign.rows import RowLog, read_rows, rows_table
from rig.batch.campaign.spec import DONE, PARQUET, PLAN_JSON, ROWS_LOG, RUNS_DIR
from rig.batch.campaign.sweep import Campaign
from rig.batch.campaign.worker import run_point
from rig.batch.jobs import announce_stderr, task_row
from rig.batch.progress import progress_bar
from rig.core.errors import Aborted, InputError
from rig.core.formats import count_of
from rig.core.selection import keyword_matcher, run_names
from rig.core.writable import check_batch_dir, make_out_dir
from rig.record import files as records
from rig.record.schema import ENDED, Outcome, counts_exit_status
from rig.run.interrupts import first_signal_since, interruptible, signals_seen

Announce = Callable[[str], None]
OUTCOMES = ENDED


def check_campaign_dir(out_dir: Path, resume: bool) -> None:
    """A new campaign needs an empty or new directory; --resume needs one that holds a campaign (the batch
    commands' one guard: :func:`rig.core.writable.check_batch_dir`)."""
    check_batch_dir(out_dir, "campaign", (PLAN_JSON, PARQUET, ROWS_LOG), resume=resume)


def campaign_backends(campaign: Campaign) -> list[str]:
    names = {str((t["data"].get("backend") or {}).get("name") or "sim") for t in campaign.tasks}
    return sorted(names)


def campaign_controllers(campaign: Campaign) -> list[str]:
    return sorted({t["controller"] for t in campaign.tasks})


@dataclass
class _Progress:
    """What a campaign has done so far: the rows by key (the earlier ones of a resume first), and the cluster's."""

    finished_before: int
    rows: dict[str, dict[str, Any]]
    interrupted: bool = False
    interrupted_by: Optional[str] = None  # the signal that stopped it (SIGINT, SIGTERM)
    run_wall_s: float = 0.0
    cluster: Optional[ClusterInfo] = None
    workers: list[dict[str, Any]] = field(default_factory=list)
    maxfail: Optional[int] = None  # --maxfail: no run starts after this many did not pass
    failed: int = 0  # runs of this invocation that did not pass (FAIL or ERROR)
    stopped_at_maxfail: bool = False

    def count(self, row: dict[str, Any]) -> bool:
        """Count ``row``; True when ``--maxfail`` is reached by it (the campaign then starts no further run)."""
        self.failed += row.get("outcome") in (Outcome.FAIL, Outcome.ERROR)
        return self.maxfail is not None and self.failed >= self.maxfail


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
    announce: Announce = announce_stderr,
    checkpoint_s: float = 30.0,
    serial: bool = False,
    select: Optional[str] = None,
    maxfail: Optional[int] = None,
    uut: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:
    """Run every task not yet done in ``out_dir`` (and selected by ``-k select``) on Dask, none after ``maxfail``
    runs did not pass; write ``campaign.parquet``, ``summary.md``, ``summary.json`` and the figures; return the
    summary. Ctrl-C (or SIGTERM) cancels what is queued and keeps what finished (the summary says ``interrupted``).
    ``serial``: one plant outside the runs (a bench): the runs go one after another in this process, no cluster; so
    do a batch too small for a cluster to pay for itself, unless ``workers`` or a scheduler is given
    (:func:`~rig.batch.campaign.cluster.in_process_note`, said once). Raises :class:`InputError` for an output
    directory that does not fit (:func:`check_campaign_dir`) or a cluster that cannot be reached. ``uut``: the DUT,
    operator and station of this command's runs (:func:`rig.run.plan.resolve_uut`), in ``summary.json``; each row
    has its own.
    """
    out_dir = Path(out_dir)
    check_campaign_dir(out_dir, resume)
    make_out_dir(out_dir, "--resume" if resume else "--out")  # bad input, before any run
    finished, todo = _todo(campaign, out_dir, resume, retry_errors, announce)
    deselected = 0
    if select is not None:  # left to a later --resume: the plan stays the campaign's
        matches = keyword_matcher(select)
        kept = [t for t in todo if matches(run_names(t["profile"], t["controller"]))]
        deselected, todo = len(todo) - len(kept), kept
        announce(f"-k {select}: {count_of(len(todo), 'run')} selected, {deselected} deselected")
    started = records.utc_now()
    if not resume:
        shutil.copyfile(campaign.source, out_dir / "campaign.yaml")
    records.write_json(out_dir / PLAN_JSON, _plan_meta(campaign, todo, started))
    for n in campaign.notes:
        announce(n)
    done = _Progress(len(finished), dict(finished), maxfail=maxfail)
    t0 = time.perf_counter()
    here = None if serial else in_process_note(todo, workers, scheduler or scheduler_file, os.cpu_count() or 1)
    if here is not None:
        announce(here)
    if todo and (serial or here is not None):
        run_here(campaign, todo, done, out_dir, progress, checkpoint_s)
    elif todo:
        _run_on_cluster(campaign, todo, done, out_dir, progress, checkpoint_s, announce,
                        dict(workers=workers, scheduler=scheduler, scheduler_file=scheduler_file,
                             connect_timeout_s=connect_timeout_s, wait_workers_s=connect_timeout_s))  # fmt: skip
    summary = _write_outputs(campaign, out_dir, done, started, time.perf_counter() - t0, figures, announce,
                             {"k": select, "deselected": deselected, "maxfail": maxfail}, uut)  # fmt: skip
    return summary


def check_selection(campaign: Campaign, select: Optional[str], maxfail: Optional[int]) -> None:
    """Refuse (InputError) a ``-k`` that does not parse or selects none of the campaign's runs, and a ``maxfail``
    < 1: before anything is written."""
    if select is not None:
        matches = keyword_matcher(select)
        if not any(matches(run_names(t["profile"], t["controller"])) for t in campaign.tasks):
            names = sorted({f"{t['profile']}[{t['controller']}]" for t in campaign.tasks})
            raise InputError(f"-k {select!r}: selects none of the campaign's {len(campaign.tasks)} runs "
                             f"({', '.join(names[:4])}{', …' if len(names) > 4 else ''})")  # fmt: skip
    if maxfail is not None and maxfail < 1:
        raise InputError(f"--maxfail: must be >= 1, got {maxfail}")


def _todo(
    campaign: Campaign, out_dir: Path, resume: bool, retry_errors: bool, announce: Announce
) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    """The rows a resumed campaign keeps (by key) and the tasks still to run (with their run directories when
    per-run files are kept)."""
    earlier = read_rows(out_dir) if resume else {}
    plan_keys = {t["key"] for t in campaign.tasks}
    done_outcomes = DONE if retry_errors else (*DONE, Outcome.ERROR)
    finished = {k: r for k, r in earlier.items() if k in plan_keys and r.get("outcome") in done_outcomes}
    todo = [t for t in campaign.tasks if t["key"] not in finished]
    if campaign.spec.keep != "metrics" or any(t["keep"] != "metrics" for t in todo):
        for t in todo:
            t["run_dir"] = str((out_dir / RUNS_DIR / t["key"]).resolve())
    if resume:
        stale = sum(1 for k in earlier if k not in plan_keys)
        announce(
            f"resuming {out_dir}: {len(finished)} of {len(campaign.tasks)} runs done, {len(todo)} to run"
            + (f"; {stale} earlier rows are not in this plan and are left out of {PARQUET}" if stale else "")
        )
    return finished, todo


def _plan_meta(campaign: Campaign, todo: list[dict[str, Any]], started: str) -> dict[str, Any]:
    return {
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


def _run_on_cluster(
    campaign: Campaign,
    todo: list[dict[str, Any]],
    done: _Progress,
    out_dir: Path,
    progress: bool,
    checkpoint_s: float,
    announce: Announce,
    cluster: dict[str, Any],
) -> None:
    """Open the cluster, load every worker's kernels, run ``todo``; every row goes to ``rows.jsonl`` as it comes.
    Ctrl-C or SIGTERM at any moment ends it with ``done.interrupted``."""
    log = RowLog(out_dir / ROWS_LOG)
    mark = signals_seen()
    try:
        with interruptible(stop_at_end=True), open_client(**cluster) as (client, info):
            done.cluster = info
            where = "LocalCluster" if info.kind == "local" else "scheduler"
            announce(f"Dask {where} {info.address}, {info.workers} workers; dashboard {info.dashboard}")
            done.workers = prepare_workers(
                client, campaign_controllers(campaign), campaign_backends(campaign), info.kind == "local"
            )
            announce(describe_workers(done.workers))
            _execute(client, campaign, todo, done, log, progress, checkpoint_s, out_dir, announce)
    except (KeyboardInterrupt, Aborted):
        done.interrupted = True
    finally:
        log.close()
        done.interrupted_by = first_signal_since(mark) if done.interrupted else None


def _ordered(campaign: Campaign, rows: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows in plan order (rows of an earlier plan last)."""
    index = {t["key"]: t["index"] for t in campaign.tasks}
    return sorted(rows.values(), key=lambda r: index.get(r["key"], 1 << 60))


def _write_table(campaign: Campaign, out_dir: Path, rows: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    ordered = _ordered(campaign, rows)
    records.write_table(out_dir / PARQUET, rows_table(campaign.columns, ordered))
    return ordered


def _write_outputs(
    campaign: Campaign,
    out_dir: Path,
    done: _Progress,
    started: str,
    wall_s: float,
    figures: bool,
    announce: Announce,
    selection: Optional[dict[str, Any]] = None,
    uut: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:
    """campaign.parquet, summary.md, the figures and summary.json; returns the summary."""
    ordered = _write_table(campaign, out_dir, done.rows)
    summary = {
        "campaign": campaign.spec.name,
        "source": str(campaign.source),
        "out_dir": str(out_dir),
        "started_utc": started,
        "wall_s": wall_s,
        "run_wall_s": done.run_wall_s,
        "interrupted": done.interrupted,
        "interrupted_by": done.interrupted_by,
        "runs_planned": len(campaign.tasks),
        "runs_done_before": done.finished_before,
        "runs_this_time": len(done.rows) - done.finished_before,
        "swept_columns": campaign.columns,
        "cluster": None if done.cluster is None else done.cluster.__dict__,
        "workers": done.workers,
        "counts": {k: sum(1 for r in ordered if r.get("outcome") == k) for k in OUTCOMES},
        "selection": {**(selection or {}), "stopped_at_maxfail": done.stopped_at_maxfail},
        **({} if uut is None else {"uut": dict(uut)}),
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


def lost_row(task: dict[str, Any], error: BaseException) -> dict[str, Any]:
    """The ERROR row of a task whose worker died or that could not run (what Dask returned instead of a row)."""
    row = task_row(task)
    row.update({"outcome": Outcome.ERROR, "reason": f"{type(error).__name__}: {error}", "worker": None})
    row["finished_utc"] = records.utc_now()
    return row


def _execute(
    client: Any,
    campaign: Campaign,
    todo: list[dict[str, Any]],
    done: _Progress,
    log: RowLog,
    progress: bool,
    checkpoint_s: float,
    out_dir: Path,
    announce: Announce,
) -> None:
    """Submit every task, collect rows as they finish (the table rewritten every ``checkpoint_s``); sets
    ``done.run_wall_s``, and ``done.interrupted`` on Ctrl-C or SIGTERM (what is queued or running is cancelled)."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    t_run = time.perf_counter()
    futures = client.map(run_point, todo, key=[f"rig-run-{t['key']}-{token}" for t in todo], pure=False, retries=0)
    by_key = {f.key: t for f, t in zip(futures, todo, strict=True)}
    counts = dict.fromkeys(OUTCOMES, 0)
    bar = progress_bar(total=len(todo), desc=f"campaign {campaign.spec.name}", unit="run", file=sys.stderr,
               disable=not progress, dynamic_ncols=True, smoothing=0.1)  # fmt: skip
    last_checkpoint = time.monotonic()
    pending = set(futures)
    try:
        for fut, result in as_completed(futures, loop=client.loop, with_results=True, raise_errors=False):
            pending.discard(fut)
            row = result if isinstance(result, dict) else lost_row(by_key[fut.key], result)
            done.rows[row["key"]] = row
            log.add(row)
            counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
            bar.set_postfix_str(" ".join(f"{k} {v}" for k, v in counts.items() if v), refresh=False)
            bar.update(1)
            if done.count(row):
                done.stopped_at_maxfail = bool(pending)
                if pending:
                    announce(f"--maxfail {done.maxfail} reached: cancelling {count_of(len(pending), 'run')} queued "
                             "or running; --resume runs them")  # fmt: skip
                    with contextlib.suppress(Exception):
                        client.cancel(list(pending), force=True)
                break
            if time.monotonic() - last_checkpoint > checkpoint_s:
                _write_table(campaign, out_dir, done.rows)
                last_checkpoint = time.monotonic()
    except (KeyboardInterrupt, Aborted):
        bar.close()
        announce(
            f"interrupted: cancelling {len(pending)} queued or running runs; the {len(done.rows)} finished are kept"
        )
        with contextlib.suppress(Exception):
            client.cancel(list(pending), force=True)
        done.interrupted = True
    finally:
        bar.close()
        done.run_wall_s = time.perf_counter() - t_run


def run_here(
    campaign: Campaign, todo: list[dict[str, Any]], done: _Progress, out_dir: Path, progress: bool, checkpoint_s: float
) -> None:
    """The runs one after another in this process (a bench: one plant, one run at a time), each row to
    ``rows.jsonl`` as it comes; a run that ends ABORTED (Ctrl-C, SIGTERM) stops the campaign with
    ``done.interrupted``."""
    log = RowLog(out_dir / ROWS_LOG)
    counts = dict.fromkeys(OUTCOMES, 0)
    bar = progress_bar(total=len(todo), desc=f"campaign {campaign.spec.name}", unit="run", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)  # fmt: skip
    t_run = time.perf_counter()
    last_checkpoint = time.monotonic()
    mark = signals_seen()
    aborted_by = None
    try:
        with interruptible():
            for task in todo:
                row = run_point(task)
                done.rows[row["key"]] = row
                log.add(row)
                counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
                bar.set_postfix_str(" ".join(f"{k} {v}" for k, v in counts.items() if v), refresh=False)
                bar.update(1)
                if row["outcome"] == Outcome.ABORTED:
                    done.interrupted = True
                    aborted_by = row.get("ended_by")
                    break
                if done.count(row):
                    done.stopped_at_maxfail = len(done.rows) - done.finished_before < len(todo)
                    break
                if time.monotonic() - last_checkpoint > checkpoint_s:
                    _write_table(campaign, out_dir, done.rows)
                    last_checkpoint = time.monotonic()
    except (KeyboardInterrupt, Aborted):
        done.interrupted = True
    finally:
        bar.close()
        log.close()
        done.run_wall_s = time.perf_counter() - t_run
        if done.interrupted:  # the signal's exit status (130, 143), as on a cluster: not a run's ERROR
            by = first_signal_since(mark) or aborted_by
            done.interrupted_by = by if by in ("SIGINT", "SIGTERM") else None


def campaign_exit_status(summary: dict[str, Any]) -> int:
    """The campaign's exit status: the one table's rule for many runs (:func:`rig.record.schema.counts_exit_status`)."""
    return counts_exit_status(summary["counts"], summary["interrupted"], summary.get("interrupted_by"))


@contextlib.contextmanager
def removed_on_bad_input(out_dir: Path, resume: bool) -> Iterator[None]:
    """A new output directory (or what the block put into an empty one) is removed again when bad input
    (InputError: a scheduler that cannot be reached, a storage that cannot be opened) escapes the block: bad input
    never leaves a directory that the next try refuses as holding a campaign (or a tune) already."""
    out_dir = Path(out_dir)
    existed = out_dir.exists()
    before = set(out_dir.iterdir()) if existed and out_dir.is_dir() else set()
    try:
        yield
    except InputError:
        if not resume and not existed:
            shutil.rmtree(out_dir, ignore_errors=True)
        elif not resume and out_dir.is_dir():
            for p in set(out_dir.iterdir()) - before:
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
        raise
