"""The helper processes the rig spawns (rig/run/children.py): Ctrl-C while they start, and after."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from pathlib import Path

import pytest
from helpers import echo_job, shared_buffers

from rig.run.children import signals_ignored_by_children, start_child, start_helper


def child_main(out: str) -> None:
    """A helper process's first steps, then a file that says it got there."""
    start_child()
    Path(out).write_text("started")


# ---------------------------------------------------------------------------------------------------------------
# 6. signals while a child process starts, and after a command has decided its status


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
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


# ---------------------------------------------------------------------------------------------------------------
# issue 28, items 1 and 2: a signal early in a batch is never lost, and its workers never outlive it


@pytest.mark.system(serial=True)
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
