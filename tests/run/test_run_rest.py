"""The declared start and its guarded ticks (rig/run/rest.py): the pace of a tick, the interlocks on every reading,
the settle window and its verdict in words, the homing move's plan and its arrival, and how a failure of the start
is said. Backends here are scripted readings, or the sim's plant where the controller must really move it; the
clock is replaced where a deadline is the subject."""

from __future__ import annotations

import re
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from rig.core.errors import BackendIOError, BenchError, SafetyTrip
from rig.drivers.base import RunSetup
from rig.drivers.sim import SimBackend
from rig.plant.params import PlantParams
from rig.profile.models import SafetySection
from rig.profile.stations import StartSpec
from rig.run import rest
from rig.run.rest import (
    HOME_A_MAX_MPS2,
    HOME_DWELL_S,
    HOME_J_MAX_MPS3,
    Pace,
    SettleWindow,
    Ticks,
    declared_start,
    guard,
    guarded_move,
    interlocks_of,
    move_plan,
    settle,
    start_failed,
    start_setup,
)

LIMITS = interlocks_of(SafetySection())
AT_REST = (0.0, 3.0e5, 3.5e5)


class Scripted:
    """A backend whose reading at tick k is ``reading(k)``; what was written, and how often it was held."""

    def __init__(self, reading=lambda k: AT_REST):
        self.reading = reading
        self.writes: list[float] = []
        self.holds = 0

    def read(self, k):
        return np.array(self.reading(k), dtype=float)

    def write(self, u_v):
        self.writes.append(u_v)

    def hold(self):
        self.holds += 1


def _ticks(backend, hold=None) -> Ticks:
    return Ticks(backend, LIMITS, Pace(1e-3, realtime=False), hold=hold)


def _sim(n_ticks: int = 20_000, x0_m: float = 0.0) -> SimBackend:
    b = SimBackend.create(
        RunSetup(plant=PlantParams(), period_s=1e-3, n_ticks=n_ticks, seed=3, x0_m=x0_m, dist_x_m=np.zeros(n_ticks))
    )
    b.open()
    b.arm()
    return b


# -- the pace of a tick ------------------------------------------------------------------------------------------


def test_pace_sleeps_to_each_ticks_absolute_deadline_and_never_catches_up(monkeypatch):
    clock = SimpleNamespace(now=10.0)
    slept = []
    monkeypatch.setattr(rest, "time", SimpleNamespace(perf_counter=lambda: clock.now, sleep=slept.append))
    pace = Pace(0.001, realtime=True)
    clock.now = 10.0004
    pace.wait(1)  # 0.6 ms before tick 1's deadline
    clock.now = 10.0100
    pace.wait(5)  # tick 5's deadline (10.005) is gone: no sleep, no burst
    pace.wait(10)  # 10.010: now exactly
    assert slept == [pytest.approx(0.0006)]


def test_a_lockstep_pace_never_sleeps(monkeypatch):
    monkeypatch.setattr(rest, "time", SimpleNamespace(perf_counter=lambda: 0.0, sleep=lambda s: pytest.fail("slept")))
    pace = Pace(0.001, realtime=False)
    pace.wait(1000)
    assert (pace.period_s, pace.realtime) == (0.001, False)


# -- the interlocks ------------------------------------------------------------------------------------------------


def test_a_reading_within_the_interlocks_passes():
    guard(np.array([0.1, 2.0e4, 6.9e5]), LIMITS, 0.5)  # on every limit: still within


@pytest.mark.parametrize(
    ("meas", "words"),
    [
        ((0.15, 3e5, 3e5), "interlock: measured position 150.00 mm beyond the soft stroke limit ±101.0 mm"),
        ((0.0, 1e4, 3e5), "interlock: chamber pressure pa = 10.0 kPa, pb = 300.0 kPa outside [20, 690] kPa"),
    ],
)
def test_a_reading_beyond_the_interlocks_is_a_safety_trip_in_the_loops_words(meas, words):
    with pytest.raises(SafetyTrip, match=re.escape(words)):
        guard(np.array(meas), LIMITS, 0.25)


def test_a_declared_start_that_meets_an_interlock_is_a_safety_trip():
    beyond = Scripted(lambda k: (-0.2, 3e5, 3e5))  # the piston 200 mm out: beyond the ±101 mm interlock
    with pytest.raises(SafetyTrip):
        declared_start(beyond, StartSpec(), LIMITS, 1e-3, False, 0.0, "station far (virtual/x)")


# -- guarded ticks -------------------------------------------------------------------------------------------------


def test_a_tick_reads_then_writes_the_command_clamped_to_the_valves_range():
    b = Scripted(lambda k: (k * 1e-3, 3e5, 3e5))
    ticks = _ticks(b)
    assert ticks.step(12.0)[0] == 0.0 and ticks.step(-1.0)[0] == 0.001 and ticks.step()[0] == 0.002
    assert b.writes == [10.0, 0.0, 5.0] and ticks.k == 3  # the default command: the safe centre


def test_a_tick_without_a_command_holds_the_valve_and_writes_nothing():
    b = Scripted()
    ticks = _ticks(b, hold=b.hold)
    ticks.step(None)
    ticks.step(None)
    assert b.writes == [] and b.holds == 2


# -- settling --------------------------------------------------------------------------------------------------------


def test_the_settle_window_is_whole_slices_of_the_hold_and_infinitely_spread_until_full():
    spec = StartSpec(hold_s=0.055, timeout_s=1.0)
    w = SettleWindow(spec, 1e-3)
    assert w.n == 50  # 55 ticks rounded down to whole slices of ten
    assert SettleWindow(StartSpec(hold_s=0.001, timeout_s=1.0), 1e-3).n == 10  # never less than one per slice
    for k in range(49):
        w.add(np.array([k * 1e-6, 3e5, 3e5]))
    assert not w.full and np.all(np.isinf(w.spread())) and not w.settled()
    assert w.mean()[0] == pytest.approx(24e-6)  # the mean of what it holds so far
    w.add(np.array([49e-6, 3e5, 3e5]))
    assert w.full and w.spread()[0] == pytest.approx(45e-6)  # slice means 4.5 µm ... 49.5 µm
    assert w.settled()  # within the default 0.2 mm and 2 kPa


def test_noise_averages_out_of_the_window_but_a_drift_does_not():
    spec = StartSpec(hold_s=0.1, timeout_s=1.0)
    noisy, drifting = SettleWindow(spec, 1e-3), SettleWindow(spec, 1e-3)
    for k in range(300):  # the window keeps the last 100 readings
        noisy.add(np.array([(-1) ** k * 5e-4, 3e5 + (-1) ** k * 5e3, 3e5]))  # ±0.5 mm, ±5 kPa, every other tick
        drifting.add(np.array([k * 3e-6, 3e5, 3e5]))  # 3 µm a tick
    assert noisy.settled() and noisy.mean() == pytest.approx([0.0, 3e5, 3e5])
    # the first slice's mean against the last's: 90 ticks of drift, 0.27 mm, beyond the 0.2 mm tolerance
    assert drifting.spread()[0] == pytest.approx(90 * 3e-6) and not drifting.settled()


def test_settle_returns_once_the_window_agrees_with_the_figures_of_the_rest():
    b = Scripted(lambda k: (0.01 + (-1) ** k * 1e-4, 3.0e5, 3.5e5))
    ticks = _ticks(b)
    ticks.step()  # the start phase had ticked before: the figures count from here
    fig = settle(ticks, StartSpec(hold_s=0.1, timeout_s=2.0), 5.0, "bench")
    assert fig["settled"] is True and fig["ticks"] == 100 and fig["plant_s"] == pytest.approx(0.1)
    assert fig["position_m"] == pytest.approx(0.01) and (fig["pa_pa"], fig["pb_pa"]) == (3.0e5, 3.5e5)
    assert fig["spread_position_m"] == pytest.approx(0.0, abs=1e-12)
    assert b.writes == [5.0] * 101  # the safe command on every tick


def test_settle_without_a_command_holds_the_valve_disabled():
    b = Scripted()
    settle(_ticks(b, hold=b.hold), StartSpec(hold_s=0.05, timeout_s=1.0), None, "bench")
    assert b.writes == [] and b.holds == 50


def test_a_bench_that_does_not_come_to_rest_is_a_bench_error_saying_what_moved():
    b = Scripted(lambda k: (k * 1e-5, 3.0e5 + k * 50.0, 3.5e5))  # 10 µm and 50 Pa a tick
    with pytest.raises(BenchError) as e:
        settle(_ticks(b), StartSpec(hold_s=0.1, timeout_s=0.5), 5.0, "station st (virtual/x)")
    assert str(e.value) == (
        "station st (virtual/x): not at rest after 0.5 s with the valve centred: the position moved 0.900 mm "
        "(tolerance 0.2 mm); pa changed 4.50 kPa (tolerance 2 kPa) within the last 0.1 s (the station's start: "
        "tolerances)"
    )
    assert len(b.writes) == 500  # the whole timeout, not a tick more


# -- the homing move -------------------------------------------------------------------------------------------------


def test_the_homing_move_is_slow_and_jerk_limited_then_dwells():
    ref, duration_s = move_plan(-0.05, 0.03, 0.02)
    assert ref.positions_m == [-0.05, 0.03] and ref.v_max_mps == 0.02 and ref.dwell_s == [0.0, HOME_DWELL_S]
    assert (ref.a_max_mps2, ref.j_max_mps3) == (HOME_A_MAX_MPS2, HOME_J_MAX_MPS3)
    assert duration_s == pytest.approx(float(ref.plan.breakpoints_s[-1]) + HOME_DWELL_S)
    assert duration_s > 0.08 / 0.02  # 80 mm at no more than 20 mm/s
    with pytest.raises(ValueError):
        move_plan(0.0, 1.5, 0.02)


def test_a_guarded_move_brings_the_piston_home_under_the_baseline_controller():
    sim = _sim(x0_m=0.0)
    ticks = _ticks(sim)
    fig = guarded_move(ticks, 0.02, 0.05, "sim")
    assert fig["from_m"] == pytest.approx(0.0, abs=1e-3) and fig["to_m"] == 0.02
    assert abs(fig["end_error_m"]) <= rest.HOME_TOLERANCE_M and fig["ticks"] == ticks.k - 1
    assert sim.last_command_v == 5.0  # the valve centred once there


def test_a_move_that_does_not_arrive_is_a_bench_error_with_how_far_off():
    stuck = Scripted()  # the piston never moves from 0
    with pytest.raises(BenchError) as e:
        guarded_move(_ticks(stuck), 0.02, 0.1, "station st (virtual/x)")
    assert str(e.value) == (
        "station st (virtual/x): the homing move from 0.00 mm to 20.00 mm ended -20.00 mm off its "
        "target (tolerance ±2 mm)"
    )
    assert stuck.writes[-1] == 5.0


def test_the_declared_start_homes_then_settles_and_reports_both():
    sim = _sim(x0_m=-0.01)
    out = declared_start(
        sim, StartSpec(kind="home", hold_s=0.2, timeout_s=5.0, speed_mps=0.05), LIMITS, 1e-3, False, 0.015, "sim"
    )
    assert out["kind"] == "home" and out["home"]["to_m"] == 0.015  # no home_m: where the reference starts
    assert out["settled"] is True and out["position_m"] == pytest.approx(0.015, abs=rest.HOME_TOLERANCE_M)
    # every tick of the phase: the move's first reading, the move, and at least one settle window of 200
    assert out["ticks"] >= 1 + out["home"]["ticks"] + 200 and out["duration_s"] > 0
    settle_only = declared_start(Scripted(), StartSpec(hold_s=0.05, timeout_s=1.0), LIMITS, 1e-3, False, 0.5, "x")
    assert "home" not in settle_only and settle_only["kind"] == "settle" and settle_only["ticks"] == 50


# -- the start's own backend, limits and failures ----------------------------------------------------------------


def test_the_interlocks_are_the_profiles_safety_section_and_the_stroke():
    safety = SafetySection(x_limit_m=0.05, p_min_pa=1e4, p_max_pa=6e5, max_missed_ticks=7, max_late_s=0.02)
    lim = interlocks_of(safety, stroke_m=0.2)
    assert (lim.x_limit_m, lim.p_min_pa, lim.p_max_pa, lim.max_missed_ticks, lim.max_late_s, lim.stroke_m) == (
        0.05,
        1e4,
        6e5,
        7,
        0.02,
        0.2,
    )
    assert interlocks_of(safety).stroke_m is None


def test_the_start_phases_backend_writes_no_run_directory(tmp_path):
    setup = RunSetup(
        plant=PlantParams(),
        period_s=1e-3,
        n_ticks=5,
        seed=1,
        x0_m=0.0,
        dist_x_m=np.zeros(5),
        options={"interface": "virtual"},
        run_dir=tmp_path,
    )
    phase = start_setup(setup)
    assert phase.run_dir is None and phase == replace(setup, run_dir=None)  # its bus log would be the run's


def test_a_failed_start_is_said_as_the_starts_keeping_its_kind():
    trip = start_failed("station st (virtual/x)", SafetyTrip("interlock: pa = 10 kPa"))
    assert type(trip) is SafetyTrip
    assert str(trip) == "station st (virtual/x): during the declared start: interlock: pa = 10 kPa"
    for e in (BenchError("not at rest"), BackendIOError("no heartbeat")):
        err = start_failed("st", e)
        assert type(err) is BenchError and str(err) == f"st: during the declared start: {e}"
