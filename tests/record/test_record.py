"""The run record as a typed model (rig.record.schema), the one exit-status table, and the signal layout (issue 17).

``tests/data/records/`` holds record.json files written by the rig before the typed model existed (a lockstep sim
run, a CAN replay with its own ``replay`` section, a real-time run with ``journal``, ``realtime_settings`` and
``telemetry``): they must open, and read back key for key.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import SHORT_PROFILE, TESTS, make_profile, rig

from rig.core.errors import Aborted, InputError, RigError
from rig.record.read import open_run
from rig.record.schema import (
    EXIT_BAD_INPUT,
    EXIT_STATUS,
    Event,
    Measurement,
    Outcome,
    RunRecord,
    Verdict,
    aggregate_exit_status,
    counts_exit_status,
    error_exit_status,
    exit_status,
)
from rig.run.buffers import Buffers
from rig.run.layout import SignalLayout
from rig.run.plan import RunRequest, plan_run
from rig.run.supervisor import run

FIXTURES = TESTS / "data" / "records"
KINDS = ("sim", "replay", "realtime")
#: record fields that differ between two runs of the same request: when, where, with what, how fast
VOLATILE = {"started_utc", "ended_utc", "versions", "host", "process"}
LOOP_TIMING = {"rate_hz", "wall_s", "speed_factor", "cpu_s", "late_p50_us", "late_p99_us", "late_p999_us",
               "late_max_us", "work_p50_us", "work_p99_us", "work_max_us"}  # fmt: skip


def _fixture(kind: str, tmp_path: Path) -> Path:
    d = tmp_path / kind
    d.mkdir()
    shutil.copy(FIXTURES / kind / "record.json", d / "record.json")
    return d


@pytest.mark.parametrize("kind", KINDS)
def test_a_record_written_before_the_model_opens_and_reads_back_key_for_key(kind, tmp_path):
    d = _fixture(kind, tmp_path)
    raw = json.loads((d / "record.json").read_text())
    run_dir = open_run(d)
    rec = run_dir.record
    assert rec.outcome is Outcome.PASS and run_dir.raw == raw
    assert all(isinstance(m, Measurement) and isinstance(m.outcome, Verdict) for m in rec.measurements)
    assert all(isinstance(e, Event) for e in rec.events) and rec.events[0].state == "idle"
    assert rec.metrics["s1rms_mm"] == raw["metrics"]["s1rms_mm"]
    assert isinstance(rec.loop["ticks"], int)  # a number is read as it was written: 2001 stays an int
    dumped = rec.to_json_dict()
    assert list(dumped) == list(raw) and json.dumps(dumped, indent=2) == json.dumps(raw, indent=2)


@pytest.mark.parametrize("kind", KINDS)
def test_a_record_from_before_the_uut_section_has_none_and_one_with_it_keeps_it_in_its_place(kind, tmp_path):
    d = _fixture(kind, tmp_path)
    raw = json.loads((d / "record.json").read_text())
    assert "uut" not in raw and open_run(d).record.uut is None  # issue 27 came after these were written
    keys = list(raw)
    at = keys.index("seed") + 1
    uut = {"dut": "SN-1", "operator": "alice", "station": None}
    with_uut = {k: raw[k] for k in keys[:at]} | {"uut": uut} | {k: raw[k] for k in keys[at:]}
    (d / "record.json").write_text(json.dumps(with_uut))
    rec = open_run(d).record
    assert rec.uut == uut and list(rec.to_json_dict()) == list(with_uut)


def test_a_backends_and_a_plugins_own_sections_are_kept(tmp_path):
    d = _fixture("replay", tmp_path)
    raw = json.loads((d / "record.json").read_text())
    raw["my_plugin"] = {"gain": 2, "notes": ["kept"]}
    (d / "record.json").write_text(json.dumps(raw))
    rec = open_run(d).record
    assert rec.section("replay")["mismatches"] == 0 and rec.section("my_plugin") == {"gain": 2, "notes": ["kept"]}
    assert rec.to_json_dict() == raw
    detail = rec.measurements[-1]
    assert detail.name == "replay_mismatches" and detail.detail.startswith("replay: all")
    r = rig("show", d)
    assert r.returncode == 0 and "replay\n  2001 ticks compared" in r.stdout


@pytest.mark.parametrize(
    "damage, words",
    [
        ({"outcome": "MAYBE"}, "outcome: expected one of 'RUNNING', 'PASS', 'FAIL', 'ERROR' or 'ABORTED', got 'MAYBE'"),
        ({"replay": [1]}, "replay: expected a JSON dict, got list"),
        ({"artifacts": ["record.json", 3]}, "artifacts[1]: expected a JSON str, got int"),
        ({"seed": True}, "seed: expected a JSON int, got bool"),
        ({"measurements": [{"name": "x", "outcome": "GOOD"}]}, "measurements[0].outcome: expected one of"),
        ({"uut": "SN-1"}, "uut: expected a JSON dict, got str"),
    ],
)
def test_a_damaged_section_is_one_line_naming_it(tmp_path, damage, words):
    d = _fixture("replay", tmp_path)
    raw = json.loads((d / "record.json").read_text())
    (d / "record.json").write_text(json.dumps({**raw, **damage}))
    with pytest.raises(InputError) as e:
        open_run(d)
    assert str(e.value).startswith(f"{d / 'record.json'}: ") and words in str(e.value)
    assert "\n" not in str(e.value)


def test_the_supervisor_writes_the_record_it_wrote_before_the_model(tmp_path):
    """The fixture's run again (same profile, controller and seed): the same keys in the same order, and the same
    values but for when, where and how fast it ran — and but for what issue 19 changed on purpose: the four
    ``true_true_*`` metrics (always null) are gone, and ``ended_by`` follows the reason; and what issue 20 changed:
    a 2 s run with a 2 s rolling window cannot show convergence, so ``convergence_s`` is null (it said 2.0); and what
    issue 26 added: the resolved profile's ``timing_budget``; and what issue 27 added: the ``uut`` section after the
    seed (nothing named here: every key null); and what issue 29 added: the loop's ``engine`` and ``work_timing``."""
    old = json.loads((FIXTURES / "sim" / "record.json").read_text())
    old["metrics"] = {k: v for k, v in old["metrics"].items() if not k.startswith("true_true_")}
    old["metrics"] |= {"convergence_s": None, "true_convergence_s": None}
    # issue 26: every resolved profile has its timing budget (the defaults here: one period, no missed tick)
    old["profile"]["loaded"]["timing_budget"] = {"late_max_us": None, "missed_ticks": 0}
    keys = list(old)
    old = {k: old[k] for k in keys[:2]} | {"ended_by": "criteria"} | {k: old[k] for k in keys[2:]}
    keys = list(old)
    at = keys.index("seed") + 1  # issue 27: who and what the run was for
    old = (
        {k: old[k] for k in keys[:at]}
        | {"uut": {"dut": None, "operator": None, "station": None}}
        | {k: old[k] for k in keys[at:]}
    )
    # issue 29: which loop ran the ticks, and how the compiled one timed their work, before the CPU time
    lk = list(old["loop"])
    at = lk.index("cpu_s")
    old["loop"] = (
        {k: old["loop"][k] for k in lk[:at]}
        | {"engine": "compiled", "work_timing": "per chunk of 5000 ticks, shared evenly over them"}
        | {k: old["loop"][k] for k in lk[at:]}
    )
    prof = make_profile(SHORT_PROFILE, ["duration_s=2", "metrics.window_s=1"])
    res = run(RunRequest(prof, controller="arnnc", seed=4, out_dir=tmp_path / "r", rerun="off"))
    new = json.loads((tmp_path / "r" / "record.json").read_text())
    assert new == res.record and res.run_record.to_json_dict() == res.record
    assert list(new) == list(old)
    for key in set(old) - VOLATILE - {"loop"}:
        assert new[key] == old[key], key
    assert list(new["loop"]) == list(old["loop"])
    assert {k: v for k, v in new["loop"].items() if k not in LOOP_TIMING} == {
        k: v for k, v in old["loop"].items() if k not in LOOP_TIMING
    }
    assert res.outcome is Outcome.PASS and res.outcome == "PASS" and res.exit_status == 0


@pytest.mark.parametrize(
    "kind, reason",
    [
        # issue 28: a real-time run was told "a lockstep run keeps its signals in memory"
        ("realtime", "the rig process died and left no journal (signals.journal.arrows: the journal process did not"),
        ("sim", "the rig process died before any signal reached the disk (a lockstep run keeps its signals in memory"),
    ],
)
def test_a_running_record_is_recovered_through_the_model(kind, reason, tmp_path):
    d = _fixture(kind, tmp_path)
    raw = json.loads((d / "record.json").read_text())
    raw.update(outcome="RUNNING", process={"node": "elsewhere", "pid": 1, "start_ticks": 1})
    for key in ("safe_stop", "metrics", "measurements", "loop", "telemetry", "events", "artifacts"):
        raw.pop(key, None)
    (d / "record.json").write_text(json.dumps(raw))
    r = rig("recover", d)
    assert r.returncode == 0 and f"{d}: ABORTED — {reason}" in r.stdout, r.stdout
    rec = json.loads((d / "record.json").read_text())
    assert rec["outcome"] == "ABORTED" and rec["loop"] == {"ticks": 0} and rec["metrics"] == {}
    assert rec["events"][-1]["state"] == "fault" and rec["artifacts"] == ["record.json"]
    assert "nothing to recover: the run finished (ABORTED) with no signals.parquet" in rig("recover", d).stdout


# -- the exit-status table ------------------------------------------------------------------------------------------


def test_one_run_exits_with_its_outcomes_status():
    table = {o.value: s for o, s in EXIT_STATUS.items()}
    assert table == {"PASS": 0, "FAIL": 1, "ERROR": 3, "ABORTED": 130, "RUNNING": 3}
    assert exit_status("FAIL") == 1 and exit_status(Outcome.ABORTED) == 130 and exit_status("no such outcome") == 3
    assert exit_status("ABORTED", "SIGTERM") == 143 and exit_status("ABORTED", "SIGINT") == 130
    assert exit_status("ABORTED", "killed") == 3  # its process died: rig recover completed it
    assert exit_status("FAIL", "interlock") == 1


@pytest.mark.parametrize(
    "outcomes, interrupted, signal_name, status",
    [
        ([], False, None, 0),
        (["PASS", "PASS"], False, None, 0),
        (["PASS", "FAIL"], False, None, 1),
        (["FAIL", "ERROR", "PASS"], False, None, 3),
        (["ABORTED"], False, None, 3),  # a run stopped from outside while the batch went on: the tool's failure
        (["PASS"], True, None, 3),  # stopped early by itself (a worker died)
        (["PASS", "ABORTED"], True, "SIGINT", 130),
        (["FAIL", "ERROR"], True, "SIGTERM", 143),
    ],
)
def test_many_runs_exit_with_the_worst_status_or_the_signals(outcomes, interrupted, signal_name, status):
    assert aggregate_exit_status(outcomes, interrupted, signal_name) == status
    counts = {o: outcomes.count(o) for o in ("PASS", "FAIL", "ERROR", "ABORTED")}
    assert counts_exit_status(counts, interrupted, signal_name) == status


def test_errors_exit_2_for_bad_input_3_otherwise_and_a_signals_status_for_an_interrupt():
    assert error_exit_status(InputError("x")) == EXIT_BAD_INPUT == 2
    assert error_exit_status(RigError("x")) == 3 and error_exit_status(ZeroDivisionError()) == 3
    assert error_exit_status(KeyboardInterrupt()) == 130 and error_exit_status(KeyboardInterrupt(), "SIGTERM") == 143
    assert error_exit_status(Aborted("stopped by signal SIGTERM", signal="SIGTERM")) == 143


def test_an_outcome_is_its_text_wherever_it_goes():
    assert Outcome.PASS == "PASS" and f"{Outcome.FAIL}" == "FAIL" and json.dumps([Outcome.ERROR]) == '["ERROR"]'
    assert {"PASS": 1}[Outcome.PASS] == 1
    record = RunRecord(outcome=Outcome.ABORTED, outcome_reason="x")
    assert type(record.to_json_dict()["outcome"]) is str


# -- the signal layout ----------------------------------------------------------------------------------------------


def _layout_and_buffers(text: str = SHORT_PROFILE, overrides=()) -> tuple[SignalLayout, Buffers]:
    prof = make_profile(text, ["duration_s=0.01", "metrics.window_s=0.005", *overrides])
    plan = plan_run(RunRequest(prof, controller="arnnc", rerun="off"))
    layout = plan.layout
    buf = Buffers.allocate(layout)
    n = layout.n_ticks
    buf.tick[:] = np.arange(n)
    rng = np.random.default_rng(1)
    for a in (buf.meas, buf.u_ctrl_v, buf.u_v, buf.diag, buf.truth):
        a[...] = rng.normal(size=a.shape)
    buf.late_ns[:] = 1000
    buf.work_ns[:] = 2000
    return layout, buf


def test_the_layout_names_every_column_it_builds_with_its_dtype():
    layout, buf = _layout_and_buffers()
    cols, timing = layout.columns(buf, 0, layout.n_ticks)
    assert tuple(cols) == layout.names and list(timing) == ["tick", "late_us", "work_us"]
    assert all(cols[c].dtype == layout.dtype(c) for c in layout.names)
    assert "true_s1_mm" in layout.names and "ctrl_theta1" in layout.names and "load_force_n" not in layout.names


def test_a_layout_with_load_forces_names_the_load_columns():
    spring = "disturbances:\n  - {kind: spring, start_s: 0, end_s: 0.01, stiffness_n_m: 100}\n"
    layout, buf = _layout_and_buffers(SHORT_PROFILE + spring)
    cols, _ = layout.columns(buf, 0, layout.n_ticks)
    assert tuple(cols) == layout.names and {"load_force_n", "load_stiffness_n_m"} <= set(cols)
    assert np.all(cols["load_stiffness_n_m"][:-1] == 100.0)  # [start_s, end_s): the last tick is at end_s


def test_the_layout_as_plain_data_builds_the_same_columns():
    layout, buf = _layout_and_buffers()
    plain = layout.to_plain()
    assert {type(v) for v in plain.values()} <= {float, bool, tuple, np.ndarray, type(None)}
    again = SignalLayout.from_plain(plain)
    a, b = layout.columns(buf, 2, 7)[0], again.columns(buf, 2, 7)[0]
    assert list(a) == list(b) and all(np.array_equal(a[k], b[k]) for k in a)
