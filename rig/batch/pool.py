"""The worker processes of a suite (and of a study, which runs on them): ``--jobs N`` processes of the machine the
suite runs on, or this process for one job.

Why not the campaign's Dask cluster: a suite is one machine by definition; on it the throughput is the same and
one job runs in this process without any start-up (``rig bench --pools``: docs/design.md), and this
pool ends better — Ctrl-C or SIGTERM reaches every run under way, which ends ABORTED with a complete record, where
a Dask task runs in a worker thread no signal reaches and a cancelled one loses its run.

A job is a function of plain arguments returning its row (:func:`rig.batch.jobs.suite_job`); it runs inside
:func:`in_job` and starts nothing once :func:`stopping` is true: after a signal reached its process, or a run it
started ended ABORTED.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Optional

from rig.run.children import die_with_parent, signals_ignored_by_children, take_ctrl_c
from rig.run.interrupts import held, note_signal, take_held

Row = dict[str, Any]
Job = Callable[..., Row]

#: set in a process once SIGINT or SIGTERM reached it, or a run ended ABORTED: it starts no further run
_STOPPING = False
#: whether this worker is inside a job (a signal then stops the run, whose record ends ABORTED) or idle
_IN_JOB = False
#: the pid of the process that started this worker (set by :func:`_worker_init`), 0 outside a worker
_PARENT_PID = 0


def stopping() -> bool:
    """Whether this process starts no further run."""
    return _STOPPING


def stop() -> None:
    """This process starts no further run (a signal reached it, or a run it started ended ABORTED)."""
    global _STOPPING
    _STOPPING = True


@contextlib.contextmanager
def in_job() -> Iterator[None]:
    """Marks this process busy with a job: a signal now stops the run under way instead of ending the process."""
    global _IN_JOB
    _IN_JOB = True
    try:
        yield
    finally:
        _IN_JOB = False
        _leave_if_orphaned()


def _orphaned() -> bool:
    """Whether this is a pool worker whose batch process is gone (it was re-parented)."""
    return _PARENT_PID != 0 and os.getppid() != _PARENT_PID


def _leave_if_orphaned() -> None:
    """A worker whose batch died (kill -9, a crash) ends once no run of its own is under way: nobody is left to
    take its rows, and an idle worker of a dead batch would otherwise wait on its call queue for ever (it holds
    the queue's write end itself), holding the caller's pipes (a CI job's, a ``$(…)``)."""
    if _orphaned():
        os._exit(128 + signal.SIGTERM)


def _worker_init() -> None:
    """In each worker: SIGINT and SIGTERM stop the run under way (its record ends ABORTED) and any later one. An
    idle worker stays: it starts nothing more and leaves when the pool shuts down (a worker that exits by itself
    would break the pool, and the pool's break would end the others' runs without their records). Until this runs
    Ctrl-C is blocked (:func:`~rig.run.children.signals_ignored_by_children`), and :func:`_stop_workers` sends
    SIGTERM only once this has run. If the batch dies outright the kernel sends this worker SIGTERM: its run ends
    ABORTED with a complete record, and the worker then leaves (:func:`_leave_if_orphaned`)."""
    global _PARENT_PID
    parent = mp.parent_process()  # the batch that spawned this worker, even if it is gone already
    _PARENT_PID = parent.pid if parent is not None and parent.pid else os.getppid()

    def on_signal(signum, frame):
        note_signal(signum)
        stop()
        if _IN_JOB:
            raise KeyboardInterrupt
        _leave_if_orphaned()

    signal.signal(signal.SIGTERM, on_signal)
    take_ctrl_c(on_signal)  # a Ctrl-C that reached this worker while it started is acted on now
    die_with_parent()
    if _orphaned():  # the batch died before the line above: no signal will come
        os._exit(128 + signal.SIGTERM)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """In the suite's own process, SIGTERM means what Ctrl-C means: KeyboardInterrupt (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_signal(signum, frame):
        note_signal(signum)  # the suite exits with its status (130, 143)
        raise KeyboardInterrupt

    pending = take_held()  # noted by an enclosing hold before this began: acted on now, not after the suite
    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        if pending:
            raise KeyboardInterrupt
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def run_jobs(
    fn: Job,
    args: list[tuple],
    jobs: int,
    on_row: Callable[[Row], None],
    should_stop: Optional[Callable[[], bool]] = None,
) -> bool:
    """``fn(*a)`` for each ``a`` of ``args``, in this process (``jobs`` 1) or in ``jobs`` worker processes, each
    row handed to ``on_row`` as it comes; returns True if interrupted (Ctrl-C, SIGTERM, a run ended ABORTED).

    ``should_stop`` (``--maxfail``), asked after each row: once it says so no further job starts, and the jobs
    under way finish and deliver their rows (not an interrupt: nothing is aborted)."""
    global _STOPPING
    _STOPPING = False
    if jobs <= 1:
        return _run_here(fn, args, on_row, should_stop)
    return run_in_workers(fn, args, jobs, on_row, should_stop=should_stop)


def _run_here(
    fn: Job, args: list[tuple], on_row: Callable[[Row], None], should_stop: Optional[Callable[[], bool]] = None
) -> bool:
    try:
        with stop_on_signals():
            for a in args:
                with held() as late:  # from the job's start to its row in the summary: no signal falls between
                    on_row(fn(*a))
                if late or _STOPPING:
                    return True
                if should_stop is not None and should_stop():
                    return False
    except KeyboardInterrupt:  # between two runs
        return True
    return False


def run_in_workers(
    fn: Job,
    args: list[tuple],
    jobs: int,
    on_row: Callable[[Row], None],
    grace_s: float = 60.0,
    should_stop: Optional[Callable[[], bool]] = None,
) -> bool:
    """``fn(*a)`` for each ``a`` of ``args`` in ``jobs`` worker processes the caller owns; returns True if
    interrupted.

    On Ctrl-C or SIGTERM: queued jobs are cancelled, the signal is passed on to every worker (its run ends ABORTED
    with a complete record), the workers are awaited for up to ``grace_s`` and then killed — none outlives the
    caller. A worker that died breaks the pool: the rows still under way are lost, but every run's record is still
    completed before its worker goes. Each row reaches ``on_row`` once.
    """
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init)
    # with should_stop (--maxfail) only ``jobs`` runs are handed to the pool at a time: what is in its call queue
    # cannot be cancelled, so submitting all at once would run up to 2 × jobs + 1 more after the stop; at most
    # jobs − 1 runs now finish after it
    window = jobs if should_stop is not None else len(args)
    later = list(args[window:])
    with signals_ignored_by_children():  # the workers start on the first submits (one each: none is idle yet)
        futures = [pool.submit(fn, *a) for a in args[:window]]
    delivered: set[cf.Future] = set()
    interrupted = False
    try:
        with stop_on_signals():
            pending = set(futures)
            while pending:
                # cf.wait with a timeout, not cf.as_completed: a future the pool cancels (should_stop, below) is
                # never "done" to either, so the loop drops the cancelled ones itself
                done, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                pending = {f for f in pending if not f.cancelled()}
                for fut in sorted(done, key=futures.index):
                    if fut.cancelled():
                        continue
                    with held() as late:  # a finished run's row is in the summary before a signal is acted on
                        row = fut.result()
                        delivered.add(fut)
                        on_row(row)
                    if late:
                        raise KeyboardInterrupt
                    if should_stop is not None and should_stop():
                        should_stop, later = None, []
                        # the pool's own thread cancels what is queued (see _stop_workers); the runs under way finish
                        pool.shutdown(wait=False, cancel_futures=True)
                    elif later:  # a worker is free: the next run
                        with held():  # submitted and tracked, or neither: a signal must not fall between
                            nxt = pool.submit(fn, *later.pop(0))
                            futures.append(nxt)
                            pending.add(nxt)
    except KeyboardInterrupt:
        interrupted = True
    except BrokenProcessPool as e:
        interrupted = True
        print(f"rig: suite: a worker process died ({e}); the runs it held end without a summary row", file=sys.stderr)
    if interrupted:
        _stop_workers(pool, futures, delivered, on_row, grace_s)
    pool.shutdown(wait=True, cancel_futures=True)
    return interrupted


def _handles_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has its own SIGTERM handler yet (``SigCgt`` in /proc): a pool worker has once
    :func:`_worker_init` ran; before, the signal would kill it (and break the pool). True when that cannot be read
    (the process is gone)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except (OSError, ValueError):
        pass
    return True


def _stop_workers(
    pool: cf.ProcessPoolExecutor,
    futures: list[cf.Future],
    delivered: set[cf.Future],
    on_row: Callable[[Row], None],
    grace_s: float,
) -> None:
    """Cancel what is queued, pass SIGTERM on to every worker — each as soon as it handles it (one still starting
    would die of it and break the pool) —, collect the rows of the runs that end, and leave no worker behind after
    ``grace_s``."""
    with held():  # the shutdown must not itself be cut short
        deadline = time.monotonic() + grace_s
        # the pool's own thread cancels what is queued: a future cancelled from here races with it (a worker that
        # dies meanwhile has that thread set the cancelled future's exception: InvalidStateError, and no pool left)
        pool.shutdown(wait=False, cancel_futures=True)
        told: set[int] = set()
        # a future the shutdown cancelled is never "done" to cf.wait (its state stays CANCELLED): waiting for one
        # spent the whole grace and then killed the workers still completing their runs' records
        pending = {f for f in futures if f not in delivered and not f.cancelled()}
        while True:
            for w in mp.active_children():  # the pool's processes, started (or still starting) by this one
                if w.pid is not None and w.pid not in told and _handles_sigterm(w.pid):
                    with contextlib.suppress(ProcessLookupError, OSError):
                        os.kill(w.pid, signal.SIGTERM)
                    told.add(w.pid)
            _, pending = cf.wait(pending, timeout=0.1)
            pending = {f for f in pending if not f.cancelled()}
            if not pending or time.monotonic() > deadline:
                break
        for f in futures:
            if f.done() and f not in delivered and not f.cancelled() and f.exception() is None:
                delivered.add(f)
                on_row(f.result())
        for w in mp.active_children():  # a worker of a broken pool may still be completing its run's record
            w.join(max(0.0, deadline - time.monotonic()))
            if w.is_alive():  # whatever did not stop in time
                w.kill()
                w.join(5)
