"""Reference trajectories (analytic derivatives against finite differences) and the metrics (docs/experiments.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig.core import metrics
from rig.profile.models import SinusoidRef, SmoothedStepRef
from rig.profile.reference import disturbance_x_m, evaluate

REFS = [
    SinusoidRef(kind="sinusoid", amplitude_m=0.09, frequency_hz=0.25),
    SinusoidRef(kind="sinusoid", amplitude_m=0.09, frequency_hz=0.5),
    SmoothedStepRef(kind="smoothed_step", amplitude_m=0.09),
]


@pytest.mark.parametrize("ref", REFS, ids=lambda r: r.kind)
def test_derivatives_match_finite_differences(ref):
    h = 1e-6
    t = np.linspace(0.0, 16.0, 4001)
    r0 = evaluate(ref, t)
    rp = evaluate(ref, t + h)
    rm = evaluate(ref, t - h)
    for j in range(3):
        fd = (rp[:, j] - rm[:, j]) / (2 * h)
        scale = np.max(np.abs(r0[:, j + 1])) + 1e-12
        assert np.max(np.abs(fd - r0[:, j + 1])) / scale < 1e-4


def test_sinusoid_starts_at_minus_a():
    r = evaluate(REFS[0], np.array([0.0]))[0]
    assert r[0] == pytest.approx(-0.09) and abs(r[1]) < 1e-15
    assert r[2] == pytest.approx(0.09 * (2 * math.pi * 0.25) ** 2)


def test_smoothed_step_shape():
    ref = REFS[2]
    t = np.arange(0, 16, 1e-3)
    r = evaluate(ref, t)
    assert np.allclose(r[t < 1.0, 0], -0.09)
    assert np.allclose(r[(t >= 2.0) & (t < 5.0), 0], 0.09)
    assert np.max(r[:, 1]) == pytest.approx(0.394, abs=2e-3)  # docs/experiments.md peaks
    assert np.max(r[:, 2]) == pytest.approx(1.35, abs=0.02)
    assert np.max(r[:, 3]) == pytest.approx(9.45, abs=0.05)
    assert np.max(np.abs(np.diff(r[:, 0]))) < 0.394e-3 * 1.01  # continuous


def test_disturbances():
    from rig.profile.models import SensorSine, SensorStep

    t = np.arange(0, 30, 1e-3)
    d = disturbance_x_m([SensorStep(kind="sensor_step", magnitude_m=0.01, start_s=12, end_s=24)], t)
    assert np.all(d[(t >= 12) & (t < 24)] == 0.01) and np.all(d[(t < 12) | (t >= 24)] == 0)
    d = disturbance_x_m([SensorSine(kind="sensor_sine", amplitude_m=0.01, frequency_hz=0.5, start_s=12, end_s=24)], t)
    assert np.max(d) == pytest.approx(0.01, abs=1e-6) and d[12000] == 0.0


def test_tracking_metrics_on_a_known_signal():
    t = np.arange(0, 40001) * 1e-3
    e = 0.001 * np.sin(2 * math.pi * t)  # 1 mm amplitude: rms 1/sqrt(2) mm
    m = metrics.tracking_metrics(t, e, 12.0, 0.09, 40.0)
    assert m["s1rms_mm"] == pytest.approx(1 / math.sqrt(2), rel=1e-3)
    assert m["s1m_mm"] == pytest.approx(1.0, rel=1e-4)
    assert m["s1r_pct"] == pytest.approx(100 / math.sqrt(2) / 90, rel=1e-3)


def test_metrics_are_none_when_the_run_stopped_early():
    t = np.arange(0, 20001) * 1e-3
    m = metrics.tracking_metrics(t, np.zeros_like(t), 12.0, 0.09, 40.0)
    assert all(v is None for v in m.values())


def test_convergence_time():
    t = np.arange(0, 40001) * 1e-3
    e = np.where(t < 10.0, 0.005, 0.001) * np.sin(2 * math.pi * t)  # big error for 10 s, then small
    m = metrics.tracking_metrics(t, e, 12.0, 0.09, 40.0)
    # the trailing 2 s window is clean at most 2 s after the change (a little sooner: sin² is small near t = 10)
    assert 11.5 < m["convergence_s"] <= 12.0
    steady = metrics.tracking_metrics(t, 0.001 * np.sin(2 * math.pi * t), 12.0, 0.09, 40.0)
    assert steady["convergence_s"] < 2.1


def test_a_run_no_longer_than_its_rolling_window_has_no_convergence_time():
    t = np.arange(0, 4001) * 1e-3  # 4 s; the rolling window is a 0.25 Hz reference's period, 4 s: the whole run
    e = 0.002 * np.exp(-t) * np.sin(2 * math.pi * t)
    m = metrics.tracking_metrics(t, e, 2.0, 0.09, 4.0, rolling_s=4.0)
    assert m["s1rms_mm"] is not None and m["convergence_s"] is None  # it said 4.00 s: "converged" at the end
    assert metrics.convergence_time(t, e * 1e3, 1e-9, 1.0) is None  # above the band to the end
