"""rig recover (rig/run/journal.py, rig/cli/recover.py): a record completed from the journal of a run that died,
also on a full disk, and why there is nothing to recover."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from helpers import (
    REPO,
    RT_MARGIN_ARGS,
    RT_MARGINS,
    SHORT_PROFILE,
    make_profile,
    read_signals,
    rig,
    rig_popen,
)

from rig.cli import main
from rig.record import files as records
from rig.run.journal import JOURNAL_FILE, read_journal
from rig.run.plan import RunRequest
from rig.run.supervisor import run


def test_recover_says_why_a_finished_run_has_nothing_to_recover(tmp_path):
    d, f = tmp_path / "r", tmp_path / "short.yaml"
    f.write_text(SHORT_PROFILE)
    assert rig("run", f, "--rerun", "off", "--out", d).returncode == 0
    assert "nothing to recover: the run finished (PASS) and its signals.parquet is there" in rig("recover", d).stdout
    (d / records.SIGNALS_FILE).unlink()
    (d / JOURNAL_FILE).write_bytes(b"")  # the disk filled before the journal's first write
    out = rig("recover", d).stdout
    assert "nothing to recover: the run finished (PASS); its journal holds no row" in out, out


# ---------------------------------------------------------------------------------------------------------------
# issue 28, 7. rig recover on a full disk: the record completed in the room kept for it, one line for what could
# not be written, no empty journal left behind, and a reason that says what happened to a real-time run


def _killed_realtime_run(d: Path, rows: int, reserve_bytes: int = records.RECORD_RESERVE_BYTES) -> Path:
    """A real-time run's directory as a kill -9 leaves it: the RUNNING record padded to the room the supervisor keeps
    for the final one, and a journal of ``rows`` rows in batches of 250 (0 rows: the empty file of a journal whose
    first write the disk refused)."""
    d.mkdir()
    raw = json.loads((REPO / "tests" / "data" / "records" / "realtime" / records.RECORD_FILE).read_text())
    for key in ("safe_stop", "metrics", "measurements", "loop", "telemetry", "events", "artifacts", "journal"):
        raw.pop(key)
    raw.update(outcome="RUNNING", outcome_reason="the run has not finished",
               process={"node": "elsewhere", "pid": 1, "start_ticks": 1})  # fmt: skip
    records.write_json(d / records.RECORD_FILE, raw, reserve_bytes=reserve_bytes)
    with open(d / JOURNAL_FILE, "wb") as f:
        if rows:
            tick = np.arange(rows, dtype=np.int64)
            cols = {"tick": tick, "t_s": tick * 1e-3, "y_x_m": np.sin(tick * 1e-3), "late_us": np.full(rows, 40.0),
                    "work_us": np.full(rows, 12.0)}  # fmt: skip
            batch = pa.record_batch({k: pa.array(v) for k, v in cols.items()})
            with pa.ipc.new_stream(f, batch.schema) as w:
                for start in range(0, rows, 250):
                    w.write_batch(batch.slice(start, 250))
    return d


def _fill_disk(monkeypatch) -> None:
    """The disk takes no new block from now on: a new file (each record file is written to a new temporary one)
    fails with ENOSPC; a file written over in place within its size (the record's reserve) still goes.
    ``monkeypatch.undo()`` frees it."""

    def refused(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(records, "write_parquet", refused)
    monkeypatch.setattr(records, "write_text", refused)


def _record(d: Path) -> dict:
    return json.loads((d / records.RECORD_FILE).read_text())


def test_recover_on_a_full_disk_completes_the_record_in_its_reserve_and_names_what_it_could_not_write(
    tmp_path, monkeypatch, capsys
):
    d = _killed_realtime_run(tmp_path / "r", 1000)
    _fill_disk(monkeypatch)
    assert main(["recover", str(d)]) == 3  # it was: internal error: OSError [Errno 28], the record left RUNNING
    out, err = capsys.readouterr()
    assert err.splitlines() == [
        f"rig: error: {d / records.SIGNALS_FILE}: cannot write it (No space left on device); the record is completed "
        f"ABORTED and the journal {JOURNAL_FILE} kept: free space and run rig recover {d} again"
    ], err
    rec = _record(d)
    assert rec["outcome"] == "ABORTED" and rec["ended_by"] == "killed" and rec["loop"]["ticks"] == 1000
    reason = rec["outcome_reason"]
    assert "after tick 999" in reason and f"1000 rows are in its journal {JOURNAL_FILE}" in reason, reason
    assert "lockstep" not in reason and rec["events"][-1]["message"] == f"recovered: {reason}"
    assert sorted(p.name for p in d.iterdir()) == [records.RECORD_FILE, JOURNAL_FILE]  # no temporary file left
    assert rec["artifacts"] == [JOURNAL_FILE, records.RECORD_FILE]
    monkeypatch.undo()  # room again: the rows go where they belong, and the reason says they did
    assert main(["recover", str(d)]) == 0
    rec = _record(d)
    assert rec["outcome"] == "ABORTED" and "1000 rows recovered from the journal (4 batches)" in rec["outcome_reason"]
    assert len(read_signals(d)["tick"]) == 1000 and not (d / JOURNAL_FILE).exists()
    assert rec["artifacts"] == [records.SIGNALS_FILE, records.TIMING_FILE, records.RECORD_FILE]


def test_recover_of_an_empty_journal_on_a_full_disk_completes_the_record_and_removes_the_empty_file(
    tmp_path, monkeypatch, capsys
):
    d = _killed_realtime_run(tmp_path / "r", 0)
    _fill_disk(monkeypatch)
    assert main(["recover", str(d)]) == 0
    out, err = capsys.readouterr()
    rec = _record(d)
    assert rec["outcome"] == "ABORTED" and rec["loop"] == {"ticks": 0} and not err, err
    reason = rec["outcome_reason"]
    assert out.splitlines() == [f"{d}: ABORTED — {reason}"]
    assert reason.startswith(f"the rig process died before any row reached its journal ({JOURNAL_FILE} was empty")
    assert "lockstep" not in reason  # it said: a lockstep run keeps its signals in memory
    assert sorted(p.name for p in d.iterdir()) == [records.RECORD_FILE]


def test_recover_that_cannot_write_the_record_says_so_in_one_line_and_keeps_the_run_running(
    tmp_path, monkeypatch, capsys
):
    d = _killed_realtime_run(tmp_path / "r", 1000, reserve_bytes=0)  # no room kept (a record from an older rig)
    _fill_disk(monkeypatch)
    assert main(["recover", str(d)]) == 3
    out, err = capsys.readouterr()
    assert err.splitlines() == [
        f"rig: error: {d / records.RECORD_FILE}: cannot write the record (No space left on device); the run stays "
        f"RUNNING and its journal {JOURNAL_FILE} kept: free space and run rig recover {d} again"
    ], err
    assert _record(d)["outcome"] == "RUNNING" and (d / JOURNAL_FILE).stat().st_size
    assert sorted(p.name for p in d.iterdir()) == [records.RECORD_FILE, JOURNAL_FILE]


@pytest.mark.system
def test_recover_on_a_real_full_filesystem(tmp_path, capsys):
    """The same on a tmpfs filled up to its last block (root only: it mounts one)."""
    import shutil

    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if m.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {m.stderr.strip()}")
    try:
        d = _killed_realtime_run(mnt / "r", 3000)
        with open(mnt / "filler", "wb", buffering=0) as f:  # every block the filesystem has left
            try:
                while True:
                    f.write(b"\0" * 4096)
            except OSError as e:
                assert e.errno == errno.ENOSPC
        assert main(["recover", str(d)]) == 3
        out, err = capsys.readouterr()
        assert err.startswith(f"rig: error: {d / records.SIGNALS_FILE}: cannot write it (No space left on device)")
        assert len(err.splitlines()) == 1 and _record(d)["outcome"] == "ABORTED", err
        assert sorted(p.name for p in d.iterdir()) == [records.RECORD_FILE, JOURNAL_FILE]
        (mnt / "filler").unlink()
        assert main(["recover", str(d)]) == 0
        assert len(read_signals(d)["tick"]) == 3000 and not (d / JOURNAL_FILE).exists()
        shutil.rmtree(d)
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


@pytest.mark.parametrize("cut", ["in its schema", "in its first batch"])
def test_recover_of_a_journal_cut_short_before_its_first_batch_keeps_it_and_says_so(cut, tmp_path, capsys):
    d = _killed_realtime_run(tmp_path / "r", 0)
    stream = pa.BufferOutputStream()
    batch = pa.record_batch({"tick": pa.array(np.arange(250)), "late_us": pa.array(np.full(250, 40.0))})
    with pa.ipc.new_stream(stream, batch.schema) as w:
        w.write_batch(batch)
    data = stream.getvalue().to_pybytes()
    schema_bytes = len(batch.schema.serialize())
    # the first write, cut short by the kill (or by a disk that took only part of it)
    (d / JOURNAL_FILE).write_bytes(data[: 10 if cut == "in its schema" else schema_bytes + 10])
    assert main(["recover", str(d)]) == 0  # it was: exit 2, "not a readable journal", the record left RUNNING
    rec = _record(d)
    assert rec["outcome"] == "ABORTED" and rec["outcome_reason"].startswith(
        f"the rig process died before a complete batch of rows reached its journal ({JOURNAL_FILE} holds none"
    ), rec["outcome_reason"]
    assert rec["artifacts"] == [JOURNAL_FILE, records.RECORD_FILE] and (d / JOURNAL_FILE).stat().st_size


# ---------------------------------------------------------------------------------------------------------------
# crash safety: kill -9, then recover


@pytest.mark.system(serial=True)
def test_kill_9_during_a_realtime_run_keeps_the_journal_and_recover_completes_the_record(short_file, tmp_path):
    out = tmp_path / "r"
    p = rig_popen(
        "run",
        str(short_file),
        "--set",
        "duration_s=60",
        *RT_MARGIN_ARGS,
        "--realtime",
        "--rerun",
        "off",
        "--out",
        str(out),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    seen = 0
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end:
            if (out / JOURNAL_FILE).exists():
                seen = len(read_journal(out / JOURNAL_FILE)[0].get("tick", ()))
                if seen >= 1000:  # a second of the run is on disk
                    break
            time.sleep(0.1)
        assert seen >= 1000, "the journal did not grow"
        live = rig("recover", str(out))  # a live run is not taken for a dead one
        assert live.returncode == 2 and "the run is still going" in live.stderr, live.stdout + live.stderr
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert json.loads((out / "record.json").read_text())["outcome"] == "RUNNING"
    r = rig("recover", str(out))
    assert r.returncode == 0 and "ABORTED" in r.stdout, r.stdout + r.stderr
    rec = json.loads((out / "record.json").read_text())
    assert rec["outcome"] == "ABORTED" and "recovered from the journal" in rec["outcome_reason"]
    ticks = read_signals(out)["tick"]
    assert len(ticks) >= seen and ticks[0] == 0
    assert not (out / JOURNAL_FILE).exists()
    assert "nothing to recover" in rig("recover", str(out)).stdout


@pytest.mark.system(serial=True)
def test_the_journal_is_on_disk_before_the_loop_starts_and_the_record_says_what_bound_it_held(tmp_path):
    """Under load the journal stayed 0 bytes 4-16 s into a real-time run: its first batch paid pyarrow's one-time
    costs (issue 28 item 11). Its schema now reaches the disk before the rig is told it is ready, and what it held
    (the longest gaps between its appends and its fsyncs) goes into the record beside what it promises."""
    from helpers import shared_buffers

    from rig.run.journal import Journal

    path = tmp_path / JOURNAL_FILE
    with shared_buffers(n_ticks=10) as (buf, layout):
        j = Journal.start(path, buf, layout)
        try:
            assert path.stat().st_size > 0  # no row is finished yet: before, the file was empty until one was
            cols, _ = read_journal(path)
            assert len(cols.get("tick", ())) == 0
        finally:
            held = j.stop(0)
    assert set(held) == {"max_append_gap_s", "max_fsync_gap_s"} and all(v >= 0 for v in held.values())
    prof = make_profile(SHORT_PROFILE, ["duration_s=1.5", "metrics.window_s=1", *RT_MARGINS])
    res = run(RunRequest(prof, realtime=True, out_dir=tmp_path / "r", rerun="off", announce=lambda m: None))
    journal = res.record["journal"]
    assert journal["interval_s"] == 0.25 and journal["fsync_every_s"] == 2.0
    assert journal["max_append_gap_s"] > 0 and journal["max_fsync_gap_s"] >= 0
