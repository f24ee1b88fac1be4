"""Planning a run (rig/run/plan.py): an earlier or a live run directory is never replaced by accident, a run that
would not fit is refused up front."""

from __future__ import annotations

import json

import pytest
from helpers import (
    ONE_S_SETS,
    SHORT_PROFILE,
    make_profile,
    one_line,
    rig,
)

from rig.core.errors import InputError
from rig.run import plan as run_plan
from rig.run.plan import RunRequest
from rig.run.supervisor import run

# ---------------------------------------------------------------------------------------------------------------
# 6. a run directory is not reused by accident


def test_an_earlier_run_is_not_overwritten_unless_asked(short_file, tmp_path):
    can = ["-i", "virtual", "-c", "reuse-test", "--emulator"]
    assert (
        rig("run", str(short_file), *ONE_S_SETS, "--rerun", "off", "--out", str(tmp_path / "r"), *can).returncode == 0
    )
    assert (tmp_path / "r" / "bus.log").exists()
    r = rig("run", str(short_file), *ONE_S_SETS, "--rerun", "off", "--out", str(tmp_path / "r"), "--controller", "arc")
    assert "holds an earlier run (outcome PASS" in one_line(r, 2) and "--overwrite" in r.stderr
    (tmp_path / "r" / "notes.txt").write_text("mine")
    r = rig(
        "run",
        str(short_file),
        *ONE_S_SETS,
        "--rerun",
        "off",
        "--out",
        str(tmp_path / "r"),
        "--controller",
        "arc",
        "--overwrite",
    )
    assert r.returncode == 0, r.stderr
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert "bus.log" not in rec["artifacts"] and not (tmp_path / "r" / "bus.log").exists()
    assert (tmp_path / "r" / "controller_state.json").exists()  # this run's own (arc learns)
    assert (tmp_path / "r" / "notes.txt").read_text() == "mine"  # files that are not the rig's stay


def test_a_live_run_is_never_replaced_even_with_overwrite(short_file, tmp_path):
    from rig.run.journal import process_identity

    live = tmp_path / "live"
    live.mkdir()
    # a RUNNING record naming a process that is alive: this test's own
    record = {"outcome": "RUNNING", "process": process_identity(), "artifacts": ["signals.parquet"]}
    (live / "record.json").write_text(json.dumps(record))
    (live / "signals.parquet").write_text("the live run's")
    for extra in ([], ["--overwrite"]):
        r = rig("run", str(short_file), *ONE_S_SETS, "--rerun", "off", "--out", str(live), *extra)
        assert "a run is still going there" in one_line(r, 2), extra
    assert json.loads((live / "record.json").read_text()) == record
    assert (live / "signals.parquet").read_text() == "the live run's"


def test_a_run_that_would_not_fit_in_memory_or_on_disk_is_refused_up_front(short_profile, tmp_path, monkeypatch):
    monkeypatch.setattr(run_plan, "available_memory_bytes", lambda: 10_000_000)
    big = make_profile(SHORT_PROFILE, ["duration_s=600"])
    with pytest.raises(InputError, match=r"need about \d+ MB of memory, 10 MB is available"):
        run(RunRequest(big, out_dir=tmp_path / "m"))
    monkeypatch.setattr(run_plan, "available_memory_bytes", lambda: None)

    class Tiny:
        free = 1_000_000

    monkeypatch.setattr(run_plan.shutil, "disk_usage", lambda p: Tiny)
    with pytest.raises(InputError, match=r"writes up to \d+ MB, 1 MB is free"):
        run(RunRequest(big, out_dir=tmp_path / "d"))
    assert not (tmp_path / "m").exists() and not (tmp_path / "d").exists()
