"""``rig jog`` (rig/tools/station/jog.py): the jog as a profile — its trajectory, duration, dwell and pass band —
and the refusals of a target, a speed or a pulse out of bounds before anything opens; the position now and a
bounded pulse on the DAQ emulator (python-can's in-process virtual bus: a simulated plant, ticked at once), and the
line a pulse prints for given figures."""

from __future__ import annotations

import itertools
import math
import os

import pytest

from rig.core.errors import InputError
from rig.run.rest import HOME_A_MAX_MPS2, HOME_J_MAX_MPS3, move_plan
from rig.tools.station.jog import (
    JOG_DWELL_S,
    format_pulse,
    jog_profile,
    position_now,
    pulse,
)
from rig.tools.station.session import EMULATOR_X0_M, bench_for

_ch = itertools.count()


@pytest.fixture
def bench():
    """The in-process emulator on a channel of its own: a simulated plant, piston mid-stroke."""
    return bench_for(
        None, {"interface": "virtual", "channel": f"jog-{next(_ch)}-{os.getpid()}", "emulator": True}, "rig jog"
    )


def test_a_jog_is_a_slow_jerk_limited_move_then_a_dwell_judged_by_its_tolerance():
    p = jog_profile(-0.01, 0.03, 0.02, 5e-4, source="test")
    ref = p.spec.reference
    assert p.name == "jog" and p.source == "test"
    assert ref.kind == "trapezoid" and ref.positions_m == [-0.01, 0.03] and ref.v_max_mps == 0.02
    assert (ref.a_max_mps2, ref.j_max_mps3) == (HOME_A_MAX_MPS2, HOME_J_MAX_MPS3)
    assert ref.dwell_s == [0.2, JOG_DWELL_S]  # a short lead at the start, then the dwell it is judged over
    _, move_s = move_plan(-0.01, 0.03, 0.02, dwell_s=JOG_DWELL_S)
    assert p.spec.duration_s == pytest.approx(math.ceil((0.2 + move_s) / 1e-3) * 1e-3)  # whole ticks
    assert p.spec.metrics.window_s == JOG_DWELL_S
    assert p.spec.criteria["s1m_mm"].max == pytest.approx(0.5)  # the tolerance, in mm
    assert "from -10.000 mm to 30.000 mm at 0.02 m/s" in p.spec.description


@pytest.mark.parametrize(
    ("to_m", "speed_mps", "words"),
    [
        (0.01, 0.0, "--speed-mps: must be > 0 and at most 0.1 m/s, got 0.0"),
        (0.01, 0.2, "--speed-mps: must be > 0 and at most 0.1 m/s, got 0.2"),
        (0.01, math.nan, "--speed-mps: must be > 0 and at most 0.1 m/s, got nan"),
        (math.inf, 0.02, "--to-m: expected a position in m, got inf"),
        (1.5, 0.02, "--to-m: must be within ±1 m (and the plant's stroke), got 1.5 m"),
    ],
)
def test_a_target_or_speed_out_of_bounds_is_refused(to_m, speed_mps, words):
    with pytest.raises(InputError) as e:
        jog_profile(0.0, to_m, speed_mps, 1e-3)
    assert str(e.value) == words


@pytest.mark.parametrize(
    ("dv_v", "ms", "words"),
    [
        (0.0, 50, "--pulse-v: must be non-zero and within ±1 V of the centre, got 0.0"),
        (-1.5, 50, "--pulse-v: must be non-zero and within ±1 V of the centre, got -1.5"),
        (math.nan, 50, "--pulse-v: must be non-zero and within ±1 V of the centre, got nan"),
        (0.3, 0.5, "--pulse-ms: must be >= 1 and at most 200 ms, got 0.5"),
        (0.3, 250, "--pulse-ms: must be >= 1 and at most 200 ms, got 250"),
    ],
)
def test_a_pulse_out_of_bounds_is_refused_before_anything_opens(dv_v, ms, words):
    with pytest.raises(InputError) as e:
        pulse(None, dv_v, ms)  # no bench: nothing may be opened for a pulse that is refused
    assert str(e.value) == words


def test_the_position_now_is_read_with_the_valve_centred(bench):
    assert position_now(bench, samples=10) == pytest.approx(EMULATOR_X0_M, abs=5e-4)


@pytest.mark.parametrize("dv_v", [0.4, -0.4])
def test_a_pulse_moves_the_piston_its_way_and_says_how_far(bench, dv_v):
    r = pulse(bench, dv_v, 40)
    assert r["pulse_v"] == pytest.approx(5.0 + dv_v) and r["pulse_ms"] == pytest.approx(40.0)
    assert r["before_m"] == pytest.approx(EMULATOR_X0_M, abs=5e-4)  # at rest over the hold before it
    # above the centre the piston extends, below it retracts; back at the centre it stays where it went
    assert math.copysign(1, r["moved_m"]) == math.copysign(1, dv_v) and abs(r["moved_m"]) > 5e-4
    assert r["moved_m"] == pytest.approx(r["after_m"] - r["before_m"])
    lo, hi = r["range_m"]
    assert lo <= min(r["before_m"], r["after_m"]) and hi >= max(r["before_m"], r["after_m"])


def test_format_pulse_prints_the_pulse_and_the_motion_in_mm():
    r = {
        "pulse_v": 5.4,
        "pulse_ms": 40.0,
        "before_m": 0.0001,
        "after_m": 0.0026,
        "moved_m": 0.0025,
        "range_m": [-0.00005, 0.00275],
    }
    assert format_pulse(r, "virtual/demo") == (
        "pulse on virtual/demo: 5.400 V for 40 ms, then the centre: the piston went from +0.100 mm to +2.600 mm "
        "(+2.500 mm; range -0.050 … +2.750 mm)"
    )
