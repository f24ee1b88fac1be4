"""Calibrated channels: how a DAQ's raw values become the rig's measurements and its command becomes a raw value.

A station file names each channel's source on the device (a CANopen object, a DBC signal) and its calibration, so
that no scaling lives in code (a bench's sensors are the bench's)::

    channels:
      x_m:                           # the piston position (m, 0 mid-stroke)
        source: "0x6401:1"
        calibration: {gain: 6.1037e-6, offset: -0.1}     # SI = gain * raw + offset
        limits_raw: [30, 32737]      # a potentiometer at its rails is a sensor fault: the run ends ERROR
      pa_pa:                         # chamber A, Pa absolute
        source: "0x6401:2"
        calibration: {points: [[0, 0.0], [32767, 1.0e6]]}  # two points, or a table (monotonic raw and SI)
      pb_pa: {...}
      ps_pa: {...}                   # the supply (optional: recorded, not controlled on)
      u_v:                           # the valve command (V, 0–10, centred at 5)
        source: "0x6411:1"
        range: 0-10V                 # the valve's input: 0-10V, ±10V or 4-20mA
        raw: [0, 32767]              # the raw values at u_v 0 V and 10 V (the ends of that range)

Every problem is an InputError naming the field (``backend.channels.x_m.calibration.points``) and what was expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rig.core.errors import InputError

#: the measurement channels the loop needs, in the order of its measurement vector, and the optional supply
INPUT_NAMES = ("x_m", "pa_pa", "pb_pa")
OPTIONAL_INPUTS = ("ps_pa",)
OUTPUT_NAME = "u_v"
CHANNEL_NAMES = (*INPUT_NAMES, *OPTIONAL_INPUTS, OUTPUT_NAME)
VALVE_RANGES = ("0-10V", "±10V", "4-20mA")
#: the command's span (V): the rig's u_v, whatever the valve's electrical range
U_SPAN_V = (0.0, 10.0)
_INPUT_KEYS = ("source", "calibration", "limits_raw", "note")
_OUTPUT_KEYS = ("source", "range", "raw", "note")


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _shown(v: Any, limit: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= limit else r[: limit - 5] + "…" + r[-4:]


@dataclass(frozen=True)
class InputChannel:
    """A measurement: its source on the device, raw → SI by a line (``gain``, ``offset``) or a monotonic table
    (``raw_pts``, ``si_pts``: two points are the two-point form), and the raw limits beyond which it is a fault."""

    name: str
    source: Any
    gain: float | None = None
    offset: float = 0.0
    raw_pts: tuple[float, ...] = ()
    si_pts: tuple[float, ...] = ()
    limits_raw: tuple[float, float] | None = None

    def to_si(self, raw: float) -> float:
        """The SI value of a raw reading (a table extrapolates its end segments linearly)."""
        if self.gain is not None:
            return self.gain * raw + self.offset
        r, s = self.raw_pts, self.si_pts
        if raw <= r[0] or raw >= r[-1]:
            i = 0 if raw <= r[0] else len(r) - 2
            return s[i] + (s[i + 1] - s[i]) * (raw - r[i]) / (r[i + 1] - r[i])
        return float(np.interp(raw, r, s))

    def in_limits(self, raw: float) -> bool:
        lim = self.limits_raw
        return lim is None or lim[0] <= raw <= lim[1]

    def describe(self) -> dict[str, Any]:
        cal = {"gain": self.gain, "offset": self.offset} if self.gain is not None else {
            "points": [[r, s] for r, s in zip(self.raw_pts, self.si_pts, strict=True)]
        }  # fmt: skip
        return {"source": str(self.source), "calibration": cal, "limits_raw": list(self.limits_raw or []) or None}


@dataclass(frozen=True)
class OutputChannel:
    """The valve command: u_v (V, 0–10) → raw, linear through (0 V, ``raw_at_min``) and (10 V, ``raw_at_max``)."""

    source: Any
    valve_range: str = "0-10V"
    raw_at_min: float = 0.0
    raw_at_max: float = 32767.0
    name: str = OUTPUT_NAME

    def to_value(self, u_v: float) -> float:
        """The device's value for ``u_v`` (V), the command clipped to 0–10 V first (a DBC signal's physical value)."""
        u = min(U_SPAN_V[1], max(U_SPAN_V[0], u_v))
        # the factor first: a span of 10 is then a factor of exactly 1 and u_v passes unchanged
        return self.raw_at_min + u * ((self.raw_at_max - self.raw_at_min) / U_SPAN_V[1])

    def to_raw(self, u_v: float) -> int:
        """The integer raw value for ``u_v`` (V), clipped as :meth:`to_value` (a CANopen object's value)."""
        return round(self.to_value(u_v))

    def to_v(self, raw: float) -> float:
        """The command a raw value stands for (V): what the device was told."""
        return U_SPAN_V[1] * (raw - self.raw_at_min) / (self.raw_at_max - self.raw_at_min)

    def describe(self) -> dict[str, Any]:
        return {"source": str(self.source), "range": self.valve_range, "raw": [self.raw_at_min, self.raw_at_max]}


@dataclass(frozen=True)
class Channels:
    """The station's channels: the three inputs the loop needs (the supply optional) and the valve."""

    inputs: tuple[InputChannel, ...]
    output: OutputChannel
    extra: tuple[InputChannel, ...] = field(default=())

    def calibrate(self, raw: Any, meas: Any, offsets: tuple[float, float, float]) -> int:
        """The measurement (``meas[0:3]``: x_m, pa_pa, pb_pa, less ``offsets``) from ``raw`` (the inputs' values in
        channel order, the extra ones after); returns the index of the first channel beyond its raw limits (a
        sensor fault), else -1."""
        chans = (*self.inputs, *self.extra)
        for i, c in enumerate(chans):
            if not c.in_limits(raw[i]):
                return i
        for i in range(3):
            meas[i] = chans[i].to_si(raw[i]) - offsets[i]
        return -1

    def limit_fault(self, index: int, raw: float, where: str, tick: int) -> str:
        """The words of a sensor fault found by :meth:`calibrate`."""
        c = (*self.inputs, *self.extra)[index]
        return (
            f"sensor fault: {c.name} reads raw {raw:g} from {c.source}{where} at tick {tick}, beyond its limits_raw "
            f"{[float(v) for v in c.limits_raw or ()]} (a sensor at its rail, or unplugged)"
        )

    def describe(self) -> dict[str, Any]:
        """The calibration used, as the record stores it."""
        d = {c.name: c.describe() for c in (*self.inputs, *self.extra)}
        d[OUTPUT_NAME] = self.output.describe()
        return d


def _pair(v: Any, where: str, what: str) -> tuple[float, float]:
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(_num(x) for x in v)):
        raise InputError(f"{where}: expected [{what}], two numbers, got {_shown(v)}")
    return float(v[0]), float(v[1])


def _source_of(spec: Any, where: str, keys: tuple[str, ...], what: str, check_source, kind: str) -> Any:
    """A channel's mapping checked for its keys, and its source in the backend's terms (``check_source``, kind
    ``input`` or ``output``); raises InputError naming the field."""
    if not isinstance(spec, dict):
        raise InputError(f"{where}: expected a mapping with {what}, got {_shown(spec)}")
    unknown = sorted(set(map(str, spec)) - set(keys))
    if unknown:
        raise InputError(f"{where}: unknown {', '.join(unknown)}; valid: {', '.join(keys)}")
    if "source" not in spec:
        said = "gives it" if kind == "input" else "takes the valve command"
        raise InputError(f"{where}.source: missing (where the device {said})")
    return check_source(spec["source"], f"{where}.source", kind)


def _input(name: str, spec: Any, where: str, check_source) -> InputChannel:
    source = _source_of(spec, where, _INPUT_KEYS, "source and calibration", check_source, "input")
    cal = spec.get("calibration")
    if not isinstance(cal, dict) or not cal:
        raise InputError(
            f"{where}.calibration: expected {{gain: G, offset: O}} (SI = G * raw + O) or {{points: [[raw, SI], ...]}}, "
            f"got {_shown(cal)}"
        )
    limits = None
    if spec.get("limits_raw") is not None:
        limits = _pair(spec["limits_raw"], f"{where}.limits_raw", "lowest raw, highest raw")
        if limits[0] >= limits[1]:
            raise InputError(f"{where}.limits_raw: the lowest must be below the highest, got {list(limits)}")
    cw = f"{where}.calibration"
    if set(cal) - {"gain", "offset", "points"} or ("points" in cal) == ("gain" in cal):
        raise InputError(f"{cw}: expected either gain (and offset) or points, got keys {', '.join(map(str, cal))}")
    if "gain" in cal:
        gain, offset = cal["gain"], cal.get("offset", 0.0)
        if not _num(gain) or gain == 0:
            raise InputError(f"{cw}.gain: expected a number other than 0 (SI per raw count), got {_shown(gain)}")
        if not _num(offset):
            raise InputError(f"{cw}.offset: expected a number (SI at raw 0), got {_shown(offset)}")
        return InputChannel(name, source, gain=float(gain), offset=float(offset), limits_raw=limits)
    pts = cal["points"]
    if not isinstance(pts, list) or len(pts) < 2:
        raise InputError(f"{cw}.points: expected at least two [raw, SI] pairs, got {_shown(pts)}")
    pairs = [_pair(p, f"{cw}.points[{i}]", "raw, SI") for i, p in enumerate(pts)]
    raw, si = zip(*pairs, strict=True)
    d_raw, d_si = np.diff(raw), np.diff(si)
    if not (np.all(d_raw > 0) or np.all(d_raw < 0)) or not (np.all(d_si > 0) or np.all(d_si < 0)):
        raise InputError(
            f"{cw}.points: not monotonic: raw and SI must each rise (or each fall) strictly from point to point, "
            f"got {_shown(pts, 90)}"
        )
    if d_raw[0] < 0:  # interpolation wants rising raw values
        raw, si = raw[::-1], si[::-1]
    return InputChannel(name, source, raw_pts=tuple(raw), si_pts=tuple(si), limits_raw=limits)


def _output(spec: Any, where: str, check_source) -> OutputChannel:
    source = _source_of(spec, where, _OUTPUT_KEYS, "source, range and raw", check_source, "output")
    rng = spec.get("range", "0-10V")
    if rng not in VALVE_RANGES:
        raise InputError(f"{where}.range: expected one of {', '.join(VALVE_RANGES)}, got {_shown(rng)}")
    lo, hi = _pair(spec.get("raw", [0, 32767]), f"{where}.raw", "raw at u_v 0 V, raw at u_v 10 V")
    if lo == hi:
        raise InputError(f"{where}.raw: the raw values at 0 V and 10 V must differ, got {[lo, hi]}")
    span = getattr(source, "raw_span", None)  # what the device's object or signal can hold
    if span is not None and not all(span[0] <= v <= span[1] for v in (lo, hi)):
        raise InputError(
            f"{where}.raw: {[lo, hi]} does not fit {source} (it holds {span[0]:g} .. {span[1]:g}): the valve's every "
            f"command, its safe 5.0 V included, must be one it can take"
        )
    return OutputChannel(source, rng, lo, hi)


def parse_channels(spec: Any, where: str, check_source) -> Channels:
    """The ``channels`` mapping of a station's backend section, validated. ``check_source(value, where, kind)``
    returns the source in the backend's terms (kind ``input`` or ``output``) or raises InputError.

    Raises InputError naming the field for a missing channel, an unknown key, a calibration that is not a number or
    not monotonic, raw limits or a valve range that make no sense."""
    if not isinstance(spec, dict):
        raise InputError(f"{where}: expected a mapping of {', '.join(CHANNEL_NAMES)}, got {_shown(spec)}")
    unknown = sorted(set(map(str, spec)) - set(CHANNEL_NAMES))
    if unknown:
        raise InputError(f"{where}: unknown channel {', '.join(unknown)}; valid: {', '.join(CHANNEL_NAMES)}")
    missing = [n for n in (*INPUT_NAMES, OUTPUT_NAME) if n not in spec]
    if missing:
        raise InputError(f"{where}: missing {', '.join(missing)} (the loop needs {', '.join(INPUT_NAMES)} and u_v)")
    inputs = tuple(_input(n, spec[n], f"{where}.{n}", check_source) for n in INPUT_NAMES)
    extra = tuple(_input(n, spec[n], f"{where}.{n}", check_source) for n in OPTIONAL_INPUTS if n in spec)
    return Channels(inputs, _output(spec[OUTPUT_NAME], f"{where}.{OUTPUT_NAME}", check_source), extra)
