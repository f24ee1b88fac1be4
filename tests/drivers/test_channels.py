"""Calibrated channels: raw values to SI by a line or a monotonic table, the valve's command to raw, and one line
naming the field for every bad channel."""

from __future__ import annotations

import pytest

from rig.core.errors import InputError
from rig.drivers.channels import parse_channels


def _source(value, where, kind):
    if not isinstance(value, str):
        raise InputError(f"{where}: expected a name, got {value!r}")
    return value


def _spec(**changes):
    spec = {
        "x_m": {"source": "ai1", "calibration": {"gain": 0.2 / 32767, "offset": -0.1}, "limits_raw": [1, 32766]},
        "pa_pa": {"source": "ai2", "calibration": {"points": [[0, 0.0], [32767, 1e6]]}},
        "pb_pa": {"source": "ai3", "calibration": {"points": [[32767, 1e6], [16000, 4.9e5], [0, 0.0]]}},
        "u_v": {"source": "ao1", "range": "0-10V", "raw": [0, 32767]},
    }
    spec.update(changes)
    return spec


def test_a_line_and_a_table_give_si_and_the_table_extrapolates_its_ends():
    ch = parse_channels(_spec(), "backend.channels", _source)
    x, pa, pb = ch.inputs
    assert x.to_si(0) == pytest.approx(-0.1) and x.to_si(32767) == pytest.approx(0.1)
    assert pa.to_si(16383.5) == pytest.approx(5e5)
    # a falling table is read as rising; its segments are its own (not one line)
    assert pb.to_si(16000) == pytest.approx(4.9e5) and pb.to_si(8000) == pytest.approx(2.45e5)
    assert pb.to_si(-100) < 0 and pb.to_si(33000) > 1e6  # beyond the table: its end segments, extended
    assert x.in_limits(1) and not x.in_limits(0) and not x.in_limits(32767)
    assert pa.in_limits(-5) and ch.extra == ()


@pytest.mark.parametrize(
    "rng, raw, at_5v, at_0v",
    [("0-10V", [0, 32767], 16384, 0), ("±10V", [-32767, 32767], 0, -32767), ("4-20mA", [6553, 32767], 19660, 6553)],
)
def test_the_valve_command_maps_onto_its_range_and_is_clipped(rng, raw, at_5v, at_0v):
    out = parse_channels(_spec(u_v={"source": "ao", "range": rng, "raw": raw}), "c", _source).output
    assert out.to_raw(5.0) == at_5v and out.to_raw(0.0) == at_0v and out.to_raw(-3.0) == at_0v
    assert out.to_raw(12.0) == raw[1] and out.to_v(out.to_raw(7.5)) == pytest.approx(7.5, abs=1e-3)
    assert out.describe() == {"source": "ao", "range": rng, "raw": [float(raw[0]), float(raw[1])]}


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"x_m": None}, r"backend\.channels\.x_m: expected a mapping"),
        ({"u_v": {"source": "ao", "range": "0-5V"}}, r"u_v\.range: expected one of 0-10V, ±10V, 4-20mA"),
        ({"u_v": {"source": "ao", "raw": [3, 3]}}, r"u_v\.raw: the raw values at 0 V and 10 V must differ"),
        (
            {"pa_pa": {"source": "a", "calibration": {"points": [[0, 0], [10, 5], [5, 9]]}}},
            r"pa_pa\.calibration\."
            r"points: not monotonic",
        ),
        ({"pa_pa": {"source": "a", "calibration": {"points": [[0, 0], [10, 5], [20, 2]]}}}, "not monotonic"),
        ({"pa_pa": {"source": "a", "calibration": {"points": [[0, 0]]}}}, "at least two"),
        ({"pa_pa": {"source": "a", "calibration": {"points": [[0, 0], [1, "x"]]}}}, r"points\[1\]: expected"),
        ({"pa_pa": {"source": "a", "calibration": {"gain": 0}}}, r"gain: expected a number other than 0"),
        ({"pa_pa": {"source": "a", "calibration": {"gain": 1, "points": []}}}, "either gain"),
        ({"pa_pa": {"source": "a"}}, r"pa_pa\.calibration: expected"),
        ({"pa_pa": {"calibration": {"gain": 1}}}, r"pa_pa\.source: missing"),
        ({"pa_pa": {"source": 7, "calibration": {"gain": 1}}}, r"pa_pa\.source: expected a name"),
        ({"x_m": {"source": "a", "calibration": {"gain": 1}, "limits_raw": [5, 1]}}, "lowest must be below"),
        ({"x_m": {"source": "a", "calibration": {"gain": 1}, "scale": 1}}, r"x_m: unknown scale"),
        ({"speed": {}}, r"unknown channel speed"),
    ],
)
def test_a_bad_channel_is_one_error_naming_its_field(changes, message):
    with pytest.raises(InputError, match=message):
        parse_channels(_spec(**changes), "backend.channels", _source)


def test_a_missing_channel_is_named():
    spec = _spec()
    del spec["pb_pa"], spec["u_v"]
    with pytest.raises(InputError, match=r"backend\.channels: missing pb_pa, u_v"):
        parse_channels(spec, "backend.channels", _source)
