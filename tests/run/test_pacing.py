"""The real-time pacing of the loop (rig/run/pacing.py, rig/run/loop.py) on a fake clock: late ticks skipped and
counted, the timing budget and the safety limits that trip on them."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile

from rig.run import session as session_module
from rig.run.buffers import Buffers
from rig.run.layout import SignalLayout
from rig.run.loop import Interlocks, run_loop
from rig.run.pacing import Realtime
from rig.run.plan import RunRequest
from rig.run.supervisor import run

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


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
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


@pytest.mark.system(serial=True)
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
