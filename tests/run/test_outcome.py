"""The outcome of a run (rig/run/outcome.py): the one mapping from how the loop ended to PASS / FAIL / ERROR /
ABORTED and whose verdict it is, each criterion judged and a FAIL said in words, the loop's timing figures and a
real-time run's budget, tail counts and lateness histogram, and the metrics of given signals."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile

from rig.core.errors import Aborted, BackendIOError, InputError, InterlockTrip, SafetyTrip
from rig.profile.models import Limits, TimingBudget
from rig.record.schema import EndedBy, Measurement, Outcome, Verdict
from rig.run import outcome
from rig.run.loop import LoopResult
from rig.run.plan import RunRequest, plan_run

# -- how the loop ended --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("err", "expected"),
    [
        (None, (None, "loop finished; safe command written", "safe-stop", EndedBy.CRITERIA)),
        (KeyboardInterrupt(), (Outcome.ABORTED, "interrupted (Ctrl-C)", "fault", EndedBy.SIGINT)),
        (
            Aborted("stopped by SIGTERM", signal="SIGTERM"),
            (Outcome.ABORTED, "stopped by SIGTERM", "fault", EndedBy.SIGTERM),
        ),
        (Aborted(signal="SIGINT"), (Outcome.ABORTED, "stopped by signal SIGINT", "fault", EndedBy.SIGINT)),
        # the controller drove the rig into an interlock: the unit under test's verdict
        (InterlockTrip("interlock: x beyond"), (Outcome.FAIL, "interlock: x beyond", "fault", EndedBy.INTERLOCK)),
        # any other trip, a backend, bad input met late: the bench's
        (SafetyTrip("before the first command"), (Outcome.ERROR, "before the first command", "fault", EndedBy.BENCH)),
        (BackendIOError("can: no SENSOR"), (Outcome.ERROR, "can: no SENSOR", "fault", EndedBy.BENCH)),
        (InputError("bad"), (Outcome.ERROR, "bad", "fault", EndedBy.BENCH)),
        # anything else is a bug somewhere, named by its type
        (
            ZeroDivisionError("division by zero"),
            (Outcome.ERROR, "ZeroDivisionError: division by zero", "fault", EndedBy.RIG),
        ),
    ],
)
def test_classify_maps_how_the_loop_ended_to_the_outcome_and_whose_verdict_it_is(err, expected):
    assert outcome.classify(err) == expected


def test_a_keyboard_interrupt_with_words_keeps_them():
    assert outcome.classify(KeyboardInterrupt("stopped at the arming prompt"))[1] == "stopped at the arming prompt"


# -- criteria ----------------------------------------------------------------------------------------------------------


CRITERIA = {"s1rms_mm": Limits(max=2.0), "s1m_mm": Limits(min=0.5, max=5.0), "convergence_s": Limits(max=3.0)}


def test_each_criterion_is_a_measurement_of_its_value_and_limits():
    meas = outcome.evaluate_criteria(CRITERIA, {"s1rms_mm": 1.5, "s1m_mm": 0.25, "convergence_s": None})
    assert [(m.name, m.value, m.min, m.max, m.outcome) for m in meas] == [
        ("s1rms_mm", 1.5, None, 2.0, Verdict.PASS),
        ("s1m_mm", 0.25, 0.5, 5.0, Verdict.FAIL),
        ("convergence_s", None, None, 3.0, Verdict.UNSET),  # no value: neither passed nor failed
    ]
    # on a limit is within it
    assert outcome.evaluate_criteria({"s1rms_mm": Limits(max=2.0)}, {"s1rms_mm": 2.0})[0].outcome == Verdict.PASS


def test_the_outcome_of_the_criteria_says_what_failed():
    meas = outcome.evaluate_criteria(CRITERIA, {"s1rms_mm": 2.34567, "s1m_mm": 0.25})
    assert outcome.criteria_outcome(meas) == (
        Outcome.FAIL,
        "s1rms_mm = 2.346, expected <= 2.0; s1m_mm = 0.25, expected >= 0.5 and <= 5.0; convergence_s not available",
    )
    gate = Measurement.model_construct(name="replay", value=3, outcome=Verdict.FAIL, detail="3 commands differ")
    assert outcome.criteria_outcome([gate]) == (Outcome.FAIL, "3 commands differ")  # a backend's own words


def test_a_run_whose_criteria_all_passed_or_that_has_none_passes():
    meas = outcome.evaluate_criteria(CRITERIA, {"s1rms_mm": 1.0, "s1m_mm": 1.0, "convergence_s": 0.5})
    assert outcome.criteria_outcome(meas) == (Outcome.PASS, "all 3 criteria passed")
    assert outcome.criteria_outcome([]) == (Outcome.PASS, "run completed; the profile sets no criteria")


# -- a real-time run's timing ----------------------------------------------------------------------------------------


def _plan(late_max_us=None, missed_ticks=0):
    return SimpleNamespace(
        spec=SimpleNamespace(timing_budget=TimingBudget(late_max_us=late_max_us, missed_ticks=missed_ticks)),
        period_s=1e-3,
    )


def test_the_worst_start_counts_the_wait_that_ended_with_no_row():
    late_ns = np.array([1_000.0, 5_000.0, 2_000.0])
    assert outcome._late_max_us(late_ns, LoopResult()) == 5.0
    assert outcome._late_max_us(late_ns, LoopResult(late_without_row_ns=12_000_000)) == 12_000.0  # the trip's
    assert outcome._late_max_us(np.array([]), None) is None


def test_the_tail_counts_ticks_later_than_50_and_200_us_and_a_period_and_when_each_commands_row_was_done():
    late_ns = np.array([10e3, 60e3, 250e3, 1.5e6, 40e3])
    work_ns = np.array([20e3, 20e3, 20e3, 20e3, 20e3])
    tail = outcome._tail_counts(late_ns, work_ns, LoopResult(late_without_row_ns=3_000_000), 1e-3)
    assert (tail["late_over_50us"], tail["late_over_200us"], tail["late_over_period"]) == (4, 3, 2)
    assert tail["late_plus_work_max_us"] == 1520.0
    assert tail["late_plus_work_p999_us"] == pytest.approx(float(np.percentile(late_ns + work_ns, 99.9)) / 1e3)


def test_the_budget_defaults_to_one_period_and_says_each_excess():
    loop = {"late_max_us": 1500.0, "missed": 3}
    t = outcome.timing_section(np.array([1e3, 1.5e6]), LoopResult(), loop, _plan())
    assert t["budget"] == {"late_max_us": 1000.0, "missed_ticks": 0}
    assert t["within_budget"] is False
    assert t["over_budget"] == ["worst tick started 1500 µs late (budget 1000 µs)", "3 missed ticks (budget 0)"]
    t = outcome.timing_section(
        np.array([1e3]), LoopResult(), {"late_max_us": 1500.0, "missed": 1}, _plan(late_max_us=2000.0, missed_ticks=1)
    )
    assert t["within_budget"] is True and t["over_budget"] == []


def test_the_lateness_histogram_counts_every_start_in_its_bin_the_last_one_open():
    late_ns = np.array([0.5e3, 1.5e3, 1.5e3, 150e3, 2e9])  # 0.5 µs, 1.5 µs twice, 150 µs, 2000 s
    t = outcome.timing_section(
        late_ns, LoopResult(late_without_row_ns=7_000_000), {"late_max_us": 1.0, "missed": 0}, _plan()
    )
    h = t["late_histogram"]
    assert h["edges_us"] == list(outcome.LATE_HISTOGRAM_EDGES_US) and len(h["counts"]) == len(h["edges_us"])
    expected = [0] * len(h["counts"])
    for bin_ in (0, 1, 1, 7, 12, len(expected) - 1):  # [0,1) [1,2) [1,2) [100,200) [5000,10000) (rowless) [100000,∞)
        expected[bin_] += 1
    assert h["counts"] == expected


def test_a_run_over_its_timing_budget_is_an_error_of_the_bench_keeping_what_its_criteria_said():
    over = {"within_budget": False, "over_budget": ["3 missed ticks (budget 0)"]}
    assert outcome.timing_outcome(Outcome.PASS, "all 1 criteria passed", over) == (
        Outcome.ERROR,
        "timing over budget: 3 missed ticks (budget 0) — by its criteria alone the run would be PASS: "
        "all 1 criteria passed",
    )
    assert outcome.timing_outcome(Outcome.FAIL, "s1rms", over)[0] == Outcome.ERROR
    # an ERROR or an ABORTED run keeps its own reason; a lockstep run has no budget
    assert outcome.timing_outcome(Outcome.ABORTED, "Ctrl-C", over) == (Outcome.ABORTED, "Ctrl-C")
    assert outcome.timing_outcome(Outcome.PASS, "ok", {}) == (Outcome.PASS, "ok")


# -- the metrics of given signals ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    """A 1 s lockstep run's plan (judged on its last 0.5 s); nothing is opened or written."""
    out = tmp_path_factory.mktemp("plan") / "never"
    return plan_run(RunRequest(make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"]), out_dir=out))


def _signals(n: int, period_s: float = 1e-3):
    t = np.arange(n) * period_s
    cols = {"t_s": t, "s1_mm": np.full(n, 2.0), "u_v": 5.0 + 0.3 * (-1.0) ** np.arange(n)}
    timing = {"late_us": np.linspace(0.0, 10.0, n), "work_us": np.full(n, 8.0)}
    return cols, timing


def test_metrics_of_a_run_that_reached_its_end(plan):
    n = plan.n_ticks
    cols, timing = _signals(n)
    m = outcome.compute_metrics(cols, timing, plan, LoopResult(rows=n, missed=0), n, wall_s=0.5)
    tr, loop = m["tracking"], m["loop"]
    assert tr["s1rms_mm"] == pytest.approx(2.0) and tr["s1m_mm"] == pytest.approx(2.0)
    assert tr["s1r_pct"] == pytest.approx(2.0 / 50.0 * 100)  # against the 50 mm amplitude
    assert tr["du_rms_v"] == pytest.approx(0.3)  # the command about the centre, over the window
    assert tr["convergence_window_s"] == 1.0  # the reference's 2 s period, cut to the run's length
    assert (loop["ticks"], loop["ticks_planned"], loop["period_s"], loop["missed"]) == (n, n, 1e-3, 0)
    assert loop["rate_hz"] == pytest.approx(n / 0.5) and loop["speed_factor"] == pytest.approx(n * 1e-3 / 0.5)
    assert loop["late_max_us"] == pytest.approx(10.0) and loop["work_p50_us"] == pytest.approx(8.0)
    assert loop["work_max_us"] == pytest.approx(8.0) and loop["late_p50_us"] == pytest.approx(5.0)
    assert "late_over_50us" not in loop and "timing" not in m  # a lockstep run: no tail, no budget
    values = m["all"]
    assert values["missed_ticks"] == 0 and values["s1rms_mm"] == tr["s1rms_mm"]
    assert {"late_p99_us", "work_p99_us"} <= set(values)


def test_a_run_that_stopped_before_its_window_ended_has_no_tracking_figures(plan):
    cols, timing = _signals(300)  # 0.3 s of 1 s: the window (0.5, 1] has nothing
    m = outcome.compute_metrics(cols, timing, plan, LoopResult(rows=300, error=InterlockTrip("x")), 300, wall_s=0.1)
    assert m["tracking"]["s1rms_mm"] is None and m["tracking"]["du_rms_v"] is None
    assert m["loop"]["ticks"] == 300 and m["loop"]["ticks_planned"] == plan.n_ticks


def test_the_true_position_is_judged_beside_the_measured_one_and_a_real_time_run_gets_its_timing(plan):
    n = plan.n_ticks
    cols, timing = _signals(n)
    cols["true_s1_mm"] = np.full(n, 1.0)
    rt = replace(plan, realtime=True)
    m = outcome.compute_metrics(cols, timing, rt, LoopResult(rows=n, missed=2), n, wall_s=1.0)
    assert m["tracking"]["true_s1rms_mm"] == pytest.approx(1.0) and m["tracking"]["s1rms_mm"] == pytest.approx(2.0)
    assert m["loop"]["late_over_50us"] == 0 and m["loop"]["missed"] == 2
    assert m["timing"]["within_budget"] is False  # two missed ticks, the strict default budget none
    assert m["timing"]["over_budget"] == ["2 missed ticks (budget 0)"]
