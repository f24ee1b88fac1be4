"""Nothing lost under load and faults, round two (issue 19): each defect the second adversarial run and a loaded CI
found on main, as a test that failed there. The numbers in the section titles are the issue's.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import yaml
from helpers import REPO, RT_MARGINS, SHORT_PROFILE, make_profile, read_signals, rig, rig_process

from rig.batch.campaign.rows import RowLog
from rig.batch.campaign.runner import removed_on_bad_input
from rig.batch.campaign.spec import METRIC_COLUMNS, SweepSpec
from rig.batch.campaign.sweep import count_points, expand_sweep
from rig.cli import main
from rig.core import metrics
from rig.core.errors import InputError
from rig.record import files as records
from rig.run import session as session_module
from rig.run.buffers import Buffers
from rig.run.journal import JOURNAL_FILE
from rig.run.layout import SignalLayout
from rig.run.loop import Interlocks, run_loop
from rig.run.pacing import Realtime
from rig.run.plan import RunRequest
from rig.run.supervisor import run


def _one_line(r, status: int) -> str:
    """The one stderr line of a command that exited ``status`` (no traceback)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == status, r.stdout + r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


# ---------------------------------------------------------------------------------------------------------------
# 10. every metric once, its prefix once


def test_a_record_names_each_metric_once_and_the_true_prefix_once(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    names = set(json.loads((tmp_path / "r" / "record.json").read_text())["metrics"])
    assert names == {*metrics.TRACKING_METRICS, "du_rms_v", "convergence_window_s"}
    assert not [n for n in names if n.startswith("true_true_")]
    # a sim run has every one (a 3 s run cannot show convergence in a 2 s rolling window: that one is null)
    assert all(res.record["metrics"][n] is not None for n in metrics.TRACKING_METRICS if "convergence" not in n)
    assert len(METRIC_COLUMNS) == len(set(METRIC_COLUMNS)) and set(METRIC_COLUMNS) == names


def test_tracking_metrics_of_one_signal_are_its_four_names_with_the_prefix():
    t = np.arange(3001) * 1e-3
    out = metrics.tracking_metrics(t, np.full_like(t, 1e-3), 1.0, 0.05, 3.0, prefix="true_")
    assert set(out) == {f"true_{m}" for m in metrics.ERROR_METRICS}


# ---------------------------------------------------------------------------------------------------------------
# 11. minor: a metric is a number or null, never a string


def test_a_relative_error_that_overflows_is_null_not_the_string_inf(tmp_path):
    prof = make_profile(SHORT_PROFILE, ["reference.amplitude_m=1e-320"])
    run(RunRequest(prof, out_dir=tmp_path / "r", rerun="off"))
    m = json.loads((tmp_path / "r" / "record.json").read_text())["metrics"]
    assert m["s1r_pct"] is None and m["true_s1r_pct"] is None
    assert m["s1rms_mm"] is not None
    assert not [k for k, v in m.items() if isinstance(v, str)]


# ---------------------------------------------------------------------------------------------------------------
# 1. a campaign's size is counted before it is built


def _limited_memory(limit_bytes: int):
    """A subprocess's address space capped: the unbounded grid of main fails with a MemoryError there instead of
    taking the machine's memory (23.6 GB and the OOM killer)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return limit


HUGE_GRID = """
schema_version: 1
name: huge
profiles: [{profile}]
sweep:
  grid:
    plant.payload_kg: {{start: 0, stop: 1, num: 100000}}
    plant.params.ps_pa: {{start: 5.0e+5, stop: 7.0e+5, num: 100000}}
"""


@pytest.mark.parametrize("extra", [["--dry-run"], []], ids=["dry-run", "run"])
def test_a_campaign_too_large_to_plan_is_refused_with_its_count_before_anything_is_built(tmp_path, extra):
    f = tmp_path / "huge.yaml"
    f.write_text(HUGE_GRID.format(profile=REPO / "profiles" / "paper" / "sine_025hz.yaml"))
    t0 = time.monotonic()
    r = rig_process("campaign", f, "--out", tmp_path / "out", *extra, timeout=120, preexec_fn=_limited_memory(2 << 30))
    line = _one_line(r, 2)
    assert line.startswith(f"rig: error: {f}: sweep: 10000000000 points × 1 profiles × 1 controllers × 1 seeds")
    assert "= 10000000000 runs" in line and "is available" in line
    assert time.monotonic() - t0 < 60 and not (tmp_path / "out").exists()


def test_the_count_of_a_sweep_is_the_product_of_its_blocks():
    spec = SweepSpec.model_validate(
        {
            "grid": {"a": [1, 2, 3], "b": {"start": 0, "stop": 1, "num": 5}},
            "zip": {"c": [1, 2], "d": [3, 4]},
            "lhs": {"n": 7, "params": {"e": {"uniform": [0, 1]}}},
        }
    )
    assert count_points(spec) == 3 * 5 * 2 * 7 == len(expand_sweep(spec)[1])
    assert count_points(None) == 1


# ---------------------------------------------------------------------------------------------------------------
# 2. a run that ends at tick 0 costs no report


def _case_file(tmp_path, name: str, sets: dict) -> Path:
    data = yaml.safe_load((REPO / "profiles" / "paper" / f"{name}.yaml").read_text())
    data.update(duration_s=1, metrics={"window_s": 0.5})
    for key, value in sets.items():
        data.setdefault(key, {}).update(value)
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_a_suite_whose_run_ends_at_tick_0_still_writes_its_summaries_junit_and_the_other_figures(tmp_path):
    step = _case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})  # -90 mm at t = 0: trips before a command
    sine = _case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(
        f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{step.name}, {sine.name}]\n"
    )
    out = tmp_path / "out"
    r = rig("suite", tmp_path / "s.yaml", "--out", out, "--junit", tmp_path / "j.xml", "--quiet")
    assert r.returncode == 3, r.stdout + r.stderr  # the tick-0 trip is the bench's (see the exit-status tests)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [x["outcome"] for x in summary["runs"]] == ["ERROR", "PASS"]
    assert (out / "summary.md").is_file() and (tmp_path / "j.xml").is_file()
    assert {"table3.md", "fig_sine_025hz_error.png", "fig_sine_025hz_command.png"} <= set(summary["report"])
    assert "fig_step_error.png" not in summary["report"] and not summary.get("report_errors")


def test_a_signal_while_the_suites_report_is_drawn_finishes_the_report_and_the_summary_says_so(tmp_path, monkeypatch):
    """A SIGINT while the paper report's figures were drawn (after every run) raised half-way through a figure: the
    suite exited 130 with a summary that said it was not interrupted and no table3.md (signal_harness.py, suite
    SIGINT at 4.85 s under load). The report is finished, and the summary names the signal that stopped the suite
    after its runs."""
    from rig.analysis import plots
    from rig.batch import suite as suites

    real = plots.case_error_figure

    def sigint_then_draw(*a, **kw):
        os.kill(os.getpid(), signal.SIGINT)  # the Ctrl-C, while a figure is drawn
        return real(*a, **kw)

    monkeypatch.setattr(plots, "case_error_figure", sigint_then_draw)
    sine = _case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{sine.name}]\n")
    summary = suites.run_suite(
        suites.load_suite(tmp_path / "s.yaml"), ["arc"], tmp_path / "out", progress=False, rerun="off",
    )  # fmt: skip
    assert summary["interrupted_by"] == "SIGINT" and not summary["interrupted"]  # every run had ended
    assert "table3.md" in summary["report"] and "fig_sine_025hz_error.png" in summary["report"]
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["interrupted_by"] == "SIGINT"
    assert suites.suite_exit_status(summary) == 130


def test_a_figure_that_fails_is_a_stage_error_and_the_summaries_are_written_first(tmp_path, monkeypatch):
    from rig.analysis import plots
    from rig.batch import suite as suites

    def broken(*a, **kw):
        assert (tmp_path / "out" / "summary.json").is_file() and (tmp_path / "j.xml").is_file()
        raise RuntimeError("a figure that cannot be drawn")

    monkeypatch.setattr(plots, "case_error_figure", broken)
    sine = _case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{sine.name}]\n")
    summary = suites.run_suite(
        suites.load_suite(tmp_path / "s.yaml"), ["arc"], tmp_path / "out", progress=False, rerun="off",
        junit=tmp_path / "j.xml",
    )  # fmt: skip
    assert summary["report_errors"] == [
        {"stage": "fig_sine_025hz_error.png", "error": "RuntimeError: a figure that cannot be drawn"}
    ]
    assert "table3.md" in summary["report"] and "fig_sine_025hz_command.png" in summary["report"]
    on_disk = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert on_disk["report_errors"] == summary["report_errors"]
    assert "fig_sine_025hz_error.png: RuntimeError" in (tmp_path / "out" / "summary.md").read_text()
    assert suites.suite_exit_status(summary) == 3  # the runs passed; the tool did not finish its report


def test_plot_of_a_run_without_ticks_is_one_line(tmp_path):
    p = _case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})
    assert rig("run", p, "--rerun", "off", "--out", tmp_path / "r").returncode == 3
    line = _one_line(rig("plot", tmp_path / "r"), 2)
    assert line.startswith(f"rig: error: {tmp_path / 'r'}: the run has no ticks to plot (it ended ERROR at tick 0")


# ---------------------------------------------------------------------------------------------------------------
# 3. a journal's rows come back whatever the outcome

RT_SETS = ["duration_s=1", "metrics.window_s=0.5", *RT_MARGINS]


def test_after_a_disk_filled_the_journals_rows_are_recovered_and_the_outcome_kept(tmp_path, monkeypatch):
    real = records.write_parquet

    def full_for_signals(path, columns, metadata=None):
        if Path(path).name == records.SIGNALS_FILE:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, columns, metadata)

    monkeypatch.setattr(records, "write_parquet", full_for_signals)
    d = tmp_path / "r"
    res = run(RunRequest(make_profile(SHORT_PROFILE, RT_SETS), realtime=True, out_dir=d, rerun="off",
                         announce=lambda m: None))  # fmt: skip
    monkeypatch.setattr(records, "write_parquet", real)  # the disk has room again
    assert res.outcome == "ERROR" and "No space left on device" in res.reason
    assert (d / JOURNAL_FILE).is_file() and not (d / records.SIGNALS_FILE).exists()
    ticks = res.record["loop"]["ticks"]
    line = _one_line(rig("plot", d), 2)
    assert f"the record counts {ticks} ticks" in line and f"rig recover {d}" in line, line
    r = rig("recover", d)
    assert r.returncode == 0 and f"{d}: ERROR — " in r.stdout and f"{ticks} rows recovered" in r.stdout, r.stdout
    rec = json.loads((d / "record.json").read_text())
    assert rec["outcome"] == "ERROR" and rec["outcome_reason"] == res.reason  # the run's own verdict stays
    assert rec["recovered"]["journal_rows"] == ticks and records.SIGNALS_FILE in rec["artifacts"]
    assert len(read_signals(d)["tick"]) == ticks and not (d / JOURNAL_FILE).exists()
    assert rig("export", d).returncode == 0
    assert "nothing to recover" in rig("recover", d).stdout


# ---------------------------------------------------------------------------------------------------------------
# 9. a torn last row is mended before the next one is appended


def test_a_row_log_torn_by_a_kill_is_valid_jsonl_again_after_the_next_append(tmp_path):
    log = tmp_path / "rows.jsonl"
    log.write_text('{"key": "a", "outcome": "PASS"}\n{"key": "b", "outcome": "PASS"}\n{"key": "c", "outc')
    rows = RowLog(log)
    rows.add({"key": "d", "outcome": "FAIL"})
    rows.close()
    assert [json.loads(line)["key"] for line in log.read_text().splitlines()] == ["a", "b", "d"]


def test_a_complete_last_row_without_its_newline_is_kept(tmp_path):
    log = tmp_path / "rows.jsonl"
    log.write_text('{"key": "a", "outcome": "PASS"}\n{"key": "b", "outcome": "PASS"}')
    rows = RowLog(log)
    rows.add({"key": "c", "outcome": "FAIL"})
    rows.close()
    assert [json.loads(line)["key"] for line in log.read_text().splitlines()] == ["a", "b", "c"]


# ---------------------------------------------------------------------------------------------------------------
# 8. a late tick is skipped and counted, on a fake clock

PERIOD_NS = 1_000_000


class _FakeClock:
    """The loop's clock and sleep without time passing: 1 µs per reading, a sleep takes what it asks — and, for the
    first sleep that reaches a stall's start, the stall's length too (a SIGSTOP or a preemption: the sleep
    overshoots)."""

    def __init__(self, stalls: list[tuple[int, int]] = ()) -> None:
        self.t_ns = 0
        self.stalls = sorted(stalls)  # (start, length) in ns after tick 0's deadline

    def now(self) -> int:
        self.t_ns += 1000
        return self.t_ns

    def sleep(self, s: float) -> None:
        self.t_ns += int(s * 1e9)
        if self.stalls and self.t_ns - self.t0_ns >= self.stalls[0][0]:
            self.t_ns += self.stalls.pop(0)[1]


def _fake_realtime(clock: _FakeClock):
    def make(period_s: float) -> Realtime:
        pacer = Realtime(period_s)
        pacer.clock_ns, pacer.sleep_s = clock.now, clock.sleep
        start = pacer.start

        def started() -> None:
            start()
            clock.t0_ns = pacer.t0_ns

        pacer.start = started
        return pacer

    return make


class _Rig:
    """A backend for the loop alone: a piston at rest mid-stroke, every read's tick and (fake) time kept."""

    def __init__(self, clock: _FakeClock) -> None:
        self.clock, self.reads = clock, []

    def read(self, k):
        self.reads.append((k, self.clock.t_ns))
        return np.array([0.0, 3e5, 3e5])

    def write(self, u):
        pass

    def truth(self):
        return None

    def disarm(self):
        pass


class _Hold:
    def step(self, t_s, meas, ref):
        return 5.0

    def diagnostics(self):
        return np.zeros(0)


def _loop(clock: _FakeClock, n_ticks: int = 1000, max_late_s: float = 0.5):
    layout = SignalLayout(1e-3, np.zeros((n_ticks, 4)), np.zeros(n_ticks), ())
    buf = Buffers.allocate(layout)
    limits = Interlocks(0.1, 2e4, 6.9e5, 400, max_late_s)
    backend = _Rig(clock)
    res = run_loop(backend, _Hold(), layout.refs, None, n_ticks, 1e-3, _fake_realtime(clock)(1e-3), limits, buf)
    return res, buf, backend


def test_a_sleep_that_overshoots_a_period_skips_to_the_current_tick_and_counts_what_was_skipped():
    clock = _FakeClock([(int((100 * i + 50.5) * PERIOD_NS), 50 * PERIOD_NS) for i in range(1, 6)])
    res, buf, backend = _loop(clock)
    assert res.error is None, res.error
    for k, t in backend.reads:  # every tick ran within its own period, never as an earlier one late
        assert 0 <= t - (clock.t0_ns + k * PERIOD_NS) < PERIOD_NS, (k, t)
    # each 50 ms stall came in the sleep towards tick 100·i + 51: the loop woke 49.8 ms after that deadline
    assert res.missed == 5 * 49 and res.rows + res.missed == 1000
    late_us = buf.late_ns[: res.rows] / 1e3
    assert sorted(late_us)[-5:] == pytest.approx([49801] * 5, abs=5)  # lateness counts from the tick that was due
    assert np.count_nonzero(late_us > 1000) == 5


def test_the_tick_that_trips_the_lateness_limit_is_in_the_record(tmp_path, monkeypatch):
    clock = _FakeClock([(int(300.5 * PERIOD_NS), 50 * PERIOD_NS)])
    monkeypatch.setattr(session_module, "Realtime", _fake_realtime(clock))
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5", "safety.max_missed_ticks=400"])
    res = run(RunRequest(prof, realtime=True, out_dir=tmp_path / "r", rerun="off", announce=lambda m: None))
    assert res.outcome == "ERROR"
    assert res.reason == (
        "loop overrun: no tick started for 49802 µs after tick 301's deadline (limit 10000 µs); 49 ticks skipped to "
        "tick 350"
    )
    loop = res.record["loop"]
    assert loop["missed"] == 49 and loop["ticks"] == 301
    assert loop["late_max_us"] == pytest.approx(49802, abs=1)


def test_the_stall_that_trips_the_missed_ticks_budget_is_the_runs_worst_lateness(tmp_path, monkeypatch):
    """A stall that tripped the missed-ticks budget never reached late_max_us: a run recorded 167 missed ticks with
    late_max_us 1.1 µs (issue 26)."""
    clock = _FakeClock([(int(300.5 * PERIOD_NS), 50 * PERIOD_NS)])
    monkeypatch.setattr(session_module, "Realtime", _fake_realtime(clock))
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5", "safety.max_missed_ticks=10",
                                        "safety.max_late_s=0.5"])  # fmt: skip
    res = run(RunRequest(prof, realtime=True, out_dir=tmp_path / "r", rerun="off", announce=lambda m: None))
    assert res.outcome == "ERROR"
    assert res.reason == "loop overrun: 49 missed ticks exceed the budget of 10 (at tick 350)"
    assert res.record["loop"]["late_max_us"] == pytest.approx(49802, abs=2)


@pytest.mark.parametrize(
    "budget, outcome",
    [
        ([], "ERROR"),
        (["timing_budget.late_max_us=2500", "timing_budget.missed_ticks=1"], "PASS"),
        (["timing_budget.missed_ticks=1"], "ERROR"),
        (["timing_budget.late_max_us=2500"], "ERROR"),
    ],
)
def test_a_2_ms_stall_is_over_the_default_timing_budget_and_shown_where_the_run_is(tmp_path, monkeypatch, budget,
                                                                                   outcome):  # fmt: skip
    """A real-time run with a 2 ms stall PASSed under the default limits while its headline read 'late p99 1.5 µs'
    (issue 26): the stall is now its worst tick, counted, in the histogram, and over the default budget (one
    period, no missed tick) the run is ERROR — the bench's timing, not the controller — with what the criteria
    said. A budget that declares the stall makes it a PASS that still shows it."""
    clock = _FakeClock([(int(500.3 * PERIOD_NS), 2 * PERIOD_NS)])  # in the sleep towards tick 501: 2 ms late
    monkeypatch.setattr(session_module, "Realtime", _fake_realtime(clock))
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5", *budget])
    res = run(RunRequest(prof, realtime=True, out_dir=tmp_path / "r", rerun="off", announce=lambda m: None))
    loop, timing = res.record["loop"], res.record["timing"]
    assert loop["late_max_us"] == pytest.approx(1802, abs=3) and loop["missed"] == 1  # 1.8 ms after tick 501
    assert loop["late_over_50us"] == loop["late_over_200us"] == loop["late_over_period"] == 1
    assert loop["late_plus_work_max_us"] >= loop["late_max_us"]
    hist = timing["late_histogram"]
    assert sum(hist["counts"]) == loop["ticks"] and hist["counts"][hist["edges_us"].index(1000)] == 1
    assert res.outcome == outcome and timing["within_budget"] == (outcome == "PASS")
    if outcome == "ERROR":
        assert res.record["ended_by"] == "bench"
        assert res.reason.startswith("timing over budget: ")
        assert res.reason.endswith("— by its criteria alone the run would be PASS: all 1 criteria passed")
        if not budget:
            assert "worst tick started 1802 µs late (budget 1000 µs); 1 missed tick (budget 0)" in res.reason


@pytest.mark.parametrize("max_late_s", [0.5, 0.01])
def test_a_stall_over_the_last_ticks_ends_the_run_with_its_metrics_and_counts_only_the_ticks_it_had(
    tmp_path, monkeypatch, max_late_s
):
    """A stall that outlasts the run's end (the last 5 ticks never ran): the loop ran to its end, so the run is
    judged on the rows it has, as when ticks are missed mid-window — not FAIL "s1rms_mm not available" — and the
    missed ticks are the run's 5, not the 50 periods the stall lasted. The stall is held to the lateness limit as
    one mid-run is: with the default 10 ms, it trips."""
    clock = _FakeClock([(int(995.5 * PERIOD_NS), 50 * PERIOD_NS)])
    monkeypatch.setattr(session_module, "Realtime", _fake_realtime(clock))
    budget = ["timing_budget.late_max_us=60000", "timing_budget.missed_ticks=5"]  # the subject is the stall's end
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5", f"safety.max_late_s={max_late_s}",
                                        *budget])  # fmt: skip
    res = run(RunRequest(prof, realtime=True, out_dir=tmp_path / "r", rerun="off", announce=lambda m: None))
    loop = res.record["loop"]
    assert loop["ticks"] == 996 and loop["missed"] == 5 and loop["ticks_planned"] == 1001
    assert loop["late_max_us"] == pytest.approx(49801, abs=2)  # the stall, although no row came of it
    if max_late_s == 0.5:
        assert res.outcome == "PASS", res.reason
        assert res.record["metrics"]["s1rms_mm"] is not None
        said = "a stall over the run's end skipped its last 5 ticks (no tick started for 49801 µs after tick 996's"
        assert f"{said} deadline)" in [ev["message"] for ev in res.record["events"]]
    else:
        assert res.outcome == "ERROR" and res.reason == (
            "loop overrun: no tick started for 49801 µs after tick 996's deadline (limit 10000 µs); the run's last 5 "
            "ticks skipped"
        )


# ---------------------------------------------------------------------------------------------------------------
# 4. a viewer the rig starts listens on loopback only (no viewer is started here: there is no display)


def test_rig_view_starts_the_viewer_bound_to_loopback(tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "run.rrd").write_bytes(b"")
    r = rig("view", tmp_path / "r", "--print")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[1:] == ["-m", "rerun", "--bind", "127.0.0.1", str(tmp_path / "r" / "run.rrd")]


def test_rerun_spawn_starts_a_viewer_bound_to_loopback_not_rr_spawn(tmp_path, monkeypatch):
    import subprocess

    import rerun as rr

    from rig.run import telemetry

    started = []

    def rr_spawn(**kw):
        raise AssertionError("rr.spawn takes no bind address: its viewer listens on 0.0.0.0:9876")

    monkeypatch.setattr(rr, "spawn", rr_spawn)
    monkeypatch.setattr(subprocess, "Popen", lambda cmd, **kw: started.append((cmd, kw)))
    monkeypatch.setattr(telemetry, "viewer_reachable", lambda url, timeout_s=0.2: bool(started))
    monkeypatch.setattr(rr, "GrpcSink", lambda url: rr.FileSink(str(tmp_path / "grpc.rrd")))  # no viewer to reach
    notes: list[str] = []
    rec, address = telemetry.open_recording("t", tmp_path / "run.rrd", telemetry.Mode.parse("spawn"), print, notes)
    rec.disconnect()
    ((cmd, kw),) = started
    assert cmd[1:] == ["-m", "rerun", "--bind", "127.0.0.1", "--port", "9876"] and kw["start_new_session"]
    assert address == "rerun+http://127.0.0.1:9876/proxy" and not notes


# ---------------------------------------------------------------------------------------------------------------
# 5. a bad Dask or Optuna address is one line before anything is written (nothing here leaves loopback)


def _refused_port() -> int:
    with socket.socket() as s:  # bound, never listening: a connection to it is refused at once
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    "content, args, words",
    [
        ("{}", ["--scheduler-file", "{f}"], "not a Dask scheduler file (no address"),
        ("{not json", ["--scheduler-file", "{f}"], "not a Dask scheduler file (JSONDecodeError"),
        (None, ["--scheduler", "not a url"], "expected a Dask scheduler address such as tcp://HOST:8786"),
        (None, ["--scheduler", "tcp://127.0.0.1:{port}"], "no Dask scheduler answers at tcp://127.0.0.1:"),
    ],
    ids=["empty-file", "bad-json", "not-a-url", "refused"],
)
def test_a_bad_scheduler_is_one_line_and_leaves_no_directory(tmp_path, content, args, words):
    f = tmp_path / "sched.json"
    if content is not None:
        f.write_text(content)
    args = [x.format(f=f, port=_refused_port()) for x in args]
    r = rig("campaign", REPO / "smoke.yaml", *args, "--out", tmp_path / "out", "--quiet", timeout=120)
    assert words in _one_line(r, 2)
    assert not (tmp_path / "out").exists()
    r = rig("campaign", REPO / "smoke.yaml", *args, "--out", tmp_path / "out", "--quiet", timeout=120)
    assert "holds a campaign already" not in r.stderr and words in _one_line(r, 2)  # the same answer again


TUNE = """
schema_version: 1
name: t
profiles: [{profile}]
controllers: [arc]
seeds: [1]
overrides: [duration_s=1, metrics.window_s=0.5]
space:
  controller.params.{{controller}}.k1_per_s: {{low: 5, high: 100, log: true}}
trials: 2
"""


@pytest.mark.parametrize("url", ["nosuchdb://x", "sqlite:///{text}", "sqlite:///{dir}"], ids=["driver", "text", "dir"])
def test_a_bad_optuna_storage_is_one_line_and_leaves_no_directory(tmp_path, url):
    (tmp_path / "t.yaml").write_text(TUNE.format(profile=REPO / "profiles" / "paper" / "sine_025hz.yaml"))
    (tmp_path / "not-a-db").write_text("a text file")
    url = url.format(text=tmp_path / "not-a-db", dir=tmp_path)
    r = rig("tune", tmp_path / "t.yaml", "--storage", url, "--out", tmp_path / "out", "--quiet", "--workers", "1")
    assert f"--storage {url}: cannot open it as an Optuna database" in _one_line(r, 2)
    assert not (tmp_path / "out").exists() and (tmp_path / "not-a-db").read_text() == "a text file"


def test_what_a_command_wrote_before_bad_input_is_removed_and_nothing_else(tmp_path):
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "mine.txt").write_text("x")
    for d, resume in ((tmp_path / "new", False), (tmp_path / "kept", False), (tmp_path / "resumed", True)):
        d.mkdir(exist_ok=True)
        if resume:
            (d / "rows.jsonl").write_text("")
        with pytest.raises(InputError), removed_on_bad_input(d if d.name != "new" else d / "sub", resume):
            (d / "sub").mkdir()
            (d / "sub" / "campaign.json").write_text("{}")
            raise InputError("the scheduler has no worker")
    assert not (tmp_path / "new" / "sub").exists()
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["mine.txt"]
    assert (tmp_path / "resumed" / "rows.jsonl").exists()


# ---------------------------------------------------------------------------------------------------------------
# 11. minor: what the one-line messages say


def test_identify_on_a_run_without_ticks_says_so_not_a_negative_duration(tmp_path):
    step = _case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})  # trips at tick 0
    assert rig("run", step, "--rerun", "off", "--out", tmp_path / "r").returncode == 3
    r = rig("identify", tmp_path / "r", "--out", tmp_path / "id", "--no-figures")
    line = _one_line(r, 2)
    assert "no ticks: the run ended before its first tick" in line and "-0.001" not in line, line


def test_a_station_files_unknown_backend_is_reported_with_the_files_name(tmp_path):
    st = tmp_path / "bench.yaml"
    st.write_text("backend: {name: nosuch, channel: x}\n")
    for args in (["validate", st], ["run", "paper/sine_025hz", "--station", st, "--out", tmp_path / "r"]):
        line = _one_line(rig(*args), 2)
        assert f"{st}: backend.name: unknown backend 'nosuch'" in line, line
    assert not (tmp_path / "r").exists()


def test_the_best_trial_is_named_by_its_number_and_the_count_of_complete_trials_apart():
    from rig.batch.tune.report import best_trial_text

    text = best_trial_text({"best": {"trial": 10}, "trials": 12, "trials_complete": 7})  # it said "trial 10 of 7"
    assert text == "trial #10 (numbered from 0; 7 of 12 trials complete)"


def test_recover_says_why_a_finished_run_has_nothing_to_recover(tmp_path):
    d, f = tmp_path / "r", tmp_path / "short.yaml"
    f.write_text(SHORT_PROFILE)
    assert rig("run", f, "--rerun", "off", "--out", d).returncode == 0
    assert "nothing to recover: the run finished (PASS) and its signals.parquet is there" in rig("recover", d).stdout
    (d / records.SIGNALS_FILE).unlink()
    (d / JOURNAL_FILE).write_bytes(b"")  # the disk filled before the journal's first write
    out = rig("recover", d).stdout
    assert "nothing to recover: the run finished (PASS); its journal holds no row" in out, out


def test_rerun_sdk_sink_messages_are_errors_only_unless_the_user_sets_rust_log():
    code = "import os, rig.run.telemetry; print(os.environ['RUST_LOG'])"
    env = {k: v for k, v in __import__("os").environ.items() if k != "RUST_LOG"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.strip() == "warn,re_sdk::log_sink=error"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**env, "RUST_LOG": "debug"}).stdout  # fmt: skip
    assert out.strip() == "debug"


def test_kill_9_of_a_campaign_leaves_no_leaked_semaphore_warning(tmp_path):
    import signal

    out = tmp_path / "c"
    p = subprocess.Popen([sys.executable, "-m", "rig", "campaign", REPO / "smoke.yaml", "--workers", "2", "--out", out],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    end = time.monotonic() + 240
    rows = out / "rows.jsonl"
    while time.monotonic() < end and p.poll() is None:  # a row: the cluster is up, its workers hold their semaphores
        if rows.exists() and rows.stat().st_size:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    _, err = p.communicate(timeout=120)  # returns once every child holding stderr (workers, tracker) is gone
    assert p.returncode == -9
    # the tracker still unlinks them (seen by hand: /dev/shm empty after; other processes share it, so no assert)
    assert "leaked semaphore" not in err and "Traceback" not in err, err


# ---------------------------------------------------------------------------------------------------------------
# 6. a signal while a campaign's workers load is an interrupt, not "the workers cannot run the rig"


def test_an_interrupt_while_the_workers_load_is_an_interrupt_not_a_worker_error():
    from rig.batch.campaign.cluster import prepare_workers
    from rig.core.errors import Aborted, RigError

    class Client:
        def __init__(self, exc):
            self.exc = exc

        def register_plugin(self, *a, **k):
            raise self.exc

    with pytest.raises(Aborted):
        prepare_workers(Client(Aborted("stopped by signal SIGTERM")), ["arc"], ["sim"], local=True)
    with pytest.raises(RigError, match="the Dask workers cannot run the rig: ImportError"):
        prepare_workers(Client(ImportError("no module named rig")), ["arc"], ["sim"], local=True)


def test_sigterm_to_a_campaign_at_random_moments_is_143_with_a_summary_and_no_traceback(tmp_path):
    import random
    import signal

    rng = random.Random(6)
    for i in range(3):
        out = tmp_path / f"c{i}"
        cmd = [sys.executable, "-m", "rig", "campaign", REPO / "smoke.yaml", "--workers", "2", "--out", out]
        p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 120
        while not (out / "campaign.json").exists() and p.poll() is None and time.monotonic() < end:
            time.sleep(0.02)
        # the moment is the test's input (a seeded random one: the cluster starting, the workers loading, the first
        # runs), not a wait for something to happen
        time.sleep(rng.uniform(0.0, 2.5))
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=180)
        if p.returncode == 0:  # it finished first: nothing to check of the interrupt
            continue
        assert p.returncode == 143, err
        assert (out / "summary.json").is_file() and json.loads((out / "summary.json").read_text())["interrupted"]
        assert not any(w in err for w in ("Traceback", "internal error", "cannot run the rig")), err


# ---------------------------------------------------------------------------------------------------------------
# items 1-9 as a user meets them: scripts/adversarial.py, bounded and seeded (make test-slow)


@pytest.mark.slow
def test_the_adversarial_checks_hold():
    args = ["--seed", "19", "--profiles", "40", "--sets", "20", "--cli", "20", "--kills", "3", "--trials", "2"]
    r = subprocess.run(
        [sys.executable, REPO / "scripts" / "adversarial.py", *args, "--only", "fuzz,kill,suite,listen,faults"],
        cwd=REPO, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]


@pytest.mark.slow
def test_the_round_three_checks_hold():
    # issue 28's list (scripts/adversarial_round3.py) on its own, one signal trial of each kind: some 1-3 minutes,
    # kept apart from the bounded set above so that it does not crowd that one's 600 s timeout
    args = ["--seed", "28", "--trials", "1", "--only", "round3"]
    r = subprocess.run([sys.executable, REPO / "scripts" / "adversarial.py", *args], cwd=REPO, capture_output=True,
                       text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]


ORPHAN = """
import os, sys
import numpy as np
from rig.run.buffers import Buffers
from rig.run.layout import SignalLayout
from rig.run.readout import Readout
if __name__ == "__main__":
    layout = SignalLayout(period_s=1e-3, refs=np.zeros((100, 4)), dist_x_m=np.zeros(100), diagnostic_names=(),
                          truth_names=(), load=None)
    buf = Buffers.allocate(layout, shared=True)
    r = Readout.start(buf, layout, path=os.devnull, tty=False, wait=True, timeout_s=240)
    open(sys.argv[1], "w").write(str(r.proc.pid))
    os._exit(9)  # as kill -9 of the rig: nothing of its own is cleaned up
"""


def test_the_readout_process_ends_when_the_rig_dies(tmp_path):
    script = tmp_path / "rig_dies.py"
    script.write_text(ORPHAN)
    # no pipes: an orphan holding them would keep the test waiting instead of failing it
    subprocess.run([sys.executable, script, tmp_path / "pid"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   timeout=300)  # fmt: skip
    pid = int((tmp_path / "pid").read_text())
    end = time.monotonic() + 60
    while Path(f"/proc/{pid}").exists() and time.monotonic() < end:  # the kernel's SIGTERM (PR_SET_PDEATHSIG)
        time.sleep(0.05)
    alive = Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text()
    if alive:
        import os
        import signal

        os.kill(pid, signal.SIGKILL)
    # it hung for ever: its SIGTERM handler set an Event that waited for the handler's own thread to wake
    assert not alive, "the readout process outlived the rig"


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


def test_recover_on_a_real_full_filesystem(tmp_path, capsys):
    """The same on a tmpfs filled up to its last block (root only: it mounts one)."""
    import os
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
