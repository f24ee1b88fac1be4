"""Numba kernels of the simulated servo-pneumatic cylinder (docs/plant.md): the truth model, not the controllers' model.

State ``X = [x_m, v_mps, pa_pa, pb_pa, ta_k, tb_k, z_m, xi, xid_per_s]``: piston position from mid-stroke and
velocity, absolute chamber pressures, chamber gas temperatures (energy equation with wall heat transfer), the LuGre
bristle state, and the normalised spool position and velocity. Parameters come packed by
:func:`rig.plant.params.pack`. All kernels are module-level ``@njit(cache=True)`` so the cache survives new
processes, and they run unchanged (bit for bit) as plain Python under ``NUMBA_DISABLE_JIT=1``.
``error_model="numpy"`` drops the per-division zero check (~6 % faster); every division here is guarded.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rig.core.physics import GAMMA, R_J_KGK, flow_function
from rig.plant.params import (
    I_ALK,
    I_AMAX,
    I_AWA,
    I_AWB,
    I_B,
    I_C1,
    I_CS,
    I_FCE,
    I_FCR,
    I_FPC,
    I_FSE,
    I_FSR,
    I_G,
    I_HT,
    I_KS,
    I_L,
    I_M,
    I_MVAR,
    I_NA,
    I_OL,
    I_P0,
    I_PERIM,
    I_PS,
    I_RLAM,
    I_S0,
    I_S1,
    I_S2,
    I_SA,
    I_SB,
    I_TS,
    I_TW,
    I_U0,
    I_V0A,
    I_V0B,
    I_VS,
    I_WV,
    I_ZV,
    N_PARAMS,
)

N_STATE = 9
X_X, X_V, X_PA, X_PB, X_TA, X_TB, X_Z, X_XI, X_XID = range(N_STATE)
STATE_NAMES = ("x_m", "v_mps", "pa_pa", "pb_pa", "ta_k", "tb_k", "z_m", "xi", "xid_per_s")

# numerical guards of docs/plant.md#integration
P_FLOOR_OVER_P0 = 0.2
T_FLOOR_K = 150.0

# The tick kernel takes one parameter array: the plant's packed parameters, then these (see SimBackend) ...
S_XQ, S_XN, S_PQ, S_PN, S_OA, S_OB, S_NSUB, S_H = range(N_PARAMS, N_PARAMS + 8)
N_TICK_PARAMS = N_PARAMS + 8
# ... and one workspace array of shape (W_ROWS, N_STATE): RK4 scratch, the state, and the measurement.
# Fewer arguments matter: numba's dispatch costs ~40 ns per argument, per tick.
W_STATE = 5
W_MEAS = 6
W_ROWS = 7
# columns of the per-tick exogenous array of advance_and_sample: sensor disturbance, load force, spring stiffness
E_DIST, E_FORCE, E_STIFF = range(3)
N_EXT = 3

# The right-hand side and its edges are inlined into their callers (numba's IR inlining): the RK4 step is then one
# function, 12-15 % faster side by side on the sine_025hz run, with the same operations in the same order, so the
# same bits (the paper suite's 40 signals files compared byte for byte before and after). Their own numba caches are
# then not written when only callers compile them: rig.core.kernel_cache does not list rig.core.physics.


@njit(cache=True, error_model="numpy", inline="always")
def edge_mass_flow(se_m2, p1_pa, t1_k, p2_pa, t2_k, c1, b, r_lam):
    """Signed mass flow (kg/s) through one metering edge, positive from node 1 to node 2.

    Reverse flow swaps the nodes, so the upstream temperature is always the one used.
    """
    if p1_pa >= p2_pa:
        return se_m2 * c1 * p1_pa / math.sqrt(t1_k) * flow_function(p2_pa / p1_pa, b, r_lam)
    return -se_m2 * c1 * p2_pa / math.sqrt(t2_k) * flow_function(p1_pa / p2_pa, b, r_lam)


@njit(cache=True, error_model="numpy", inline="always")
def edge_area(s, amax, alk, overlap, n_a):
    """Effective area (m²) of one edge at normalised spool opening ``s``: leakage, overlap and shape exponent."""
    z = (s - overlap) / (1.0 - overlap)
    if z <= 0.0:
        return alk
    if z >= 1.0:
        return amax
    if n_a == 1.0:  # pow() is a third of the edge's cost; the default shape is linear
        return alk + (amax - alk) * z
    return alk + (amax - alk) * z**n_a


@njit(cache=True, error_model="numpy", inline="always")
def rhs(X, P, u_v, f_n, k_n_m, dX):
    """Right-hand side of the plant ODE at state ``X`` with valve command ``u_v`` (V); writes ``dX``.

    ``f_n - k_n_m * x`` is the external load force on the piston (N, positive towards +x, extension): a force
    disturbance ``f_n`` and a spring of stiffness ``k_n_m`` (N/m), both held over the tick (docs/plant.md#mechanics).
    """
    x = X[X_X]
    v = X[X_V]
    p0 = P[I_P0]
    pfloor = P_FLOOR_OVER_P0 * p0
    pa = max(X[X_PA], pfloor)
    pb = max(X[X_PB], pfloor)
    ta = max(X[X_TA], T_FLOOR_K)
    tb = max(X[X_TB], T_FLOOR_K)
    z = X[X_Z]
    xi = X[X_XI]
    xid = X[X_XID]

    sa = P[I_SA]
    sb = P[I_SB]
    half = 0.5 * P[I_L]
    va = P[I_V0A] + sa * (half + x)
    vb = P[I_V0B] + sb * (half - x)
    # guard against a piston driven far into a stop by a huge force
    va = max(va, 0.1 * P[I_V0A])
    vb = max(vb, 0.1 * P[I_V0B])
    dva = sa * v
    dvb = -sb * v

    # spool: 2nd order towards the commanded opening
    xi_cmd = min(1.0, max(-1.0, (u_v - P[I_U0]) / 5.0))
    wv = P[I_WV]
    dxid = wv * wv * (xi_cmd - xi) - 2.0 * P[I_ZV] * wv * xid

    amax = P[I_AMAX]
    alk = P[I_ALK]
    ol = P[I_OL]
    na = P[I_NA]
    a_pos = edge_area(xi, amax, alk, ol, na)
    a_neg = edge_area(-xi, amax, alk, ol, na)
    c1 = P[I_C1]
    b = P[I_B]
    rl = P[I_RLAM]
    ps = P[I_PS]
    ts = P[I_TS]
    m1 = edge_mass_flow(a_pos, ps, ts, pa, ta, c1, b, rl)  # supply -> A
    m2 = edge_mass_flow(a_neg, pa, ta, p0, ts, c1, b, rl)  # A -> exhaust
    m3 = edge_mass_flow(a_neg, ps, ts, pb, tb, c1, b, rl)  # supply -> B
    m4 = edge_mass_flow(a_pos, pb, tb, p0, ts, c1, b, rl)  # B -> exhaust

    # enthalpy carried in at the upstream temperature, out at the chamber temperature [kg·K/s]
    ha = (m1 * ts if m1 > 0.0 else m1 * ta) - (m2 * ta if m2 > 0.0 else m2 * ts)
    hb = (m3 * ts if m3 > 0.0 else m3 * tb) - (m4 * tb if m4 > 0.0 else m4 * ts)
    mna = m1 - m2
    mnb = m3 - m4

    tw = P[I_TW]
    perim = P[I_PERIM]
    ht = P[I_HT]
    qa = ht * (P[I_AWA] + perim * (half + x + P[I_V0A] / sa)) * (tw - ta)
    qb = ht * (P[I_AWB] + perim * (half - x + P[I_V0B] / sb)) * (tw - tb)

    gam = GAMMA
    r = R_J_KGK
    dpa = gam * r / va * ha - gam * pa * dva / va + (gam - 1.0) * qa / va
    dpb = gam * r / vb * hb - gam * pb * dvb / vb + (gam - 1.0) * qb / vb
    dta = ta * (dpa / pa + dva / va) - r * ta * ta * mna / (pa * va)
    dtb = tb * (dpb / pb + dvb / vb) - r * tb * tb * mnb / (pb * vb)

    # LuGre friction with Stribeck and direction asymmetry
    scale = 1.0 + P[I_FPC] * (pa + pb - 2.0 * p0) / 1e5
    if v >= 0.0:
        fc = P[I_FCE] * scale
        fs = P[I_FSE] * scale
    else:
        fc = P[I_FCR] * scale
        fs = P[I_FSR] * scale
    vr = v / P[I_VS]
    gv = fc + (fs - fc) * math.exp(-vr * vr)
    s0 = P[I_S0]
    if gv > 1e-9:
        dz = v - s0 * abs(v) * z / gv
    else:
        dz = v
    ff = s0 * z + P[I_S1] * dz + P[I_S2] * v

    # elastic end stops: one-sided, always back into the stroke
    fstop = 0.0
    if x > half:
        fstop = -max(0.0, P[I_KS] * (x - half) + P[I_CS] * v)
    elif x < -half:
        fstop = max(0.0, P[I_KS] * (-half - x) - P[I_CS] * v)

    m = P[I_M] * (1.0 + P[I_MVAR] * x)
    # the load joins the pneumatic force; with no load (f_n = k_n_m = 0) the sum is bit for bit the unloaded one
    fp = (pa * sa - pb * sb - p0 * (sa - sb)) + (f_n - k_n_m * x)
    acc = (fp - ff - m * P[I_G] + fstop) / m

    dX[X_X] = v
    dX[X_V] = acc
    dX[X_PA] = dpa
    dX[X_PB] = dpb
    dX[X_TA] = dta
    dX[X_TB] = dtb
    dX[X_Z] = dz
    dX[X_XI] = xid
    dX[X_XID] = dxid


@njit(cache=True, error_model="numpy")
def rk4_advance(X, P, u_v, f_n, k_n_m, n_steps, h_s, work):
    """Advance ``X`` in place by ``n_steps`` RK4 steps of ``h_s`` with the command and the load held (ZOH).

    ``f_n``, ``k_n_m``: the external load (see :func:`rhs`). ``work`` is a (5, N_STATE) scratch array so the hot
    path allocates nothing.
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    n = X.shape[0]
    pfloor = P_FLOOR_OVER_P0 * P[I_P0]
    for _ in range(n_steps):
        rhs(X, P, u_v, f_n, k_n_m, k1)
        for i in range(n):
            xt[i] = X[i] + 0.5 * h_s * k1[i]
        rhs(xt, P, u_v, f_n, k_n_m, k2)
        for i in range(n):
            xt[i] = X[i] + 0.5 * h_s * k2[i]
        rhs(xt, P, u_v, f_n, k_n_m, k3)
        for i in range(n):
            xt[i] = X[i] + h_s * k3[i]
        rhs(xt, P, u_v, f_n, k_n_m, k4)
        for i in range(n):
            X[i] += h_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        X[X_PA] = max(X[X_PA], pfloor)
        X[X_PB] = max(X[X_PB], pfloor)
        X[X_TA] = max(X[X_TA], T_FLOOR_K)
        X[X_TB] = max(X[X_TB], T_FLOOR_K)


@njit(cache=True, error_model="numpy")
def quantise(value, step):
    """Round to the nearest multiple of ``step`` (no quantisation when ``step`` is 0)."""
    if step <= 0.0:
        return value
    return math.floor(value / step + 0.5) * step


@njit(cache=True, error_model="numpy")
def advance_and_sample(W, P, u_v, n_ticks, noise, ext, k):
    """Advance the ``n_ticks`` control periods up to tick ``k`` with ``u_v`` held, then sample tick ``k``'s sensors.

    ``W`` is the workspace (state in row W_STATE, measurement ``[y_x_m, y_pa_pa, y_pb_pa]`` written to row
    W_MEAS), ``P`` the tick parameter array. ``noise[k]`` holds three standard normals (position, pa, pb). ``ext[k]``
    is the per-tick exogenous data, packed in one array because every kernel argument costs dispatch time:
    ``[E_DIST]`` the sensor disturbance (m) added to the potentiometer before quantisation at tick k, and
    ``[E_FORCE]``, ``[E_STIFF]`` the load force (N) and spring stiffness (N/m) held from tick k to tick k + 1.
    """
    X = W[W_STATE]
    n_sub = int(P[S_NSUB])
    for j in range(k - n_ticks, k):
        rk4_advance(X, P, u_v, ext[j, E_FORCE], ext[j, E_STIFF], n_sub, P[S_H], W)
    meas = W[W_MEAS]
    meas[0] = quantise(X[X_X] + P[S_XN] * noise[k, 0] + ext[k, E_DIST], P[S_XQ])
    meas[1] = quantise(X[X_PA] + P[S_PN] * noise[k, 1] + P[S_OA], P[S_PQ])
    meas[2] = quantise(X[X_PB] + P[S_PN] * noise[k, 2] + P[S_OB], P[S_PQ])


def initial_state(P: np.ndarray, x0_m: float, pb0_over_ps: float) -> np.ndarray:
    """At rest at ``x0_m``, pb at p_eb, pa from the static force balance (docs/plant.md#initial-conditions)."""
    X = np.zeros(N_STATE)
    pb = pb0_over_ps * P[I_PS]
    m = P[I_M] * (1.0 + P[I_MVAR] * x0_m)
    pa = (m * P[I_G] + pb * P[I_SB] + P[I_P0] * (P[I_SA] - P[I_SB])) / P[I_SA]
    X[X_X] = x0_m
    X[X_PA] = pa
    X[X_PB] = pb
    X[X_TA] = P[I_TS]
    X[X_TB] = P[I_TS]
    return X
