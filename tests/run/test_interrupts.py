"""Stop signals at the edges of a run and of a batch (rig/run/interrupts.py): held, noted, raised where it is
safe, never lost or doubled."""

from __future__ import annotations

import os
import signal

import pytest
from helpers import SHORT_PROFILE, echo_job, make_profile

from rig.batch import jobs, pool
from rig.core.errors import Aborted
from rig.run.interrupts import held, interruptible

# ---------------------------------------------------------------------------------------------------------------
# 7. a signal right after a run's record: the run keeps its outcome, its row is not lost or doubled


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
def test_a_signal_while_a_batch_makes_the_profile_stops_the_run_before_it_begins(tmp_path):
    def profile_then_sigterm():
        prof = make_profile(SHORT_PROFILE)
        os.kill(os.getpid(), signal.SIGTERM)
        return prof

    ran = jobs.execute(profile_then_sigterm, "baseline", 1, tmp_path / "r")
    assert ran.outcome == "ABORTED" and ran.reason == jobs.NOT_STARTED and not (tmp_path / "r").exists()


@pytest.mark.system(serial=True)
def test_a_signal_noted_just_before_the_loop_is_raised_when_the_loop_begins():
    """Between a run's last check for held signals and its loop, a signal was noted and left until the run's end."""
    with held() as outer:
        os.kill(os.getpid(), signal.SIGTERM)
        with pytest.raises(Aborted, match="SIGTERM"), interruptible():
            pytest.fail("the noted SIGTERM waited for the end of the block")
    assert outer.names == ["SIGTERM"] and outer.since_nested() == []


@pytest.mark.system(serial=True)
def test_a_hold_nested_in_a_hold_takes_over_what_the_outer_one_noted():
    with held() as outer:
        os.kill(os.getpid(), signal.SIGINT)
        with held() as inner:
            pass
        os.kill(os.getpid(), signal.SIGTERM)
    assert inner.names == ["SIGINT"] and outer.since_nested() == ["SIGTERM"]


@pytest.mark.system(serial=True)
def test_each_row_reaches_the_batch_once_when_a_signal_lands_in_its_hand_over():
    rows: list[int] = []

    def on_row(row: dict) -> None:
        if len(rows) == 1:
            os.kill(os.getpid(), signal.SIGINT)  # in the middle of handing over the second row
        rows.append(row["i"])

    interrupted = pool.run_in_workers(echo_job, [(i,) for i in range(8)], 2, on_row, grace_s=60)
    # the second row was lost to the KeyboardInterrupt, and the first handed over again by the shutdown
    assert interrupted and len(rows) >= 2 and len(rows) == len(set(rows)), rows


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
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
