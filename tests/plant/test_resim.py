"""Re-simulation by segments (rig/plant/resim.py): from the rig's initial state it reproduces the simulated plant
the sim backend runs; started from the exact state, a second segment continues the first; the pressures are reset
only when asked; and a segment that blows up holds its last values without poisoning the next."""

from __future__ import annotations

import numpy as np
import pytest

from rig.drivers.sim import SimBackend
from rig.plant import resim
from rig.plant.kernels import N_STATE, W_ROWS, X_PA, X_PB, X_V, X_X, initial_state
from rig.plant.params import PlantParams, pack

PERIOD_S = 1e-3
N = 200
#: noise-free, unquantised sensors with no offsets: the sim's measurement is its state
QUIET = PlantParams(x_noise_m=0, x_quant_m=0, p_noise_pa=0, p_quant_pa=0, p_offset_max_pa=0)
N_SUB = round(PERIOD_S / QUIET.h_sim_s)
#: a command that moves the piston both ways across the run (V)
U_V = 5.0 + 1.5 * np.sin(2 * np.pi * 8 * np.arange(N) * PERIOD_S)
LOAD = np.zeros((N, 2))


def _simulate(starts, init, reset_p=True, u_v=U_V, x0_m=0.0, load=LOAD):
    P = pack(QUIET)
    first = initial_state(P, x0_m, QUIET.pb0_over_ps)
    pred = np.full((N, 3), -1.0)
    work = resim.new_work()
    bad = resim.simulate_segments(
        P, N_SUB, PERIOD_S / N_SUB, u_v, load, np.array(starts, dtype=np.int64), np.asarray(init, dtype=float),
        first, reset_p, pred, work,
    )  # fmt: skip
    return pred, bad, work[W_ROWS - 2].copy()


def _start(x0_m=0.0):
    first = initial_state(pack(QUIET), x0_m, QUIET.pb0_over_ps)
    return [first[X_X], first[X_V], first[X_PA], first[X_PB]]


def test_one_segment_from_rest_reproduces_the_sim_backends_plant():
    b = SimBackend(QUIET, PERIOD_S, N, seed=0, x0_m=0.01)
    measured = []
    with b:
        b.open()
        b.arm()
        for k in range(N):
            measured.append(b.read(k).copy())
            b.write(float(U_V[k]))
    measured = np.array(measured)
    pred, bad, _ = _simulate([0, N - 1], [_start(0.01)], x0_m=0.01)
    assert bad == 0
    assert np.ptp(measured[:, 0]) > 0.005  # the command moved the piston: a comparison worth making
    np.testing.assert_allclose(pred[1:], measured[1:], rtol=1e-12, atol=1e-12)
    assert list(pred[0]) == [-1.0, -1.0, -1.0]  # a segment's first tick is the measurement's, not written


def test_a_second_segment_started_from_the_exact_state_continues_the_first():
    whole, _, _ = _simulate([0, N - 1], [_start()])
    m = 120
    _, _, state_at_m = _simulate([0, m], [_start()])
    split, bad, _ = _simulate([0, m, N - 1], [_start(), [state_at_m[X_X], state_at_m[X_V], state_at_m[X_PA],
                                                         state_at_m[X_PB]]])  # fmt: skip
    assert bad == 0
    np.testing.assert_allclose(split[1:], whole[1:], rtol=1e-12, atol=1e-12)


def test_a_segments_start_state_is_applied_and_its_pressures_only_when_reset():
    m = 100
    s0 = _start()
    moved = [s0[0] + 0.02, 0.0, s0[2] + 5e4, s0[3]]
    whole, _, _ = _simulate([0, N - 1], [s0])
    reset, _, _ = _simulate([0, m, N - 1], [s0, moved])
    np.testing.assert_array_equal(reset[1 : m + 1], whole[1 : m + 1])  # the first segment is untouched
    assert reset[m + 1, 0] == pytest.approx(s0[0] + 0.02, abs=1e-3)  # restarted 20 mm on, at rest
    assert abs(reset[m + 1, 1] - whole[m + 1, 1]) > 1e4  # pa restarted 50 kPa higher
    kept, _, _ = _simulate([0, m, N - 1], [s0, moved], reset_p=False)
    kept_again, _, _ = _simulate([0, m, N - 1], [s0, [moved[0], moved[1], 0.0, 0.0]], reset_p=False)
    np.testing.assert_array_equal(kept, kept_again)  # without reset_p the given pressures are ignored
    assert abs(kept[m + 1, 1] - whole[m + 1, 1]) < 1e4


def test_a_segment_that_blows_up_holds_its_last_values_and_the_next_starts_clean():
    m = 100
    load = LOAD.copy()
    load[40, 0] = 1e308  # a force no state survives: non-finite within tick 40 of the first segment
    pred, bad, _ = _simulate([0, m, N - 1], [_start(), _start()], load=load)
    assert bad == 1
    clean, _, _ = _simulate([0, N - 1], [_start()])
    np.testing.assert_array_equal(pred[1:41], clean[1:41])
    assert (pred[41 : m + 1] == pred[40]).all()  # held at the last finite prediction
    # the states that went non-finite start the next segment at the rig's initial state; none is carried as NaN
    _, _, carried = _simulate([0, 41], [_start()], load=load)
    first = initial_state(pack(QUIET), 0.0, QUIET.pb0_over_ps)
    assert np.isfinite(carried).all() and list(carried[[X_X, X_V, X_PA, X_PB]]) == list(first[[X_X, X_V, X_PA, X_PB]])
    assert (
        np.isfinite(pred[m + 1 :]).all() and (pred[m + 1 :, 1:] > 0).all() and (pred[m + 1 :, 1:] < QUIET.ps_pa).all()
    )


def test_a_work_array_is_one_per_thread_and_of_the_kernels_shape():
    a, b = resim.new_work(), resim.new_work()
    assert a.shape == (W_ROWS, N_STATE) and not np.shares_memory(a, b) and not a.any()
