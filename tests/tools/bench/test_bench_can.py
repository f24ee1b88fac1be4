"""``rig bench --can`` (rig/tools/bench/can.py): the run it asks for, the figures it keeps of the run's record, and
the lines it prints for given figures. The run itself is replaced: a real-time run is the soak's and the real-time
bench's subject, and its figures are never judged by a test."""

from __future__ import annotations

from types import SimpleNamespace

from rig.tools.bench import can as bench_can
from rig.tools.bench.common import BENCH_PROFILE

LOOP = {
    "ticks": 5000,
    "missed": 2,
    "late_p50_us": 12.24,
    "late_p99_us": 80.0,
    "late_p999_us": 410.5,
    "late_max_us": 900.0,
    "work_p50_us": 20.0,
    "work_p99_us": 55.5,
    "work_max_us": 130.26,
    "speed_factor": 1.0,
    "period_s": 1e-3,
}


def _fake_run(record: dict, outcome: str = "PASS"):
    asked = []

    def run(req):
        asked.append(req)
        return SimpleNamespace(record=record, outcome=outcome)

    return run, asked


def test_can_realtime_runs_arnnc_in_real_time_on_each_protocol_path_with_its_emulator(monkeypatch):
    run, asked = _fake_run({"loop": LOOP, "realtime_settings": {"sched_fifo": True}})
    monkeypatch.setattr(bench_can, "run", run)
    out = bench_can.can_realtime(5.0, quiet=True)
    assert [r.backend for r in asked] == ["can", "canopen", "dbc"]
    for req in asked:
        assert req.controller == "arnnc" and req.realtime is True and req.backend_options["emulator"] is True
        assert req.backend_options["interface"] == "virtual"
        assert req.profile.spec.duration_s == 5.0 and req.profile.spec.metrics.window_s == 5.0
        assert req.profile.source == str(BENCH_PROFILE)
        assert req.profile.spec.timing_budget.late_max_us == 10_000.0  # the safety limits' budget
    assert asked[0].backend_options == {"interface": "virtual", "channel": "rig-bench-can", "emulator": True}
    assert asked[1].backend_options["node_id"] == 5 and "x_m" in asked[1].backend_options["channels"]
    assert asked[2].backend_options["dbc"].endswith("demo_io.dbc")
    # the loop's figures only, with the outcome and whether the loop had SCHED_FIFO; the ratios to the can path's
    assert out["can"] == {
        **{k: v for k, v in LOOP.items() if k not in ("speed_factor", "period_s")},
        "outcome": "PASS",
        "outcome_reason": None,
        "sched_fifo": True,
    }
    assert out["ratios"] == {"canopen": {"p50": 1.0, "p99": 1.0}, "dbc": {"p50": 1.0, "p99": 1.0}}


def test_a_long_can_run_judges_its_last_12_s_and_a_record_without_settings_says_none(monkeypatch, capsys):
    run, asked = _fake_run({"loop": LOOP}, outcome="ERROR")
    monkeypatch.setattr(bench_can, "run", run)
    out = bench_can.can_realtime(30.0)
    assert asked[0].profile.spec.metrics.window_s == 12.0
    assert out["can"]["sched_fifo"] is None and out["can"]["outcome"] == "ERROR"
    assert (
        "bench: 30 s real time over the virtual CAN bus, canopen path, emulator in-process" in capsys.readouterr().err
    )


def test_format_can_prints_the_figures_to_a_tenth_of_a_microsecond_and_the_ratios():
    row = {**LOOP, "outcome": "PASS", "sched_fifo": False}
    c = {"can": row, "canopen": {**row, "work_p50_us": 30.0}, "dbc": row,
         "ratios": {"canopen": {"p50": 1.5, "p99": 1.0}, "dbc": {"p50": 1.0, "p99": None}}}  # fmt: skip
    lines = bench_can.format_can(c).splitlines()
    assert lines[:3] == [
        "CAN real time, can path (virtual bus, emulator in-process, ARNNC, SCHED_FIFO False): 5000 ticks, 2 missed, "
        "outcome PASS",
        "  lateness µs  p50 12.2  p99 80.0  p99.9 410.5  max 900.0",
        "  work µs      p50 20.0  p99 55.5  max 130.3",
    ]
    assert lines[5] == "  work µs      p50 30.0  p99 55.5  max 130.3"
    assert lines[-2:] == [
        "work per tick, canopen / can (side by side, this invocation): p50 1.50×  p99 1.00×",
        "work per tick, dbc / can (side by side, this invocation): p50 1.00×  p99 n/a",
    ]
