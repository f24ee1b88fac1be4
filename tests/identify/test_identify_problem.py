"""The identification problem (rig/identify/problem.py) on a recording made here by the sim backend with noise-free
sensors and exact segment start states: at the true parameters and offsets every residual is zero, a wrong friction
or offset is seen, and the parameter vector's labels, bounds, scales and start are the ones the fit relies on."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers import open_loop

from rig.identify.base import Base, noise_sigmas
from rig.identify.params import OFFSET_BOUND_PA, OFFSET_SCALE_PA, TYPICAL_SCALE, field_bounds
from rig.identify.problem import Problem
from rig.identify.recordings import Recording
from rig.plant.kernels import X_PA, X_PB, X_V, X_X

PERIOD_S = 1e-3
N = 301
#: noise-free, unquantised sensors without offsets of their own: the recording is the plant's state
QUIET = {"x_noise_m": 0.0, "x_quant_m": 0.0, "p_noise_pa": 0.0, "p_quant_pa": 0.0, "p_offset_max_pa": 0.0}
BASE = Base("test", "faithful", QUIET)
U_V = 5.0 + 1.5 * np.sin(2 * np.pi * 6 * np.arange(N) * PERIOD_S)
OA_PA, OB_PA = 2000.0, -1500.0


def _recording(name="r1", signals=("x", "pa", "pb"), oa_pa=OA_PA, ob_pa=OB_PA, starts=(0, 150, N - 1)):
    """The sim's run under :data:`U_V`, its pressure sensors reading ``oa_pa``/``ob_pa`` high, cut into segments at
    ``starts`` with each segment's exact start state (as measured: the offsets included)."""
    y, truth = open_loop(BASE.plant(), U_V, PERIOD_S)
    y[:, 1] += oa_pa
    y[:, 2] += ob_pa
    rec = Recording(name, Path(name), None, PERIOD_S, U_V.copy(), y, np.zeros((N, 2)), 0.0, tuple(signals))
    rec.starts = np.array(starts, dtype=np.int64)
    rec.init = truth[rec.starts[:-1]][:, [X_X, X_V, X_PA, X_PB]]
    rec.init[:, 2] += oa_pa
    rec.init[:, 3] += ob_pa
    rec.seg_of_row = np.zeros(N, dtype=np.int64)
    for s in range(len(starts) - 1):
        rec.seg_of_row[starts[s] + 1 : starts[s + 1] + 1] = s
    return rec


@pytest.fixture(scope="module")
def rec():
    return _recording()


def _truth(prob):
    theta = prob.x0.copy()
    theta[prob.n_plant :] = [OA_PA, OB_PA]
    return theta


def test_the_parameter_vector_is_the_chosen_fields_then_each_recordings_offsets(rec):
    prob = Problem([rec, _recording("r2", signals=("x",))], BASE, ["fc_ext_n", "u_null_v", "bore_m"])
    assert prob.labels == ["fc_ext_n", "u_null_v", "bore_m", "r1:pa_offset_pa", "r1:pb_offset_pa"]
    assert prob.offset_slots == [(3, 4), (-1, -1)]  # a position-only recording has no pressure offsets
    plant = BASE.plant()
    np.testing.assert_array_equal(prob.x0, [plant.fc_ext_n, plant.u_null_v, plant.bore_m, 0.0, 0.0])
    np.testing.assert_array_equal(prob.lb, [field_bounds("fc_ext_n")[0], 4.0, field_bounds("bore_m")[0],
                                            -OFFSET_BOUND_PA, -OFFSET_BOUND_PA])  # fmt: skip
    np.testing.assert_array_equal(prob.ub, [10_000.0, 6.0, 0.5, OFFSET_BOUND_PA, OFFSET_BOUND_PA])
    # a field's typical scale where its value says nothing of its resolution, else its value
    np.testing.assert_array_equal(prob.scale, [plant.fc_ext_n, TYPICAL_SCALE["u_null_v"], plant.bore_m,
                                               OFFSET_SCALE_PA, OFFSET_SCALE_PA])  # fmt: skip
    assert prob.n_rows == (N - 1) * 3 + (N - 1) * 1 and prob.n_clusters == 2 + 2
    assert (prob.sigma_x, prob.sigma_p) == noise_sigmas(plant)
    assert Problem([rec], BASE, ["fc_ext_n"], fit_offsets=False).labels == ["fc_ext_n"]


def test_at_the_true_parameters_and_offsets_every_residual_is_zero(rec):
    prob = Problem([rec], BASE, ["fc_ext_n", "sigma2_ns_m"])
    r = prob.residuals(_truth(prob))
    assert r.shape == (prob.n_rows,) and np.abs(r).max() < 1e-6
    pred = prob.predict(_truth(prob), 0)
    np.testing.assert_array_equal(pred[0], rec.y[0])  # row 0 is the measurement
    np.testing.assert_allclose(pred[1:, 0], rec.y[1:, 0], atol=1e-12)


def test_a_wrong_offset_or_friction_is_seen_in_the_residuals(rec):
    prob = Problem([rec], BASE, ["fc_ext_n"])
    theta = _truth(prob)
    off = theta.copy()
    off[prob.n_plant] += 500.0  # pa taken as read 500 Pa too high: its segments start 500 Pa low as well
    r = prob.residuals_of(off, 0, prob.predict(off, 0))
    pa_rows = r[(N - 1) : 2 * (N - 1)]
    assert np.abs(pa_rows).max() > 0.5 * 500.0 / prob.sigma_p
    worse = theta.copy()
    worse[0] *= 3.0  # three times the Coulomb friction: the piston moves otherwise
    assert np.abs(prob.residuals(worse)[: N - 1]).max() * prob.sigma_x > 1e-4  # > 0.1 mm somewhere


def test_only_the_recordings_signals_enter_its_residuals(rec):
    x_only = _recording("x", signals=("x",))
    prob = Problem([x_only], BASE, ["fc_ext_n"])
    assert prob.n_rows == N - 1 and prob.labels == ["fc_ext_n"]
    x_only.y[:, 1:] = np.nan  # a position-only recording's pressures are not used
    r = prob.residuals(prob.x0)
    assert np.isfinite(r).all() and np.abs(r).max() < 1e-6


def test_residuals_are_cached_per_theta_and_costs_are_their_sum_of_squares(rec):
    prob = Problem([rec], BASE, ["fc_ext_n"], threads=2)
    theta = _truth(prob)
    worse = theta.copy()
    worse[0] *= 2.0
    r = prob.residuals(worse)
    assert prob.residuals(worse) is r and prob.evals == 1  # the same theta is not evaluated again
    costs = prob.costs([theta, worse])
    assert costs[0] < 1e-9 and costs[1] == pytest.approx(float(r @ r), rel=1e-12)
    assert prob.evals == 3


def test_a_non_finite_prediction_is_a_large_residual_not_a_nan(rec):
    prob = Problem([rec], BASE, ["fc_ext_n"])
    pred = prob.predict(prob.x0, 0)
    pred[5:, :] = np.nan
    r = prob.residuals_of(prob.x0, 0, pred)
    assert np.isfinite(r).all() and (np.abs(r[4 : N - 1]) == 1e6).all()


def test_the_jacobian_has_a_column_per_parameter_and_steps_inside_the_bounds(rec):
    prob = Problem([rec], BASE, ["u_null_v", "alk_m2"], fit_offsets=False)
    theta = prob.x0.copy()
    theta[0] = prob.ub[0]  # at its upper bound: the step must go down, never past the bound
    J = prob.jacobian(theta)
    assert J.shape == (prob.n_rows, 2) and np.isfinite(J).all()
    assert np.abs(J).max(axis=0).min() > 0  # both parameters move the prediction
    # a forward difference against the bound agrees with one taken by hand
    h = 1e-5 * prob.scale[0]
    down = theta.copy()
    down[0] -= h
    by_hand = (prob.residuals(down) - prob.residuals(theta)) / -h
    np.testing.assert_allclose(J[:, 0], by_hand, rtol=1e-9, atol=1e-9 * np.abs(by_hand).max())
    central = prob.jacobian(prob.x0, central=True)
    assert math.isclose(np.abs(central[:, 1]).max(), np.abs(prob.jacobian(prob.x0)[:, 1]).max(), rel_tol=0.05)
