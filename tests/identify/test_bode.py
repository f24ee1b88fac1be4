"""The frequency response estimates of rig identify (rig/identify/bode.py), on a plant whose response is known."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from rig.core.errors import InputError
from rig.identify.bode import mismatch_db, response

PERIOD_S = 1e-3
LAG = signal.lti([0.02], [0.05, 1.0])  # 20 mm/V (in m/V) through a 50 ms lag: a known x/u


def _signals(u_v: np.ndarray) -> dict[str, np.ndarray]:
    t = np.arange(len(u_v)) * PERIOD_S
    _, y, _ = signal.lsim(LAG, u_v - 5.0, t)
    return {"ref_x_m": u_v - 5.0, "u_v": u_v, "y_x_m": y}


def _true(f_hz: np.ndarray) -> np.ndarray:
    return LAG.freqresp(2 * np.pi * f_hz)[1]


def test_a_multisine_gives_the_response_at_its_components():
    freqs = [0.05, 0.15, 0.35, 0.85, 1.75, 2.4]
    ref = {
        "kind": "multisine",
        "fade_in_s": 2.0,
        "components": [{"frequency_hz": f, "amplitude_m": 0.01} for f in freqs],
    }
    t = np.arange(62_000) * PERIOD_S
    u = 5.0 + sum(0.3 * np.sin(2 * np.pi * f * t + k) for k, f in enumerate(freqs))
    est = response(_signals(u), ref, PERIOD_S, "x")
    assert np.allclose(est.f_hz, freqs)
    h = _true(est.f_hz)
    assert np.max(np.abs(est.h_m_per_v / h - 1)) < 0.02  # the lag's transient aside, exact bins


def test_a_chirp_gives_the_response_inside_its_band():
    t = np.arange(60_000) * PERIOD_S
    u = (
        5.0
        + 0.3 * signal.chirp(t, 0.2, t[-1], 3.0, method="logarithmic")
        + 0.01 * np.random.default_rng(1).normal(size=len(t))
    )
    ref = {"kind": "chirp", "f0_hz": 0.2, "f1_hz": 3.0}
    est = response(_signals(u), ref, PERIOD_S, "x")
    assert len(est.f_hz) > 10 and est.f_hz.min() >= 0.2 and est.f_hz.max() <= 3.0
    assert np.median(np.abs(est.gain_db - 20 * np.log10(np.abs(_true(est.f_hz)) * 1e3))) < 0.5
    assert mismatch_db(est, est) == 0.0


def test_a_reference_that_excites_nothing_is_one_line():
    with pytest.raises(InputError, match="run.yaml: a frequency response needs a chirp or multisine"):
        response(_signals(np.full(100, 5.0)), {"kind": "sinusoid"}, PERIOD_S, "run.yaml")
