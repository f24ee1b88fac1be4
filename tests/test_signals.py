"""Signals at the edges of a run and of a batch (issue 19, items 6 and 7): each test failed before its fix.

Every signal here is sent by the test to its own process (or to a child it started), at a moment the test chooses:
no timing is guessed.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from helpers import SHORT_PROFILE, make_profile, shared_buffers

from rig.batch import jobs, pool
from rig.core.errors import Aborted
from rig.run.children import signals_ignored_by_children, start_child, start_helper
from rig.run.interrupts import held, interruptible


def echo_job(i: int) -> dict:
    """A pool job that returns at once (its row: ``{"i": i}``)."""
    return {"i": i}


def child_main(out: str) -> None:
    """A helper process's first steps, then a file that says it got there."""
    start_child()
    Path(out).write_text("started")


# ---------------------------------------------------------------------------------------------------------------
# 7. a signal right after a run's record: the run keeps its outcome, its row is not lost or doubled


def test_a_signal_right_after_a_runs_record_keeps_its_outcome_in_the_row(tmp_path, monkeypatch):
    real = jobs.run

    def run_then_sigint(req):
        res = real(req)
        os.kill(os.getpid(), signal.SIGINT)  # the record is complete; the batch has no row yet
        return res

    monkeypatch.setattr(jobs, "run", run_then_sigint)
    ran = jobs.execute(lambda: make_profile(SHORT_PROFILE), "baseline", 1, tmp_path / "r")
    # it was "ABORTED: interrupted before the run started" for a run whose record says PASS
    assert ran.outcome == "PASS" and ran.reason != jobs.NOT_STARTED and ran.held_signals == ["SIGINT"]
    row = jobs.suite_row("short", "baseline", ran, str(tmp_path / "r"))
    assert row["outcome"] == "PASS" and row["held_signals"] == ["SIGINT"]


def test_a_signal_while_a_batch_makes_the_profile_stops_the_run_before_it_begins(tmp_path):
    def profile_then_sigterm():
        prof = make_profile(SHORT_PROFILE)
        os.kill(os.getpid(), signal.SIGTERM)
        return prof

    ran = jobs.execute(profile_then_sigterm, "baseline", 1, tmp_path / "r")
    assert ran.outcome == "ABORTED" and ran.reason == jobs.NOT_STARTED and not (tmp_path / "r").exists()


def test_a_signal_noted_just_before_the_loop_is_raised_when_the_loop_begins():
    """Between a run's last check for held signals and its loop, a signal was noted and left until the run's end."""
    with held() as outer:
        os.kill(os.getpid(), signal.SIGTERM)
        with pytest.raises(Aborted, match="SIGTERM"), interruptible():
            pytest.fail("the noted SIGTERM waited for the end of the block")
    assert outer.names == ["SIGTERM"] and outer.since_nested() == []


def test_a_hold_nested_in_a_hold_takes_over_what_the_outer_one_noted():
    with held() as outer:
        os.kill(os.getpid(), signal.SIGINT)
        with held() as inner:
            pass
        os.kill(os.getpid(), signal.SIGTERM)
    assert inner.names == ["SIGINT"] and outer.since_nested() == ["SIGTERM"]


def test_each_row_reaches_the_batch_once_when_a_signal_lands_in_its_hand_over():
    rows: list[int] = []

    def on_row(row: dict) -> None:
        if len(rows) == 1:
            os.kill(os.getpid(), signal.SIGINT)  # in the middle of handing over the second row
        rows.append(row["i"])

    interrupted = pool.run_in_workers(echo_job, [(i,) for i in range(8)], 2, on_row, grace_s=60)
    # the second row was lost to the KeyboardInterrupt, and the first handed over again by the shutdown
    assert interrupted and len(rows) >= 2 and len(rows) == len(set(rows)), rows


# ---------------------------------------------------------------------------------------------------------------
# 6. signals while a child process starts, and after a command has decided its status


def test_a_child_the_rig_spawns_ignores_ctrl_c_while_it_starts(tmp_path, capfd):
    """A Ctrl-C to the process group while a spawned child still imports printed its KeyboardInterrupt traceback
    (and the child died): the journal and the telemetry sender of a --realtime run, a suite's workers."""
    out = tmp_path / "started"
    with signals_ignored_by_children():
        child = mp.get_context("spawn").Process(target=child_main, args=(str(out),))
        child.start()
    os.kill(child.pid, signal.SIGINT)  # it is still importing (a spawned interpreter takes far longer than this)
    child.join(120)
    assert child.exitcode == 0 and out.read_text() == "started"
    assert "KeyboardInterrupt" not in capfd.readouterr().err


def test_a_ctrl_c_while_a_helper_starts_ends_the_helper_before_the_interrupt_goes_on():
    """The Ctrl-C deferred while a helper process started is acted on as it ends; when that raises (Python's own
    handler), the helper is ended first: its owner never learned of it, and would unlink the buffers under it."""

    class _Proc:
        pid = None
        ended = False

        def start(self):
            os.kill(os.getpid(), signal.SIGINT)  # the Ctrl-C, while the child starts
            self.pid = 1

        def terminate(self):
            self.ended = True

        def join(self, timeout_s):
            pass

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = _Proc()
        with pytest.raises(KeyboardInterrupt):
            start_helper(proc)
        assert proc.ended
    finally:
        signal.signal(signal.SIGINT, old)


def test_the_live_readout_ignores_ctrl_c_while_it_starts(tmp_path, capfd):
    """The readout is a spawned child too: a Ctrl-C to a --realtime run's process group while it imported printed
    its KeyboardInterrupt traceback among the run's last lines, and the run had no readout."""
    from rig.run.readout import Readout

    (tmp_path / "readout.log").write_text("")
    with shared_buffers() as (buf, layout):
        r = Readout.start(buf, layout, path=str(tmp_path / "readout.log"), tty=False)
        os.kill(r.proc.pid, signal.SIGINT)  # it is still importing (a spawned interpreter takes far longer than this)
        assert r.ready_q.get(timeout=120) == ("ready", None)
        assert r.stop(timeout_s=60) is None and r.proc.exitcode == 0
    assert "KeyboardInterrupt" not in capfd.readouterr().err


def test_a_signal_after_the_command_decided_its_status_does_not_change_it():
    """A second SIGTERM that arrived while the interpreter exited (joining a pool, its threads) raised in an exit
    handler or ended the process by the signal (-15) instead of the command's status."""
    code = (
        "import os, signal, sys\n"
        "from rig.cli import main\n"
        "sys.argv = ['rig', 'list']\n"
        "status = main()\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "print('exit', status)\n"
        "sys.exit(status)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "exit 0" in r.stdout and "Traceback" not in r.stderr, r.stderr


# ---------------------------------------------------------------------------------------------------------------
# issue 28, items 1 and 2: a signal early in a batch is never lost, and its workers never outlive it


def test_a_sigint_while_a_child_is_spawned_is_not_lost():
    """The fork and exec of a spawned child happened with SIGINT ignored in this process, so a SIGINT sent then
    was dropped: under load a suite sent one SIGINT in that window ran all its cases and exited 1."""
    from multiprocessing import util

    seen: list[int] = []
    real = util.spawnv_passfds

    def spawn_and_sigint(path, args, passfds):
        os.kill(os.getpid(), signal.SIGINT)  # the signal arrives while the child is forked and exec'ed
        return real(path, args, passfds)

    old = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    util.spawnv_passfds = spawn_and_sigint
    try:
        with signals_ignored_by_children():
            child = mp.get_context("spawn").Process(target=echo_job, args=(0,))
            child.start()
        child.join(120)
    finally:
        util.spawnv_passfds = real
        signal.signal(signal.SIGINT, old)
    assert seen == [signal.SIGINT] and child.exitcode == 0


def test_a_pool_interrupted_with_runs_still_queued_waits_only_for_the_runs_under_way():
    """A future the shutdown cancels never counts as done: the stop waited out its whole grace (60 s) for the
    cancelled runs of every interrupted suite with more than 2 × jobs + 1 runs, then killed the workers."""
    ctx = mp.get_context("spawn")
    executor = pool.cf.ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=pool._worker_init)
    with signals_ignored_by_children():
        futures = [executor.submit(echo_job, i) for i in range(12)]
    rows: list[dict] = []
    done = threading.Event()

    def stop() -> None:
        pool._stop_workers(executor, futures, set(), rows.append, grace_s=3600)
        done.set()

    threading.Thread(target=stop, daemon=True).start()
    assert done.wait(300), "the stop waited for runs the shutdown had cancelled"
    executor.shutdown(wait=True)
    assert rows and all(f.cancelled() or f.done() for f in futures)
    assert len(rows) == len({r["i"] for r in rows}) == sum(not f.cancelled() for f in futures)


def wait_for_file_job(path: str, deadline_s: float = 600.0) -> dict:
    """A pool job that waits (in the pool's run state) until ``path`` exists, ``deadline_s`` at most: a worker the
    rig failed to end must not spin on for ever after its test."""
    import time

    end = time.monotonic() + deadline_s
    with pool.in_job():
        while not Path(path).exists() and time.monotonic() < end:
            time.sleep(0.02)
    return {"path": path}


def test_the_workers_of_a_batch_that_died_end_and_release_its_pipes(tmp_path):
    """A suite killed outright left its pool workers running its queued cases, re-parented to init, for minutes;
    idle ones waited on their call queue for ever and held the caller's pipes."""
    flag = tmp_path / "go"
    code = (
        "import os, sys, time\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "import multiprocessing as mp\n"
        "from test_signals import wait_for_file_job\n"
        "from rig.batch import pool\n"
        "from rig.run.children import signals_ignored_by_children\n"
        "if __name__ == '__main__':\n"
        "    ex = pool.cf.ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context('spawn'),\n"
        "                                     initializer=pool._worker_init)\n"
        "    with signals_ignored_by_children():\n"
        "        fs = [ex.submit(wait_for_file_job, sys.argv[2]) for _ in range(6)]\n"
        "    ready = lambda: [w for w in mp.active_children() if pool._handles_sigterm(w.pid)]\n"
        "    end = time.monotonic() + 240\n"
        "    while len(ready()) < 2 and time.monotonic() < end:\n"
        "        time.sleep(0.05)\n"
        "    print(' '.join(str(p.pid) for p in mp.active_children()), flush=True)\n"
        "    os.kill(os.getpid(), 9)\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code, str(Path(__file__).parent), str(flag)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    out, err = p.communicate(timeout=300)  # returns once every holder of its pipes (the workers) has gone
    workers = [int(w) for w in out.split()]
    assert p.returncode == -9 and len(workers) == 2, err
    for pid in workers:
        assert not Path(f"/proc/{pid}").exists() or Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"


def test_a_signal_whose_exception_python_swallows_is_raised_as_the_interruptible_block_ends(capfd):
    """A handler that raises inside a gc callback (distributed's scheduler installs some in the rig's process) has
    its exception printed and dropped: a tune sent SIGTERM at 2.99 s ran all its trials and exited 0, with
    distributed's gc timer asserting after it (scripts/signal_harness.py, seed 28)."""
    import gc

    def sigterm_in_a_gc_callback(phase, info):
        if phase == "start":
            gc.callbacks.remove(sigterm_in_a_gc_callback)
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(100):  # the handler runs here, inside the callback, and its exception is swallowed
                pass

    with pytest.raises(Aborted, match="SIGTERM"), interruptible():
        gc.callbacks.append(sigterm_in_a_gc_callback)
        gc.collect()
        ran_on = True  # the block went on: Python had swallowed the exception
    assert ran_on and "Exception ignored" not in capfd.readouterr().err


def test_a_stop_signal_while_the_command_imports_ends_it_at_once_with_its_status_and_no_traceback():
    """SIGINT 0.2 s into a campaign under load printed a KeyboardInterrupt traceback from inside typing.py, and
    SIGTERM ended it by the signal (-15): the imports take seconds before rig.cli.main installs its handlers
    (signal_harness.py, seed 28). The console script's entry point, as pyproject.toml declares it, is run with the
    signal arriving as rig.cli is imported."""
    import tomllib

    from helpers import REPO

    entry = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]["rig"]
    module, func = entry.split(":")
    code = (
        "import builtins, os, signal, sys\n"
        "SIG = getattr(signal, sys.argv[1])\n"
        "real = builtins.__import__\n"
        "def imp(name, *a, **k):\n"
        "    if name == 'rig.cli':\n"
        "        builtins.__import__ = real\n"
        "        os.kill(os.getpid(), SIG)\n"
        "        for _ in range(1000): pass\n"
        "    return real(name, *a, **k)\n"
        "import rig\n"  # the package comes first either way (rig/__init__.py)
        "builtins.__import__ = imp\n"
        f"entry = getattr(__import__({module!r}, fromlist=[{func!r}]), {func!r})\n"
        "sys.argv = ['rig', '--version']\n"
        "sys.exit(entry())\n"
    )
    for name, status in (("SIGINT", 130), ("SIGTERM", 143)):
        r = subprocess.run([sys.executable, "-c", code, name], capture_output=True, text=True, timeout=300)
        assert r.returncode == status and "Traceback" not in r.stderr and r.stdout == "", (name, r)


def test_a_batch_block_raises_a_stop_signal_that_code_inside_it_caught_as_it_ends():
    """An Aborted is an Exception: a library's ``except Exception`` inside a tune took one, and the tune sent
    SIGTERM at 7.67 s under load ran to its end and exited 0 (signal_harness.py, seed 28). A batch's block raises it
    as it ends; a run's own block (which catches the signal itself and ends ABORTED) does not."""
    for stop_at_end in (True, False):
        ran_on = False
        try:
            with interruptible(stop_at_end=stop_at_end):
                try:
                    os.kill(os.getpid(), signal.SIGTERM)
                    for _ in range(1000):
                        pass
                except Exception:  # noqa: BLE001 - the library's catch-all
                    pass
                ran_on = True
        except Aborted:
            assert stop_at_end and ran_on
        else:
            assert not stop_at_end and ran_on
