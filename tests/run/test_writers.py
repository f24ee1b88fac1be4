"""What a run writes after its loop (rig/run/writers.py): a complete record whatever fails, a signal held until
it is written."""

from __future__ import annotations

import errno
import json
import os
import signal
from pathlib import Path

import pytest
from helpers import (
    read_signals,
)

from rig.record import files as records
from rig.run import supervisor, writers
from rig.run.plan import RunRequest
from rig.run.supervisor import run

# ---------------------------------------------------------------------------------------------------------------
# 2. nothing lost after the loop


def test_a_full_disk_while_writing_ends_error_with_a_complete_record(short_profile, tmp_path, monkeypatch):
    def no_space(path, columns, metadata=None):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(records, "write_parquet", no_space)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.outcome == "ERROR" and res.exit_status == 3
    assert res.reason.startswith("could not write SignalsWriter: OSError: [Errno 28] No space left on device")
    assert "the run itself ended PASS" in res.reason
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["outcome"] == "ERROR" and rec["finish_errors"][0]["stage"] == "write SignalsWriter"
    assert rec["metrics"]["s1rms_mm"] is not None  # what could be computed is kept


def test_a_backend_hook_that_raises_after_the_run_still_leaves_a_complete_record(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off", backend="broken_plugins:BadMeasurements"))
    assert res.outcome == "ERROR" and "plugin bug in measurements()" in res.reason
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["outcome"] == "ERROR" and rec["finish_errors"][0]["stage"] == "the backend's measurements"
    assert (tmp_path / "r" / "signals.parquet").exists() and rec["metrics"]["s1rms_mm"] is not None


def test_a_disk_that_fills_during_the_run_still_takes_the_final_record(short_profile, tmp_path, monkeypatch):
    """The RUNNING record keeps room for the final one: when nothing new can be written, it goes over it in place."""
    real = records.write_text
    calls = []

    def full_after_start(path, text):
        calls.append(Path(path).name)
        if len(calls) > 1:  # the RUNNING record went out; then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, text)

    monkeypatch.setattr(records, "write_text", full_after_start)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off", controller="arc"))
    assert res.outcome == "ERROR" and "No space left on device" in res.reason
    on_disk = json.loads((tmp_path / "r" / "record.json").read_text())  # trailing padding is JSON whitespace
    assert on_disk["outcome"] == "ERROR" and on_disk["ended_utc"] and on_disk["metrics"]["s1rms_mm"] is not None
    assert (tmp_path / "r" / "record.json").stat().st_size == records.RECORD_RESERVE_BYTES


def test_a_failure_computing_the_metrics_is_an_error_record_not_a_running_one(short_profile, tmp_path, monkeypatch):
    def broken(*a, **kw):
        raise OverflowError("cannot convert float infinity to integer")

    monkeypatch.setattr(supervisor, "compute_metrics", broken)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.outcome == "ERROR" and "compute the metrics: OverflowError" in res.reason
    assert json.loads((tmp_path / "r" / "record.json").read_text())["outcome"] == "ERROR"
    assert (tmp_path / "r" / "signals.parquet").exists()


@pytest.mark.system(serial=True)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_the_record_is_written_is_held_until_it_is_complete(short_profile, tmp_path, monkeypatch, sig):
    real = writers.SignalsWriter.finish

    def interrupted(self, ctx):
        os.kill(os.getpid(), sig)  # arrives in the middle of writing the record's files
        return real(self, ctx)

    monkeypatch.setattr(writers.SignalsWriter, "finish", interrupted)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.held_signals == [signal.Signals(sig).name]
    assert res.outcome == "PASS"  # the loop had finished: the run is complete, and says so
    assert res.exit_status == 128 + sig  # and the command says it was stopped (130, 143): the stated answer
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["outcome"] == "PASS" and "signals.parquet" in rec["artifacts"]
    assert len(read_signals(tmp_path / "r")["tick"]) == 3001
    assert not list((tmp_path / "r").glob(".*.tmp"))


def test_a_run_that_keeps_no_signals_writes_none_and_has_the_same_metrics(short_profile, tmp_path):
    kept = run(RunRequest(short_profile, out_dir=tmp_path / "kept", rerun="off"))
    lean = run(RunRequest(short_profile, out_dir=tmp_path / "lean", rerun="off", keep_signals=False))
    assert lean.outcome == kept.outcome == "PASS"
    assert (
        not (tmp_path / "lean" / records.SIGNALS_FILE).exists()
        and not (tmp_path / "lean" / records.TIMING_FILE).exists()
    )
    assert records.SIGNALS_FILE not in lean.record["artifacts"] and records.SIGNALS_FILE in kept.record["artifacts"]
    assert lean.record["metrics"] == kept.record["metrics"]  # computed from the rows in memory, as before
