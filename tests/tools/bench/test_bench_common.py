"""What the benchmarks share (rig/tools/bench/common.py): the bench profile, the real-time benches' timing budget,
and their progress lines."""

from __future__ import annotations

from rig.profile.catalog import shipped_name
from rig.profile.load import load_profile
from rig.tools.bench.common import BENCH_PROFILE, BENCH_RT_SETS, say


def test_the_bench_profile_is_the_shipped_40_s_sinusoid():
    # every loop figure is simulated seconds over wall seconds of this one profile: a change of it changes them all
    assert shipped_name(BENCH_PROFILE) == "paper/sine_025hz"
    spec = load_profile(BENCH_PROFILE).spec
    assert spec.duration_s == 40.0 and spec.period_s == 1e-3


def test_the_real_time_benches_measure_the_tail_within_the_safety_limits_budget():
    budget = load_profile(BENCH_PROFILE, BENCH_RT_SETS).spec.timing_budget
    # the safety limits' 10 ms and 100 missed ticks: a stall of a loaded machine costs a figure, not the run
    assert (budget.late_max_us, budget.missed_ticks) == (10_000.0, 100)
    assert load_profile(BENCH_PROFILE).spec.timing_budget != budget  # the soak keeps the strict default


def test_say_writes_one_flushed_line_on_stderr_unless_quiet(capsys):
    say("bench: repeat 1/3", quiet=False)
    say("bench: never shown", quiet=True)
    out, err = capsys.readouterr()
    assert out == "" and err == "bench: repeat 1/3\n"
