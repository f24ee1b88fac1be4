"""The supervisor: records that are complete and honest whatever ends the run, and bit-reproducible sim runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import (
    RECORDING,
    SHORT_PROFILE,
    FaultyController,
    make_profile,
    read_signals,
)

from rig.controllers.baseline import BaselineController
from rig.core.errors import InputError
from rig.run import session
from rig.run.plan import RunRequest
from rig.run.supervisor import run

RECORD_KEYS = {
    "outcome",
    "outcome_reason",
    "profile",
    "controller",
    "backend",
    "seed",
    "started_utc",
    "ended_utc",
    "versions",
    "metrics",
    "measurements",
    "loop",
    "events",
    "artifacts",
}
LOOP_KEYS = {"ticks", "rate_hz", "missed", "late_p50_us", "late_p99_us", "late_max_us", "work_p99_us"}


def test_a_run_writes_a_complete_record(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r"))
    assert res.outcome == "PASS", res.reason
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert RECORD_KEYS <= set(rec)
    assert LOOP_KEYS <= set(rec["loop"])
    assert rec["loop"]["ticks"] == 3001 and rec["loop"]["missed"] == 0
    assert rec["profile"]["sha256"] and rec["profile"]["loaded"]["name"] == "short"
    assert rec["backend"]["plant"]["spool_hz"] == 500.0
    assert rec["controller"]["params"]["kp_v_per_m"] == BaselineController.Params().kp_v_per_m
    for k in ("s1rms_mm", "s1m_mm", "s1r_pct", "true_s1rms_mm", "true_s1m_mm", "true_s1r_pct"):
        assert isinstance(rec["metrics"][k], float)
    assert rec["measurements"] == [
        {"name": "s1rms_mm", "value": rec["metrics"]["s1rms_mm"], "min": None, "max": 50, "outcome": "PASS"}
    ]
    sig = read_signals(tmp_path / "r")
    assert len(sig["t_s"]) == 3001
    for col in (
        "t_s",
        "ref_x_m",
        "ref_v_mps",
        "ref_a_mps2",
        "ref_j_mps3",
        "y_x_m",
        "y_pa_pa",
        "y_pb_pa",
        "u_v",
        "s1_mm",
        "true_x_m",
        "true_v_mps",
        "true_pa_pa",
        "true_pb_pa",
        "ctrl_td_v_mps",
    ):
        assert col in sig
    # the metrics are what the signals say
    w = sig["t_s"] > 2.0 + 1e-6
    assert rec["metrics"]["s1rms_mm"] == pytest.approx(math.sqrt(np.mean(sig["s1_mm"][w] ** 2)))
    assert rec["metrics"]["s1m_mm"] == pytest.approx(np.max(np.abs(sig["s1_mm"][w])))
    assert len(sig["s1_mm"][w]) == 1000


def test_the_run_actually_tracks(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r"))
    sig = read_signals(res.out_dir)
    assert res.record["metrics"]["true_s1rms_mm"] < 3.0
    assert np.ptp(sig["true_x_m"]) > 0.08


def test_criteria_fail_gives_fail(tmp_path):
    prof = make_profile(SHORT_PROFILE.replace("{max: 50}", "{max: 0.001}"))
    res = run(RunRequest(prof, out_dir=tmp_path / "r"))
    assert res.outcome == "FAIL" and res.exit_status == 1
    assert "s1rms_mm" in res.reason and "<= 0.001" in res.reason


def test_a_seeded_run_is_bit_reproducible(short_profile, tmp_path):
    a = run(RunRequest(short_profile, seed=11, out_dir=tmp_path / "a"))
    b = run(RunRequest(short_profile, seed=11, out_dir=tmp_path / "b"))
    c = run(RunRequest(short_profile, seed=12, out_dir=tmp_path / "c"))
    assert (a.out_dir / "signals.parquet").read_bytes() == (b.out_dir / "signals.parquet").read_bytes()
    assert (a.out_dir / "signals.parquet").read_bytes() != (c.out_dir / "signals.parquet").read_bytes()
    ra, rb = a.record, b.record
    for r in (ra, rb):
        for k in ("started_utc", "ended_utc", "telemetry"):  # wall clock, and how fast the recording was sent
            r.pop(k)
        for k in list(r["loop"]):
            if k.startswith(("late_", "work_", "rate_", "wall_", "speed_", "cpu_")):
                r["loop"].pop(k)
    assert json.dumps(ra, sort_keys=True) == json.dumps(rb, sort_keys=True)


def _last_command_safe(cls):
    b = cls.instances[-1]
    assert b.writes and b.writes[-1] == 5.0, "the last command written must be the safe 5.0 V"
    assert b.state == "closed"


def test_backend_failure_mid_run_ends_error_with_signals_up_to_it(short_profile, tmp_path, recording_backend):
    recording_backend.fail_on_tick = 1234
    res = run(RunRequest(short_profile, backend=RECORDING, out_dir=tmp_path / "r"))
    assert res.outcome == "ERROR" and "simulated read failure at tick 1234" in res.reason
    assert res.record["loop"]["ticks"] == 1234
    assert "Traceback" in res.record["error"]["traceback"]
    assert len(read_signals(res.out_dir)["tick"]) == 1234
    assert res.record["metrics"]["s1rms_mm"] is None, "no metric for a window the run never reached"
    _last_command_safe(recording_backend)


@pytest.mark.parametrize(
    "fault, outcome, words, ended_by, status",
    [
        ("nan", "FAIL", "non-finite command", "interlock", 1),  # the unit under test's verdict
        ("interrupt", "ABORTED", "interrupted", "SIGINT", 130),
        ("bug", "ERROR", "ZeroDivisionError: controller bug", "rig", 3),
    ],
)
def test_controller_faults_end_safe_with_a_record(
    short_profile, tmp_path, recording_backend, monkeypatch, fault, outcome, words, ended_by, status
):
    monkeypatch.setattr(FaultyController, "fault", fault)
    res = run(
        RunRequest(short_profile, controller="helpers:FaultyController", backend=RECORDING, out_dir=tmp_path / "r")
    )
    assert res.outcome == outcome and words in res.reason
    assert res.record["ended_by"] == ended_by and res.exit_status == status
    assert res.record["loop"]["ticks"] == 500
    rec = json.loads((res.out_dir / "record.json").read_text())
    assert rec["outcome"] == outcome
    assert [e["state"] for e in rec["events"]][:4] == ["idle", "configured", "armed", "running"]
    _last_command_safe(recording_backend)


#: the short profile's sinusoid from mid-stroke (sin, not −cos): the piston starts at 0 and moves out to 50 mm
FROM_MID = SHORT_PROFILE.replace("frequency_hz: 0.5}", "frequency_hz: 0.5, phase_rad: 0}")


def test_position_interlock_trips_and_the_unit_under_test_fails(tmp_path, recording_backend):
    prof = make_profile(FROM_MID + "safety: {x_limit_m: 0.04}\n")
    res = run(RunRequest(prof, backend=RECORDING, out_dir=tmp_path / "r"))
    assert res.outcome == "FAIL" and "soft stroke limit ±40.0 mm at t = 0.298 s" in res.reason  # the controller's
    assert res.record["ended_by"] == "interlock" and res.exit_status == 1
    sig = read_signals(res.out_dir)
    assert np.all(np.abs(sig["y_x_m"]) <= 0.04) and len(sig["tick"]) == 298
    _last_command_safe(recording_backend)


def test_pressure_interlock_trips_and_the_unit_under_test_fails(tmp_path, recording_backend):
    prof = make_profile(SHORT_PROFILE + "safety: {p_max_pa: 5.0e5}\n")
    res = run(RunRequest(prof, backend=RECORDING, out_dir=tmp_path / "r"))
    assert res.outcome == "FAIL" and "chamber pressure" in res.reason and res.record["ended_by"] == "interlock"
    _last_command_safe(recording_backend)


@pytest.mark.parametrize("safety", ["{x_limit_m: 0.03}", "{p_max_pa: 4.0e5}"])
def test_an_interlock_before_the_first_command_is_the_benchs(tmp_path, recording_backend, safety):
    """At tick 0 the controller has not commanded anything: the rig started beyond its limits (or the profile's
    limits do not fit the start): an ERROR of the bench, not a verdict on the controller."""
    prof = make_profile(SHORT_PROFILE + f"safety: {safety}\n")
    res = run(RunRequest(prof, backend=RECORDING, out_dir=tmp_path / "r"))
    assert res.outcome == "ERROR" and res.reason.endswith("at t = 0.000 s, before the controller's first command")
    assert res.record["ended_by"] == "bench" and res.exit_status == 3
    _last_command_safe(recording_backend)


@pytest.mark.system(serial=True)
@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_a_record_is_written_before_the_loop_starts(short_profile, tmp_path, monkeypatch, engine):
    from rig.run import compiled

    seen = {}

    def spy(*a, **kw):
        seen["record"] = json.loads((tmp_path / "r" / "record.json").read_text())
        raise KeyboardInterrupt

    monkeypatch.setattr(session, "run_loop", spy)
    monkeypatch.setattr(compiled, "run_compiled", spy)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", loop_engine=engine))
    assert seen["record"]["outcome"] == "RUNNING"
    assert res.outcome == "ABORTED"


def test_out_dir_that_is_not_a_run_is_refused(short_profile, tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "precious.txt").write_text("x")
    with pytest.raises(InputError, match="holds no record.json"):
        run(RunRequest(short_profile, out_dir=tmp_path / "r"))
    assert (tmp_path / "r" / "precious.txt").read_text() == "x"


def test_software_disturbance_injection_for_backends_that_cannot(tmp_path, monkeypatch):
    """A backend without native injection gets the disturbance added by the loop, before the controller."""
    prof = make_profile(
        SHORT_PROFILE + "disturbances: [{kind: sensor_step, magnitude_m: 0.004, start_s: 1, end_s: 2}]\n"
    )
    res = run(RunRequest(prof, backend="helpers:NoInjectSim", out_dir=tmp_path / "r"))
    sig = read_signals(res.out_dir)
    inside = (sig["t_s"] >= 1) & (sig["t_s"] < 2)
    assert np.allclose((sig["y_x_m"] - sig["true_x_m"])[inside].mean(), 0.004, atol=2e-4)
    assert np.allclose((sig["y_x_m"] - sig["true_x_m"])[~inside].mean(), 0.0, atol=2e-4)


# ---------------------------------------------------------------------------------------------------------------
# 12. the safe command is in the record and beside the signals


def test_the_safe_command_that_ended_the_run_is_recorded(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.record["safe_stop"] == {"command_v": 5.0, "sent": True, "after_tick": 3000, "device_applies_v": 5.0}
    meta = pq.read_schema(tmp_path / "r" / "signals.parquet").metadata
    assert meta[b"rig.safe_command_v"] == b"5.0" and meta[b"rig.safe_command_after_tick"] == b"3000"
