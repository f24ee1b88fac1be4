"""Re-simulation of a recorded run by the truth kernels, segment by segment (multiple shooting), for ``rig identify``.

The recorded command drives the plant open loop. Each segment starts from the measured state: position, velocity
(estimated from the measured position) and, when they were measured, both pressures are reset to the values given
per segment; the states nobody measures — chamber temperatures, the LuGre bristle state, the spool — carry over from
the end of the previous segment's simulation (the model acts as their observer), and start the first segment at the
rig's own initial state (gas at the supply temperature, bristles relaxed, spool centred). The whole recording is one
kernel call: no Python per tick or per sub-step. ``nogil`` lets a thread pool evaluate several parameter sets at once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig.plant.kernels import N_STATE, W_ROWS, X_PA, X_PB, X_V, X_X, rk4_advance

# columns of the per-segment start state
R_X, R_V, R_PA, R_PB = range(4)


@njit(cache=True, error_model="numpy", nogil=True)
def simulate_segments(P, n_sub, h_s, u_v, load, starts, init, first, reset_p, pred, work):
    """Re-simulate ``len(starts) - 1`` consecutive segments; writes the predicted ``[x_m, pa_pa, pb_pa]`` of every
    tick after a segment's first into ``pred`` (ticks ``starts[0] + 1 .. starts[-1]``).

    ``P`` the packed plant parameters, ``n_sub`` RK4 steps of ``h_s`` per tick, ``u_v[k]`` and ``load[k] =
    [force_n, stiffness_n_m]`` held from tick k to k + 1, ``init[s] = [x, v, pa, pb]`` the start state of segment
    ``s`` (``pa``, ``pb`` used only when ``reset_p``), ``first`` the full state the first segment starts from,
    ``work`` a (W_ROWS, N_STATE) scratch array. Segment ``s`` runs from tick ``starts[s]`` to ``starts[s + 1]``.
    Returns the number of segments whose state went non-finite (their predictions hold the last finite values).
    """
    X = work[W_ROWS - 2]
    for i in range(N_STATE):
        X[i] = first[i]
    bad = 0
    for s in range(starts.shape[0] - 1):
        k0 = starts[s]
        k1 = starts[s + 1]
        X[X_X] = init[s, R_X]
        X[X_V] = init[s, R_V]
        if reset_p:
            X[X_PA] = init[s, R_PA]
            X[X_PB] = init[s, R_PB]
        ok = True
        for k in range(k0, k1):
            if ok:
                rk4_advance(X, P, u_v[k], load[k, 0], load[k, 1], n_sub, h_s, work)
                if not (np.isfinite(X[X_X]) and np.isfinite(X[X_PA]) and np.isfinite(X[X_PB])):
                    ok = False
                    bad += 1
            if ok:
                pred[k + 1, 0] = X[X_X]
                pred[k + 1, 1] = X[X_PA]
                pred[k + 1, 2] = X[X_PB]
            else:
                pred[k + 1, 0] = pred[k, 0]
                pred[k + 1, 1] = pred[k, 1]
                pred[k + 1, 2] = pred[k, 2]
        if not ok:  # a blown-up segment must not poison the carried states of the next one
            for i in range(N_STATE):
                if not np.isfinite(X[i]):
                    X[i] = first[i]
    return bad


def new_work() -> np.ndarray:
    """A scratch array for :func:`simulate_segments` (one per thread)."""
    return np.zeros((W_ROWS, N_STATE))


def warm_up() -> None:
    """Compile (or load from cache) the kernel."""
    from rig.plant.kernels import initial_state
    from rig.plant.params import PlantParams, pack

    P = pack(PlantParams())
    first = initial_state(P, 0.0, 0.8077)
    init = np.array([[0.0, 0.0, first[X_PA], first[X_PB]]])
    pred = np.zeros((3, 3))
    simulate_segments(
        P, 10, 1e-4, np.full(3, 5.0), np.zeros((3, 2)), np.array([0, 2]), init, first, True, pred, new_work()
    )
