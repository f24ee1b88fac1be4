"""rig.cli.recover: rig recover DIR... — each directory in turn whatever the one before it did, the line it prints
for each, and the worst status. The runs are made from one 1 s lockstep run on the sim: its record set back to
RUNNING, with the process it names alive (this one) or gone."""

from __future__ import annotations

import json
import shutil

import pytest
from helpers import SHORT_PROFILE, make_profile, rig

from rig.cli import build_parser
from rig.cli import recover as cli_recover
from rig.record import files as records
from rig.run.plan import RunRequest
from rig.run.supervisor import run


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    d = tmp_path_factory.mktemp("recover") / "r"
    res = run(RunRequest(make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"]), controller="baseline",
                         out_dir=d, rerun="off"))  # fmt: skip
    assert res.outcome == "PASS", res.reason
    return d


def _copy(finished, tmp_path, name, **record):
    """A copy of the run, its record changed by ``record`` (a value None: the field removed)."""
    d = tmp_path / name
    shutil.copytree(finished, d)
    raw = json.loads((d / "record.json").read_text())
    for k, v in record.items():
        if v is None:
            raw.pop(k, None)
        else:
            raw[k] = v
    (d / "record.json").write_text(json.dumps(raw))
    return d


def test_a_finished_run_has_nothing_to_recover_and_says_why(finished, tmp_path):
    gone = _copy(finished, tmp_path, "no_signals")
    (gone / "signals.parquet").unlink()
    r = rig("recover", finished, gone)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [
        f"{finished}: nothing to recover: the run finished (PASS) and its signals.parquet is there",
        f"{gone}: nothing to recover: the run finished (PASS) with no signals.parquet and no journal to rebuild it "
        "from",
    ]
    assert records.read_record(finished)["outcome"] == "PASS"


def test_a_dead_runs_record_is_completed_aborted(finished, tmp_path):
    dead = _copy(finished, tmp_path, "dead", outcome="RUNNING", process={"node": "elsewhere", "pid": 1})
    (dead / "signals.parquet").unlink()
    r = rig("recover", dead)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"{dead}: ABORTED — ") and r.stdout.count("\n") == 1
    rec = records.read_record(dead)
    assert rec["outcome"] == "ABORTED" and rec["recovered"]
    assert "nothing to recover" in rig("recover", dead).stdout  # done once


def test_each_directory_in_turn_and_the_worst_status(finished, tmp_path):
    # the record names this process, alive: the run is still going; a directory with no record is not a run
    going = _copy(finished, tmp_path, "going", outcome="RUNNING")
    empty = tmp_path / "empty"
    empty.mkdir()
    r = rig("recover", going, empty, finished)
    assert r.returncode == 2
    err = r.stderr.splitlines()
    assert len(err) == 2 and all(ln.startswith("rig: error: ") for ln in err)
    assert f"{going}: the run is still going (process " in err[0] and "nothing to recover" in err[0]
    assert str(empty) in err[1]
    assert r.stdout == f"{finished}: nothing to recover: the run finished (PASS) and its signals.parquet is there\n"
    assert records.read_record(going)["outcome"] == "RUNNING"  # left alone


def test_the_handler_takes_paths_and_at_least_one():
    a = build_parser(["recover"]).parse_args(["recover", "a", "b"])
    assert [str(p) for p in a.runs] == ["a", "b"] and a.handler is cli_recover.cmd_recover
    r = rig("recover")
    assert r.returncode == 2 and "the following arguments are required: RUN_DIR" in r.stderr
