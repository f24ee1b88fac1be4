"""Shared fixtures: the repository root, a short profile, and a fake backend for fault paths."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest

from rig.controllers.baseline import BaselineController
from rig.core.errors import BackendIOError
from rig.drivers.sim import SimBackend
from rig.profile.load import load_profile_text

# `make test &` from a script (a non-interactive shell) starts pytest with SIGINT ignored, and every rig process a
# test starts would inherit that: Python installs no KeyboardInterrupt handler then, and the Ctrl-C tests wait
# forever (seen under the adversarial load check). A caught signal is reset to its default in exec'ed children.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPO = Path(__file__).resolve().parent.parent

SHORT_PROFILE = """
schema_version: 1
name: short
description: a 3 s 0.5 Hz sinusoid for quick tests
duration_s: 3
seed: 7
reference: {kind: sinusoid, amplitude_m: 0.05, frequency_hz: 0.5}
metrics: {window_s: 1}
criteria:
  s1rms_mm: {max: 50}
"""


@pytest.fixture
def short_profile():
    return load_profile_text(SHORT_PROFILE, "short.yaml")


def make_profile(text: str = SHORT_PROFILE, overrides=()):
    return load_profile_text(text, "test.yaml", overrides)


class RecordingSim(SimBackend):
    """The sim backend, remembering every command written, optionally failing on a given tick."""

    name = "recording-sim"
    fail_on_tick: int | None = None
    instances: list[RecordingSim] = []

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.writes: list[float] = []
        RecordingSim.instances.append(self)

    def _read(self, tick):
        if self.fail_on_tick is not None and tick == self.fail_on_tick:
            raise BackendIOError(f"{self.name}: simulated read failure at tick {tick}")
        return super()._read(tick)

    def _write(self, u_v):
        self.writes.append(float(u_v))
        super()._write(u_v)


#: the recording backend by its plugin path, as a user would name an outside backend
RECORDING = "conftest:RecordingSim"


class NoInjectSim(RecordingSim):
    """A backend that cannot inject sensor disturbances itself: the loop adds them in software."""

    name = "no-inject-sim"
    injects_sensor_disturbance = False


class FaultyController(BaselineController):
    """The baseline, until ``fault_tick``: then a NaN, a Ctrl-C or an exception (``fault``)."""

    name = "faulty"
    fault_tick = 500
    fault = "nan"

    def step(self, t_s, meas, ref):
        if round(t_s / self.period_s) == self.fault_tick:
            if self.fault == "nan":
                return float("nan")
            if self.fault == "interrupt":
                raise KeyboardInterrupt
            raise ZeroDivisionError("controller bug")
        return super().step(t_s, meas, ref)


@pytest.fixture
def recording_backend():
    """RecordingSim, reset (set ``fail_on_tick`` on it); runs name it as ``RECORDING``. Checks nothing is left open."""
    RecordingSim.instances = []
    RecordingSim.fail_on_tick = None
    yield RecordingSim
    for b in RecordingSim.instances:
        assert b.state == "closed", "a backend was left open"


def read_signals(run_dir: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(Path(run_dir) / "signals.parquet")
    return {k: t.column(k).to_numpy() for k in t.column_names}
