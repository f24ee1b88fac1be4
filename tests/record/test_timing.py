"""The timing verdict's text (rig/record/timing.py): a real-time run's headline, which leads with the worst tick and
the tail counts, and the budget's verdict in words — from known loop figures and from the ``timing`` section (with
its lateness histogram) that the run's outcome computes."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from rig.profile.models import TimingBudget
from rig.record import timing
from rig.run.outcome import LATE_HISTOGRAM_EDGES_US, timing_section

LOOP = {"late_max_us": 1234.4, "late_over_50us": 7, "late_over_200us": 2, "late_over_period": 1, "late_p99_us": 1.26}


def test_the_headline_leads_with_the_worst_tick_and_the_tail_counts_and_ends_with_the_p99():
    assert timing.timing_tail(LOOP) == (
        "worst tick 1234 µs late, ticks later than 50 µs / 200 µs / a period: 7 / 2 / 1, late p99 1.3 µs"
    )


def test_a_record_without_tail_counts_has_a_headline_of_the_worst_tick_and_the_p99():
    # records written before the tail counts existed carry only the worst tick and the percentiles
    assert timing.timing_tail({"late_max_us": 12.6, "late_p99_us": 0.94}) == "worst tick 13 µs late, late p99 0.9 µs"
    assert timing.timing_tail({**LOOP, "late_over_period": None}) == "worst tick 1234 µs late, late p99 1.3 µs"


def test_within_budget_names_the_budget():
    verdict = {"budget": {"late_max_us": 1000.0, "missed_ticks": 0}, "within_budget": True, "over_budget": []}
    assert timing.timing_verdict_text(verdict) == "within budget (no tick later than 1000 µs, at most 0 missed)"


def test_over_budget_lists_every_excess():
    verdict = {"within_budget": False, "over_budget": ["worst tick started 1234 µs late (budget 1000 µs)",
                                                       "3 missed ticks (budget 0)"]}  # fmt: skip
    assert timing.timing_verdict_text(verdict) == (
        "OVER BUDGET: worst tick started 1234 µs late (budget 1000 µs); 3 missed ticks (budget 0)"
    )
    # a damaged section (no list of excesses) still reads as over budget, never as within it
    assert timing.timing_verdict_text({}) == "OVER BUDGET: "


def _plan(late_max_us=None, missed_ticks=0):
    budget = TimingBudget(late_max_us=late_max_us, missed_ticks=missed_ticks)
    return SimpleNamespace(spec=SimpleNamespace(timing_budget=budget), period_s=1e-3)


def test_the_runs_timing_section_bins_every_start_and_reads_as_its_verdict():
    late_us = np.array([0.5, 0.5, 1.5, 3.0, 150.0, 1500.0, 200_000.0])  # the last beyond the last edge: open bin
    loop = {"late_max_us": 200_000.0, "missed": 0}
    section = timing_section(late_us * 1e3, None, loop, _plan())
    hist = section["late_histogram"]
    assert hist["edges_us"] == list(LATE_HISTOGRAM_EDGES_US) and len(hist["counts"]) == len(LATE_HISTOGRAM_EDGES_US)
    expected = [0] * len(LATE_HISTOGRAM_EDGES_US)
    for us, n in ((0, 2), (1, 1), (2, 1), (100, 1), (1000, 1), (100_000, 1)):
        expected[LATE_HISTOGRAM_EDGES_US.index(us)] = n
    assert hist["counts"] == expected and sum(hist["counts"]) == len(late_us)
    # the default budget is one period (1000 µs) and no missed tick
    assert timing.timing_verdict_text(section) == "OVER BUDGET: worst tick started 200000 µs late (budget 1000 µs)"


def test_a_section_within_its_budget_reads_as_within_it_and_missed_ticks_count_against_it():
    late_ns = np.array([1e3, 2e3, 40e3])
    ok = timing_section(late_ns, None, {"late_max_us": 40.0, "missed": 2}, _plan(late_max_us=50.0, missed_ticks=2))
    assert timing.timing_verdict_text(ok) == "within budget (no tick later than 50 µs, at most 2 missed)"
    over = timing_section(late_ns, None, {"late_max_us": 40.0, "missed": 3}, _plan(late_max_us=50.0, missed_ticks=2))
    assert timing.timing_verdict_text(over) == "OVER BUDGET: 3 missed ticks (budget 2)"
