"""Deliberately broken controllers and backends: the conformance checkers must catch each (tests/test_check.py)."""

from __future__ import annotations

import time

import numpy as np

from rig.controllers.baseline import BaselineController
from rig.drivers.sim import SimBackend


class ClockReader(BaselineController):
    """Reads the wall clock in step(): its output would depend on when it runs."""

    name = "clock-reader"

    def step(self, t_s, meas, ref):
        time.perf_counter()
        return super().step(t_s, meas, ref)


class OutOfRange(BaselineController):
    """Returns commands beyond the valve's 0–10 V."""

    name = "out-of-range"

    def step(self, t_s, meas, ref):
        return 11.0


class Forgetful(BaselineController):
    """reset() keeps the integrator: the same inputs after a reset give other outputs."""

    name = "forgetful"

    def reset(self):
        self._diag[:] = 0.0


class Slow(BaselineController):
    """Takes 2 ms per step: it cannot keep a 1 ms period."""

    name = "slow"

    def step(self, t_s, meas, ref):
        end = time.monotonic_ns() + 2_000_000
        while time.monotonic_ns() < end:
            pass
        return super().step(t_s, meas, ref)


class NoSafeCommand(SimBackend):
    """disarm() stops writes but never centres the valve: the cylinder keeps moving."""

    name = "no-safe-command"

    def disarm(self):
        if self.state == "armed":
            self.state = "open"
            self.last_command_v = self.safe_command()  # claims it, without telling the device


class BadShape(SimBackend):
    """read() returns four values where the contract declares three."""

    name = "bad-shape"

    def _read(self, tick):
        return np.append(super()._read(tick), 0.0)


class BadMeasurements(SimBackend):
    """measurements() raises after the run: the record must still be completed."""

    name = "bad-measurements"

    def measurements(self):
        raise RuntimeError("plugin bug in measurements()")
