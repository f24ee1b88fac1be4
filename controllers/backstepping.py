"""DRC, ARC and ARNNC of Chen, Tao & Liu (2019): one backstepping core with switches (docs/controllers.md).

The core, per tick (docs/controllers.md#tick): Han's TD velocity from the measured position; sliding surfaces s1,
s2, s3; the virtual load pressure p with its analytic partial derivatives and the calculable part of ṗ; the virtual
pressure-rate control q; and the inversion of the controller's nominal valve model (paper eq. 3,
docs/controllers.md#valve-model) from q to a valve voltage clipped to [0, 10] V. The controllers differ only by
switches:

* ``drc``   — θ̂ fixed at θ̂(0); robust feedback only.
* ``arc``   — plus Yao's discontinuous projection adaptation of θ = [1/M, offset, two pressure-rate offsets].
* ``arnnc`` — plus two RBF networks on the reference (x1r, ẋ1r), centres spread along one reference period,
  weight laws driven by κ·s1 with element-wise projection.
* ``arnnc_plus`` — ARNNC with the modifications a practitioner makes, each a switch (``ARNNC_PLUS_SWITCHES``).

The controllers see only what a real rig measures (position, two pressures). Their model is the nominal one of
docs/controllers.md#nominal-values (polytropic temperatures, ideal linear valve, b·v + Af·tanh(v/vf) friction,
nominal dead volumes), never the plant's truth. Where the paper is ambiguous the recommended reading of
docs/readings.md is the default and the alternative is a parameter (A10 κ, A12 projection, A20 heat model, A25 NN
in x̂̇2, A26 friction at ẋ1r).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from rig.controllers.base import Controller, ControllerParams, Trajectory, sinusoid_trajectory
from rig.controllers.td import td_track
from rig.physics import C1_SQRTK_S_M, GAMMA, PA_PER_BAR, R_J_KGK, flow_function

EPS_G = 1e-9

# ---- parameter array layout ------------------------------------------------------------------------------------
_PR = (
    "k1",
    "k2",
    "k3",
    "w2",
    "w3",
    "sig1",
    "sig2",
    "sig3",
    "sig4",
    "th1min",
    "th2min",
    "th3min",
    "th4min",
    "th1max",
    "th2max",
    "th3max",
    "th4max",
    "adapt",
    "nn",
    "lam_p",
    "lam_q",
    "del_p",
    "del_q",
    "kappa",
    "rbf_d",
    "norm_proj",
    "nn_in_acc",
    "f_at_ref",
    "td_r",
    "td_h0",
    "dt",
    "sa",
    "sb",
    "k",
    "sabar",
    "stroke",
    "v0a",
    "v0b",
    "ps",
    "p0",
    "tr",
    "b_crit",
    "r_lam",
    "se_max",
    "u_db",
    "fb",
    "faf",
    "fvf",
    "n_poly",
    "peb",
    "h_nom",
    "perim",
    "awa_end",
    "awb_end",
    "p_lim",
    "q_lim",
    "c1",
    "acc_src",
    "acc_clamp",
    "leak_w",
    "freeze_x",
    "freeze_sat",
    "freeze_p",
)
(
    K1,
    K2,
    K3,
    W2,
    W3,
    SIG1,
    SIG2,
    SIG3,
    SIG4,
    TH1MIN,
    TH2MIN,
    TH3MIN,
    TH4MIN,
    TH1MAX,
    TH2MAX,
    TH3MAX,
    TH4MAX,
    ADAPT,
    NN,
    LAMP,
    LAMQ,
    DELP,
    DELQ,
    KAPPA,
    RBFD,
    NORMPROJ,
    NNINACC,
    FATREF,
    TDR,
    TDH0,
    DT,
    SA,
    SB,
    KR,
    SABAR,
    STROKE,
    V0A,
    V0B,
    PS,
    P0,
    TR,
    BCRIT,
    RLAM,
    SEMAX,
    UDB,
    FB,
    FAF,
    FVF,
    NPOLY,
    PEB,
    HNOM,
    PERIM,
    AWAE,
    AWBE,
    PLIM,
    QLIM,
    C1,
    ACCSRC,
    ACCCLAMP,
    LEAKW,
    FREEZEX,
    FREEZESAT,
    FREEZEP,
) = range(len(_PR))

#: codes of ``acceleration_source`` in the parameter array (A7; docs/controllers.md#alternative-p-dot, 1)
ACC_SOURCES = ("model", "td", "reference", "zero", "model_clamped")
#: Table 2's lower bound of θ1 = 1/M, for which k2 = 1000 was designed (``k2_scaling: theta1min``)
THETA1MIN_TABLE2 = 0.41

# ---- state array layout ----------------------------------------------------------------------------------------
# (the second TD, on x̂2, runs only with acceleration_source: td)
# (the second TD, on x̂2, runs only with acceleration_source: td; ST_SAT: the last command saturated the valve)
ST_TDX, ST_TDV, ST_INIT, ST_TH1, ST_TH2, ST_TH3, ST_TH4, ST_BAD, ST_TD2X, ST_TD2V, ST_TD2INIT, ST_SAT = range(12)
N_ST = 12
# nn array rows: weights of the p-network, of the q-network, and scratch for g and ġ
NN_WP, NN_WQ, NN_G, NN_GD = range(4)

DIAG = (
    "s1_m",
    "s2_mps",
    "s3_bar",
    "p_bar",
    "q_bar_s",
    "theta1",
    "theta2",
    "theta3",
    "theta4",
    "wp_norm",
    "wq_norm",
    "nnp_mps2",
    "nnq_bar_s",
    "td_v_mps",
    "td_x_m",
    "pdot_c0_bar_s",
    "u_unclipped_v",
    "nonfinite_ticks",
    "acc_mps2",
    "p_clipped",
    "adapt_frozen",
)
(
    D_S1,
    D_S2,
    D_S3,
    D_P,
    D_Q,
    D_TH1,
    D_TH2,
    D_TH3,
    D_TH4,
    D_WPN,
    D_WQN,
    D_NNP,
    D_NNQ,
    D_TDV,
    D_TDX,
    D_PDC,
    D_U,
    D_BAD,
    D_ACC,
    D_PCLIP,
    D_FROZEN,
) = range(len(DIAG))


# ---- kernels -------------------------------------------------------------------------------------------------------
@njit(cache=True)
def kq(pu, pd, tu, c1, b, r_lam):
    """Mass-flux coefficient of paper eq. 3: C1·pu/√Tu·φ(pd/pu), 0 when the flow would run backwards (kg/(s·m²))."""
    if pu <= pd or pu <= 0.0:
        return 0.0
    return c1 * pu / math.sqrt(tu) * flow_function(pd / pu, b, r_lam)


@njit(cache=True)
def valve_gains(pa, pb, va, vb, ta, tb, pr):
    """Gp, Gm (bar/s per m² of effective area) for charging A (u > 5) or B (u < 5): docs/controllers.md#valve-model."""
    c = GAMMA * R_J_KGK / PA_PER_BAR
    c1 = pr[C1]
    b = pr[BCRIT]
    rl = pr[RLAM]
    ps = pr[PS]
    p0 = pr[P0]
    tr = pr[TR]
    k = pr[KR]
    gp = c * (tr * kq(ps, pa, tr, c1, b, rl) / va + k * tb * kq(pb, p0, tb, c1, b, rl) / vb)
    gm = c * (ta * kq(pa, p0, ta, c1, b, rl) / va + k * tr * kq(ps, pb, tr, c1, b, rl) / vb)
    return gp, gm


@njit(cache=True)
def valve_q_of_u(u, gp, gm, pr):
    """Nominal pressure-rate control (bar/s) a command u (V) produces (docs/controllers.md#valve-model)."""
    udb = pr[UDB]
    s = pr[SEMAX] * min(1.0, max(0.0, (abs(u - 5.0) - udb) / (5.0 - udb)))
    return s * gp if u >= 5.0 else -s * gm


@njit(cache=True)
def valve_u_of_q(q, gp, gm, pr):
    """Inversion of :func:`valve_q_of_u`: the command (V, in [0, 10]) for a desired q (bar/s)."""
    udb = pr[UDB]
    if q >= 0.0:
        sd = q / max(gp, EPS_G)
        u = 5.0 + udb + (5.0 - udb) * min(sd / pr[SEMAX], 1.0)
    else:
        sd = -q / max(gm, EPS_G)
        u = 5.0 - udb - (5.0 - udb) * min(sd / pr[SEMAX], 1.0)
    return min(10.0, max(0.0, u))


@njit(cache=True)
def valve_u_unsaturated(q, gp, gm, pr):
    """The command (V) the inversion asks for before the valve's full opening and [0, 10] V limit it: beyond
    [0, 10] when the valve cannot deliver q (the diagnostic ``u_unclipped_v``)."""
    udb = pr[UDB]
    if q >= 0.0:
        return 5.0 + udb + (5.0 - udb) * (q / max(gp, EPS_G)) / pr[SEMAX]
    return 5.0 - udb - (5.0 - udb) * (-q / max(gm, EPS_G)) / pr[SEMAX]


@njit(cache=True)
def friction(x2, v1r, pr):
    """Nominal friction F (N, incl. the p0 rod-area force) and dF/dx2 (A26; option: Coulomb term at ẋ1r)."""
    vf = pr[FVF]
    base = pr[FB] * x2 + pr[P0] * (pr[SA] - pr[SB])
    if pr[FATREF] != 0.0:
        return base + pr[FAF] * math.tanh(v1r / vf), pr[FB]
    th = math.tanh(x2 / vf)
    return base + pr[FAF] * th, pr[FB] + pr[FAF] / vf * (1.0 - th * th)


@njit(cache=True)
def virtual_p(x1, x2, x1r, v1r, a1r, th1, th2, nnp, pr):
    """The virtual load pressure p (bar) and N for a state, reference and estimates (docs/controllers.md)."""
    k1 = pr[K1]
    s1 = x1 - x1r
    s2 = x2 - v1r + k1 * s1
    ar = a1r - k1 * (x2 - v1r)
    f, _ = friction(x2, v1r, pr)
    n = ar - th2 - nnp
    sab = pr[SABAR]
    return n / (th1 * sab) + f / sab - pr[K2] * s2 / (pr[TH1MIN] * sab), n


@njit(cache=True)
def p_partials(x2, v1r, a1r, j1r, th1, n, pr):
    """Analytic ∂p/∂x1, ∂p/∂x2, ∂p/∂t (explicit), ∂p/∂θ̂1, ∂p/∂θ̂2, bar per SI unit.

    docs/controllers.md#pressure-layer
    """
    k1 = pr[K1]
    k2 = pr[K2]
    sab = pr[SABAR]
    t1m = pr[TH1MIN]
    _, fd = friction(x2, v1r, pr)
    dpx1 = -k1 * k2 / (t1m * sab)
    dpx2 = -k1 / (th1 * sab) + fd / sab - k2 / (t1m * sab)
    dpt = (j1r + k1 * a1r) / (th1 * sab) + k2 * (a1r + k1 * v1r) / (t1m * sab)
    if pr[FATREF] != 0.0:
        th = math.tanh(v1r / pr[FVF])
        dpt += pr[FAF] / pr[FVF] * (1.0 - th * th) * a1r / sab  # d/dt of the Coulomb term at ẋ1r
    dpth1 = -n / (th1 * th1 * sab)
    dpth2 = -1.0 / (th1 * sab)
    return dpx1, dpx2, dpt, dpth1, dpth2


@njit(cache=True)
def rbf(x1r, v1r, a1r, centres, d, g, gd):
    """Gaussian RBF outputs g_j and their time derivatives ġ_j along the reference, in place.

    docs/controllers.md#rbf-networks
    """
    inv = 1.0 / (d * d)
    for j in range(centres.shape[0]):
        e1 = x1r - centres[j, 0]
        e2 = v1r - centres[j, 1]
        gj = math.exp(-0.5 * (e1 * e1 + e2 * e2) * inv)
        g[j] = gj
        gd[j] = -gj * (e1 * v1r + e2 * a1r) * inv


@njit(cache=True)
def project(theta, rate, lo, hi):
    """Yao's discontinuous projection: the rate, zeroed where it would push an estimate out of [lo, hi]."""
    if theta >= hi and rate > 0.0:
        return 0.0
    if theta <= lo and rate < 0.0:
        return 0.0
    return rate


@njit(cache=True)
def _dot(a, b):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit(cache=True)
def bs_step(st, pr, meas, ref, centres, nn, diag):
    """One tick of the backstepping core; updates ``st``, ``nn`` and ``diag`` in place; returns u (V) in [0, 10]."""
    dt = pr[DT]
    y = meas[0]
    sab = pr[SABAR]
    k = pr[KR]
    p0 = pr[P0]
    pfloor = 0.2 * p0
    ypa = max(meas[1], pfloor)
    ypb = max(meas[2], pfloor)
    x1r = ref[0]
    v1r = ref[1]
    a1r = ref[2]
    j1r = ref[3]
    # 1 TD velocity (its position output lags, so s1 uses the raw measurement); st[0:3] is the TD's state
    x2 = td_track(st, y, pr[TDR], pr[TDH0], dt)
    # 3 sliding surfaces
    k1 = pr[K1]
    s1 = y - x1r
    s2 = (x2 - v1r) + k1 * s1
    ar = a1r - k1 * (x2 - v1r)
    # 4 nominal volumes, polytropic temperatures and heat flows
    half = 0.5 * pr[STROKE]
    va = max(pr[V0A] + pr[SA] * (half + y), 0.2 * pr[V0A])
    vb = max(pr[V0B] + pr[SB] * (half - y), 0.2 * pr[V0B])
    expo = (pr[NPOLY] - 1.0) / pr[NPOLY]
    tr = pr[TR]
    ta = tr * (ypa / pr[PEB]) ** expo
    tb = tr * (ypb / pr[PEB]) ** expo
    qa = 0.0
    qb = 0.0
    if pr[HNOM] > 0.0:
        qa = pr[HNOM] * (pr[AWAE] + pr[PERIM] * (half + y + pr[V0A] / pr[SA])) * (tr - ta)
        qb = pr[HNOM] * (pr[AWBE] + pr[PERIM] * (half - y + pr[V0B] / pr[SB])) * (tr - tb)
    x3 = ypa / PA_PER_BAR
    x4 = ypb / PA_PER_BAR
    pl = x3 - k * x4
    th1 = max(st[ST_TH1], pr[TH1MIN])
    th2 = st[ST_TH2]
    th3 = st[ST_TH3]
    th4 = st[ST_TH4]
    # 5 networks on the reference
    use_nn = pr[NN] != 0.0
    wp = nn[NN_WP]
    wq = nn[NN_WQ]
    g = nn[NN_G]
    gd = nn[NN_GD]
    nnp = 0.0
    nnq = 0.0
    if use_nn:
        rbf(x1r, v1r, a1r, centres, pr[RBFD], g, gd)
        nnp = _dot(wp, g)
        nnq = _dot(wq, g)
    # 6 virtual control p and s3
    f, _ = friction(x2, v1r, pr)
    p, n = virtual_p(y, x2, x1r, v1r, a1r, th1, th2, nnp, pr)
    plim = pr[PLIM]
    clipped = p > plim or p < -plim
    if clipped:
        p = plim if p > 0.0 else -plim
    s3 = pl - p
    # 7 partials and regressors. A clipped p is a constant: its time derivative is zero, so the partials (and with
    # them the calculable ṗ, the acceleration term and the NN's ṗ term) vanish while the guard holds it.
    if clipped:
        dpx1 = 0.0
        dpx2 = 0.0
        dpt = 0.0
        dpth1 = 0.0
        dpth2 = 0.0
    else:
        dpx1, dpx2, dpt, dpth1, dpth2 = p_partials(x2, v1r, a1r, j1r, th1, n, pr)
    fpl = sab * pl - f
    acc_model = th1 * fpl + th2  # x̂̇2, the model acceleration
    psi2_1 = (ar - th2) / th1
    psi3_1 = (pr[W2] / pr[W3]) * sab * s2
    psi3_2 = 0.0
    src = pr[ACCSRC]
    acc = acc_model
    acc_term = 0.0
    if src == 0.0:
        # the paper's (Yao's) split: ∂p/∂x2·x̂̇2 is carried by θ̂ through the regressor's acceleration entries
        psi3_1 -= dpx2 * fpl
        psi3_2 = -dpx2
    else:
        # another acceleration source: ∂p/∂x2·a enters ṗc directly and ψ3 has no acceleration entries, so θ̂1
        # and θ̂2 no longer adapt on s3 through it (docs/readings.md#a7)
        if src == 1.0:
            acc = td_track(st[ST_TD2X : ST_TD2INIT + 1], x2, pr[TDR], pr[TDH0], dt)
        elif src == 2.0:
            acc = a1r
        elif src == 3.0:
            acc = 0.0
        else:
            c = pr[ACCCLAMP]
            acc = min(a1r + c, max(a1r - c, acc_model))
        acc_term = dpx2 * acc
    # 8 adaptation rates (projection), ARC/ARNNC; arnnc_plus may hold them (freeze) or add leakage
    frozen = False
    if pr[FREEZEX] > 0.0 and abs(y) >= half - pr[FREEZEX]:
        frozen = True  # on (or within the margin of) a cushion: the error there is the stop's, not the model's
    if pr[FREEZESAT] != 0.0 and st[ST_SAT] != 0.0:
        frozen = True  # the valve could not deliver last tick's q: adapting on that error winds the estimates up
    fpm = pr[FREEZEP]
    if fpm > 0.0 and (min(ypa, ypb) <= p0 + fpm or max(ypa, ypb) >= pr[PS] - fpm):
        frozen = True  # a chamber at atmosphere or supply: the valve has no authority left in that direction
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    r4 = 0.0
    if pr[ADAPT] != 0.0 and not frozen:
        w2 = pr[W2]
        w3 = pr[W3]
        t1 = pr[SIG1] * (w2 * psi2_1 * s2 + w3 * psi3_1 * s3)
        t2 = pr[SIG2] * (w2 * s2 + w3 * psi3_2 * s3)
        t3 = pr[SIG3] * (w3 * s3)
        t4 = pr[SIG4] * (w3 * (-k) * s3)
        r1 = project(st[ST_TH1], t1, pr[TH1MIN], pr[TH1MAX])
        r2 = project(st[ST_TH2], t2, pr[TH2MIN], pr[TH2MAX])
        r3 = project(st[ST_TH3], t3, pr[TH3MIN], pr[TH3MAX])
        r4 = project(st[ST_TH4], t4, pr[TH4MIN], pr[TH4MAX])
    # 9 calculable part of p-dot (the same tick's rates; NN: -(Ẇp·g + Wp·ġ)/(θ̂1·S̄a))
    pdc0 = dpx1 * x2 + dpt + dpth1 * r1 + dpth2 * r2
    ks1 = pr[KAPPA] * s1
    learn = use_nn and not frozen
    lw = pr[LEAKW]  # σ-modification of the weights
    if use_nn:
        lp = pr[LAMP]
        dp = pr[DELP]
        norm_proj = pr[NORMPROJ] != 0.0
        scale = 1.0
        if learn and norm_proj:
            # the ball projection rescales the Euler step: find the scale first so that ṗc0 uses the rate the
            # weights really move at
            ss = 0.0
            for j in range(g.shape[0]):
                rate = lp * g[j] * ks1
                if lw != 0.0:
                    rate -= lw * wp[j]
                wn = wp[j] + dt * rate
                ss += wn * wn
            nrm = math.sqrt(ss)
            if nrm > dp:
                scale = dp / nrm
        acc_nn = 0.0
        for j in range(g.shape[0]):
            rate = 0.0
            if learn:
                rate = lp * g[j] * ks1
                if lw != 0.0:
                    rate -= lw * wp[j]
                if not norm_proj:
                    rate = project(wp[j], rate, -dp, dp)
                elif scale != 1.0:
                    rate = (scale * (wp[j] + dt * rate) - wp[j]) / dt
            if clipped:
                gd[j] = rate  # p is held: its NN term does not move it
                continue
            acc_nn += rate * g[j] + wp[j] * gd[j]
            gd[j] = rate  # ġ is spent: keep Ẇp here for the update below
        pdc0 += -acc_nn / (th1 * sab)
    # 10 q
    gam = GAMMA
    qr = (
        gam * pr[SA] * x2 * x3 / va
        + k * gam * pr[SB] * x2 * x4 / vb
        - (gam - 1.0) * qa / (PA_PER_BAR * va)
        + k * (gam - 1.0) * qb / (PA_PER_BAR * vb)
        + pdc0
    )
    psi3_th = th1 * psi3_1 + th2 * psi3_2 + th3 - k * th4
    q = qr - psi3_th - pr[K3] * s3 - nnq
    if src != 0.0:
        q += acc_term
    elif use_nn and pr[NNINACC] != 0.0:
        q += dpx2 * nnp  # A25 option: x̂̇2 includes the network's acceleration estimate
        acc += nnp
    qlim = pr[QLIM]
    bad = not math.isfinite(q)  # before the clamp: min/max would turn a NaN into a full-scale command
    q_sat = q >= qlim or q <= -qlim
    q = min(qlim, max(-qlim, q))
    # 11 valve inversion through the nominal model
    gp, gm = valve_gains(ypa, ypb, va, vb, ta, tb, pr)
    u = valve_u_of_q(q, gp, gm, pr)
    u_want = valve_u_unsaturated(q, gp, gm, pr)
    limited = u_want >= 10.0 or u_want <= 0.0
    st[ST_SAT] = 1.0 if (q_sat or limited) else 0.0
    if bad or not math.isfinite(u):
        # a numerical failure is a fault, not a command: hand it to the loop, whose interlock stops the run in
        # the safe state (never hide it behind a plausible voltage)
        st[ST_BAD] += 1.0
        u = math.nan
        u_want = math.nan
    elif not limited:
        u_want = u  # within the valve's range the inversion's command is u itself
    # 12 updates
    if pr[ADAPT] != 0.0 and not frozen:
        st[ST_TH1] = min(pr[TH1MAX], max(pr[TH1MIN], st[ST_TH1] + dt * r1))
        st[ST_TH2] = min(pr[TH2MAX], max(pr[TH2MIN], st[ST_TH2] + dt * r2))
        st[ST_TH3] = min(pr[TH3MAX], max(pr[TH3MIN], st[ST_TH3] + dt * r3))
        st[ST_TH4] = min(pr[TH4MAX], max(pr[TH4MIN], st[ST_TH4] + dt * r4))
    wpn = 0.0
    wqn = 0.0
    if use_nn:
        lq = pr[LAMQ]
        dp = pr[DELP]
        dq = pr[DELQ]
        if not frozen:
            for j in range(g.shape[0]):
                rq = lq * g[j] * ks1
                if lw != 0.0:
                    rq -= lw * wq[j]
                if pr[NORMPROJ] == 0.0:
                    rq = project(wq[j], rq, -dq, dq)
                    wp[j] = min(dp, max(-dp, wp[j] + dt * gd[j]))
                    wq[j] = min(dq, max(-dq, wq[j] + dt * rq))
                else:
                    wp[j] = wp[j] + dt * gd[j]
                    wq[j] = wq[j] + dt * rq
            if pr[NORMPROJ] != 0.0:  # A12 alternative: project onto the norm ball ‖W‖ <= δ
                npn = math.sqrt(_dot(wp, wp))
                nqn = math.sqrt(_dot(wq, wq))
                if npn > dp:
                    for j in range(g.shape[0]):
                        wp[j] *= dp / npn
                if nqn > dq:
                    for j in range(g.shape[0]):
                        wq[j] *= dq / nqn
        wpn = math.sqrt(_dot(wp, wp))
        wqn = math.sqrt(_dot(wq, wq))
    diag[D_S1] = s1
    diag[D_S2] = s2
    diag[D_S3] = s3
    diag[D_P] = p
    diag[D_Q] = q
    diag[D_TH1] = st[ST_TH1]
    diag[D_TH2] = st[ST_TH2]
    diag[D_TH3] = st[ST_TH3]
    diag[D_TH4] = st[ST_TH4]
    diag[D_WPN] = wpn
    diag[D_WQN] = wqn
    diag[D_NNP] = nnp
    diag[D_NNQ] = nnq
    diag[D_TDV] = x2
    diag[D_TDX] = st[ST_TDX]
    diag[D_PDC] = pdc0
    diag[D_U] = u_want
    diag[D_BAD] = st[ST_BAD]
    diag[D_ACC] = acc
    diag[D_PCLIP] = 1.0 if clipped else 0.0
    diag[D_FROZEN] = 1.0 if frozen else 0.0
    return u


# ---- parameters ----------------------------------------------------------------------------------------------------
def _vec4(default):
    return Field(default=list(default), min_length=4, max_length=4)


class BacksteppingParams(ControllerParams):
    """Gains and bounds of Table 2 [P], the controller's nominal model (docs/controllers.md#nominal-values) and the
    readings of docs/readings.md as options."""

    # Table 2
    theta0: list[float] = _vec4([0.66, -9.8, 0.0, 0.0])
    theta_min: list[float] = _vec4([0.41, -10.5, -7.5, -7.5])
    theta_max: list[float] = _vec4([0.91, 10.5, 7.5, 7.5])
    k1_per_s: float = Field(25.0, gt=0.0, le=1e4)
    k2: float = Field(1000.0, gt=0.0, le=1e6)
    k3_per_s: float = Field(100.0, gt=0.0, le=1e6)
    w2: float = Field(1.0, gt=0.0, le=1e6)
    w3: float = Field(1.0, gt=0.0, le=1e6)
    sigma: list[float] = Field(
        default=[0.015, 5.0, 150.0, 150.0],
        min_length=4,
        max_length=4,
        description="adaptation rates Σ (diagonal); all zero = no adaptation",
    )
    neurons: int = Field(48, ge=1, le=1000)
    rbf_width: float = Field(0.015, gt=0.0, le=10.0, description="d, in SI (m and m/s; A11)")
    lambda_p: float = Field(0.5, ge=0.0, le=1e6)
    lambda_q: float = Field(50.0, ge=0.0, le=1e6)
    delta_p: float = Field(0.35, ge=0.0, le=1e6, description="weight bound of the p-network (element-wise, A12)")
    delta_q: float = Field(30.0, ge=0.0, le=1e6)
    kappa: float = Field(1000.0, gt=0.0, le=1e6, description="s1 scale in the weight laws: 1000 = mm (A10)")
    # the readings of docs/readings.md, as options
    weight_projection: Literal["element", "norm"] = Field("element", description="A12")
    nn_in_acceleration: bool = Field(False, description="A25: add Ŵpᵀg to the model acceleration x̂̇2")
    friction_at_reference: bool = Field(
        False, description="A26 (docs/controllers.md#alternative-p-dot, 3): Coulomb term at ẋ1r, F' = b"
    )
    heat_model: Literal["nominal", "none"] = Field("nominal", description="A20: Q = h·Aw·(Tr − T) or 0")
    acceleration_source: Literal["model", "td", "reference", "zero", "model_clamped"] = Field(
        "model",
        description="A7 (docs/controllers.md#alternative-p-dot, 1): the acceleration in the calculable ṗ. model: "
        "x̂̇2 = θ̂1(S̄a·PL − F) + θ̂2, carried by θ̂ through ψ3 (the paper's); td: a second TD on x̂2; "
        "reference: ẍ1r; zero; model_clamped: x̂̇2 clipped to ẍ1r ± acceleration_clamp_mps2. "
        "Every source but model enters ṗc directly and drops the acceleration entries of ψ3 (docs/readings.md#a7)",
    )
    acceleration_clamp_mps2: float = Field(
        2.0, gt=0.0, le=1e4, description="half-width of the band around ẍ1r for acceleration_source: model_clamped"
    )
    declared_payload_kg: float = Field(
        0.0,
        ge=0.0,
        le=1000.0,
        description="the payload the test declares bolted on (kg; set by the profile, never read from the plant): "
        "θ1 = 1/M of θ0, theta_min and theta_max become 1/(1/θ1 + payload)",
    )
    k2_scaling: Literal["none", "theta1min"] = Field(
        "none",
        description="none: k2 as given; theta1min: k2 was designed for Table 2's θ1min = 0.41, so the robust gain "
        "k2/θ1min is kept when the θ1 bound moves (theta_min or declared_payload_kg)",
    )
    rbf_centres: Literal["auto", "time", "arc_length"] = Field(
        "auto", description="even in time (sinusoid) or in arc length (step); auto picks by reference kind"
    )
    # TD (A24)
    td_r_mps2: float = Field(100.0, gt=0.0, le=1e6)
    td_h0_s: float = Field(
        0.01,
        gt=0.0,
        le=1.0,
        description="A24: 0.01 s, not the usual reading's 0.03 s (docs/readings.md#td-filter-factor)",
    )
    # nominal model (docs/controllers.md#nominal-values)
    bore_m: float = Field(0.063, gt=0.0, le=0.5)
    rod_m: float = Field(0.020, gt=0.0, le=0.5)
    stroke_m: float = Field(0.2, gt=0.0, le=5.0)
    v0a_m3: float = Field(2.5e-5, gt=0.0, le=1e-2)
    v0b_m3: float = Field(2.5e-5, gt=0.0, le=1e-2)
    ps_pa: float = Field(6.0e5, gt=1.2e5, le=1.2e6)
    p0_pa: float = Field(1.013e5, gt=1e4, le=2e5)
    t_supply_k: float = Field(293.15, gt=150.0, le=500.0)
    b_crit: float = Field(0.528, gt=0.05, lt=0.95)
    r_lam: float = Field(0.999, gt=0.95, lt=1.0)
    se_max_m2: float = Field(22e-6, gt=0.0, le=1e-3)
    u_db_v: float = Field(0.0, ge=0.0, lt=5.0, description="valve deadband in the inversion (A19)")
    friction_b_ns_m: float = Field(50.0, ge=0.0, le=1e5)
    friction_af_n: float = Field(35.0, ge=0.0, le=1e5)
    friction_vf_mps: float = Field(0.01, gt=0.0, le=10.0)
    n_polytropic: float = Field(1.35, ge=1.0, le=1.67)
    peb_over_ps: float = Field(0.8077, gt=0.0, le=1.0)
    h_nom_w_m2k: float = Field(30.0, ge=0.0, le=1e4)
    p_limit_bar: float = Field(5.0, gt=0.0, le=100.0)
    q_limit_bar_s: float = Field(500.0, gt=0.0, le=1e6)

    @model_validator(mode="after")
    def _bounds(self):
        for i in range(4):
            if not self.theta_min[i] <= self.theta0[i] <= self.theta_max[i]:
                raise ValueError(
                    f"theta0[{i}] ({self.theta0[i]}) must lie in [theta_min, theta_max] = "
                    f"[{self.theta_min[i]}, {self.theta_max[i]}]"
                )
        if self.theta_min[0] <= 0:
            raise ValueError("theta_min[0] (the lower bound of 1/M) must be > 0")
        if any(s < 0 for s in self.sigma):
            raise ValueError("sigma entries must be >= 0")
        if self.rod_m >= self.bore_m:
            raise ValueError("rod_m must be smaller than bore_m")
        if self.nn_in_acceleration and self.acceleration_source != "model":
            raise ValueError(
                "nn_in_acceleration adds the network's estimate to the model acceleration: it needs "
                f"acceleration_source: model, got {self.acceleration_source}"
            )
        return self

    def theta_design(self) -> tuple[list[float], list[float], list[float]]:
        """θ̂(0), θmin, θmax as the kernel uses them: with a declared payload, the θ1 = 1/M entries describe the
        cylinder plus the payload, 1/(1/θ1 + m). Without one they are the fields, bit for bit."""
        t0, lo, hi = list(self.theta0), list(self.theta_min), list(self.theta_max)
        m = self.declared_payload_kg
        if m > 0.0:
            t0[0], lo[0], hi[0] = (1.0 / (1.0 / v + m) for v in (t0[0], lo[0], hi[0]))
        return t0, lo, hi

    def k2_design(self) -> float:
        """k2 as the kernel uses it (``k2_scaling``)."""
        if self.k2_scaling == "theta1min":
            return self.k2 * (self.theta_design()[1][0] / THETA1MIN_TABLE2)
        return self.k2


def pack_params(p: BacksteppingParams, dt_s: float, adapt: bool, use_nn: bool) -> np.ndarray:
    """The float64 parameter array of :func:`bs_step` (layout ``_PR``)."""
    sa = math.pi * p.bore_m**2 / 4
    sb = math.pi * (p.bore_m**2 - p.rod_m**2) / 4
    t0, lo, hi = p.theta_design()
    k1, k3 = p.k1_per_s, p.k3_per_s
    if getattr(p, "gain_schedule", "none") == "mass":
        # the pneumatic spring's natural frequency falls as 1/√M: keep the loops at the same fraction of it
        f = math.sqrt(t0[0] / p.theta0[0]) if p.declared_payload_kg > 0.0 else 1.0
        k1, k3 = k1 * f, k3 * f
    v = {
        "k1": k1,
        "k2": p.k2_design(),
        "k3": k3,
        "w2": p.w2,
        "w3": p.w3,
        "sig1": p.sigma[0],
        "sig2": p.sigma[1],
        "sig3": p.sigma[2],
        "sig4": p.sigma[3],
        "th1min": lo[0],
        "th2min": lo[1],
        "th3min": lo[2],
        "th4min": lo[3],
        "th1max": hi[0],
        "th2max": hi[1],
        "th3max": hi[2],
        "th4max": hi[3],
        "adapt": float(adapt),
        "nn": float(use_nn),
        "lam_p": p.lambda_p,
        "lam_q": p.lambda_q,
        "del_p": p.delta_p,
        "del_q": p.delta_q,
        "kappa": p.kappa,
        "rbf_d": p.rbf_width,
        "norm_proj": float(p.weight_projection == "norm"),
        "nn_in_acc": float(p.nn_in_acceleration),
        "f_at_ref": float(p.friction_at_reference),
        "td_r": p.td_r_mps2,
        "td_h0": p.td_h0_s,
        "dt": dt_s,
        "sa": sa,
        "sb": sb,
        "k": sb / sa,
        "sabar": sa * PA_PER_BAR,
        "stroke": p.stroke_m,
        "v0a": p.v0a_m3,
        "v0b": p.v0b_m3,
        "ps": p.ps_pa,
        "p0": p.p0_pa,
        "tr": p.t_supply_k,
        "b_crit": p.b_crit,
        "r_lam": p.r_lam,
        "se_max": p.se_max_m2,
        "u_db": p.u_db_v,
        "fb": p.friction_b_ns_m,
        "faf": p.friction_af_n,
        "fvf": p.friction_vf_mps,
        "n_poly": p.n_polytropic,
        "peb": p.peb_over_ps * p.ps_pa,
        "h_nom": p.h_nom_w_m2k if p.heat_model == "nominal" else 0.0,
        "perim": math.pi * p.bore_m,
        "awa_end": 2 * sa,
        "awb_end": 2 * sb,
        "p_lim": p.p_limit_bar,
        "q_lim": p.q_limit_bar_s,
        "c1": C1_SQRTK_S_M,
        "acc_src": float(ACC_SOURCES.index(p.acceleration_source)),
        "acc_clamp": p.acceleration_clamp_mps2,
        # arnnc_plus's modifications; absent (0: off) for the paper's controllers
        "leak_w": getattr(p, "w_leakage_per_s", 0.0),
        "freeze_x": getattr(p, "freeze_margin_m", 0.0),
        "freeze_sat": float(getattr(p, "freeze_on_saturation", False)),
        "freeze_p": getattr(p, "freeze_pressure_margin_pa", 0.0),
    }
    return np.array([float(v[name]) for name in _PR])


def rbf_centres(trajectory: Trajectory | None, n: int, mode: str = "auto") -> np.ndarray:
    """``n`` RBF centres (x1r, ẋ1r) spread evenly along one period of the reference, shape (n, 2).

    ``time``: at equal time steps; ``arc_length``: at equal distances along the (x1r, ẋ1r) curve, so that a step
    reference's long plateaus do not take every centre (docs/controllers.md#rbf-networks). An aperiodic reference
    spreads them over the whole run.
    """
    if trajectory is None:
        return np.zeros((n, 2))
    span = trajectory.span_s
    if mode == "auto":
        mode = "time" if trajectory.kind == "sinusoid" else "arc_length"
    if mode == "time":
        t = np.arange(n) * span / n
        return np.ascontiguousarray(trajectory.sample(t)[:, :2])
    t = np.linspace(0.0, span, 200_001)
    r = trajectory.sample(t)[:, :2]
    seg = np.hypot(np.diff(r[:, 0]), np.diff(r[:, 1]))
    s = np.concatenate(([0.0], np.cumsum(seg)))
    targets = np.arange(n) * s[-1] / n
    idx = np.searchsorted(s, targets, side="left").clip(0, len(s) - 1)
    return np.ascontiguousarray(r[idx])


# ---- controllers -----------------------------------------------------------------------------------------------------
class _Backstepping(Controller):
    adapt: ClassVar[bool] = False
    use_nn: ClassVar[bool] = False
    Params = BacksteppingParams
    diagnostic_names = DIAG

    def __init__(self, params: BacksteppingParams, period_s: float, trajectory: Trajectory | None = None) -> None:
        super().__init__(params, period_s, trajectory)
        self._pr = pack_params(params, self.period_s, self.adapt, self.use_nn)
        n = params.neurons
        self.centres = rbf_centres(trajectory, n, params.rbf_centres) if self.use_nn else np.zeros((n, 2))
        self._nn = np.zeros((4, n))
        self._st = np.zeros(N_ST)
        self._diag = np.zeros(len(DIAG))
        self.reset()

    def reset(self) -> None:
        self._st[:] = 0.0
        self._st[ST_TH1 : ST_TH4 + 1] = self.params.theta_design()[0]
        self._nn[:] = 0.0
        self._diag[:] = 0.0

    def step(self, t_s: float, meas: np.ndarray, ref: np.ndarray) -> float:
        return bs_step(self._st, self._pr, meas, ref, self.centres, self._nn, self._diag)

    def diagnostics(self) -> np.ndarray:
        return self._diag

    # learned state, for warm starts ----------------------------------------------------------------------------------
    def learned_state(self) -> dict[str, Any] | None:
        """θ̂ and the network weights now, with what they depend on (None for DRC: it learns nothing)."""
        if not self.adapt:
            return None
        return {
            "controller": self.name,
            "theta": self._st[ST_TH1 : ST_TH4 + 1].tolist(),
            "neurons": self.params.neurons,
            "wp": self._nn[NN_WP].tolist(),
            "wq": self._nn[NN_WQ].tolist(),
            "centres": self.centres.tolist() if self.use_nn else None,
        }

    def load_learned_state(self, state: dict[str, Any]) -> None:
        """Start from an earlier run's θ̂ (and weights); raises ValueError if they do not fit this controller."""
        theta = np.asarray(state.get("theta", []), dtype=float)
        if theta.shape != (4,) or not np.all(np.isfinite(theta)):
            raise ValueError("its theta is not four finite numbers")
        _, lo, hi = self.params.theta_design()
        self._st[ST_TH1 : ST_TH4 + 1] = np.clip(theta, lo, hi)
        if self.use_nn:
            wp = np.asarray(state.get("wp") or [], dtype=float)
            wq = np.asarray(state.get("wq") or [], dtype=float)
            n = self.params.neurons
            if wp.shape != (n,) or wq.shape != (n,):
                raise ValueError(f"it has {len(wp)} neurons, this controller {n}")
            c = state.get("centres")
            if c is None or not np.allclose(np.asarray(c), self.centres, atol=1e-9):
                raise ValueError("its RBF centres differ (a different reference trajectory)")
            self._nn[NN_WP] = np.clip(wp, -self.params.delta_p, self.params.delta_p)
            self._nn[NN_WQ] = np.clip(wq, -self.params.delta_q, self.params.delta_q)

    @classmethod
    def warm_up(cls) -> None:
        c = cls(cls.Params(), 1e-3, sinusoid_trajectory())
        c.step(0.0, np.array([-0.09, 4.6e5, 4.9e5]), np.array([-0.09, 0.0, 0.2, 0.0]))


class DRC(_Backstepping):
    name = "drc"
    description = "deterministic robust control: the backstepping core with θ̂ fixed (paper's baseline 1)"


class ARC(_Backstepping):
    name = "arc"
    description = "adaptive robust control: DRC plus projection adaptation of θ (paper's baseline 2)"
    adapt = True


class ARNNC(_Backstepping):
    name = "arnnc"
    description = "adaptive robust neural network control: ARC plus two 48-neuron RBF networks (the paper's)"
    adapt = True
    use_nn = True


#: arnnc_plus's modifications: name -> (the fields it sets, their values with the modification switched off, i.e.
#: arnnc's defaults). docs/controllers.md#arnnc_plus says why each is there; readings.md measures each.
ARNNC_PLUS_SWITCHES: dict[str, dict[str, Any]] = {
    "stiff_position_loop": {"k1_per_s": 25.0},
    "stiff_pressure_loop": {"k3_per_s": 100.0},
    "fast_td": {"td_h0_s": 0.01},
    "gain_schedule": {"gain_schedule": "none"},
    "load_aware_bounds": {"k2_scaling": "none"},
    "valve_deadband": {"u_db_v": 0.0},
    "leakage": {"w_leakage_per_s": 0.0},
    "freeze": {"freeze_on_saturation": False, "freeze_pressure_margin_pa": 0.0, "freeze_margin_m": 0.0},
    "networks_take_offsets": {"sigma": [0.015, 5.0, 150.0, 150.0]},
}


class ARNNCPlusParams(BacksteppingParams):
    """ARNNC's parameters with the modifications of ``arnnc_plus`` switched on (docs/controllers.md#arnnc_plus).

    Each modification is a switch (:data:`ARNNC_PLUS_SWITCHES` lists the values that switch it off); with every
    switch off and no declared payload, ``arnnc_plus`` is bit-identical to ``arnnc``.
    """

    # the networks, not θ̂2..θ̂4, take the offsets (on: Σ2 = Σ3 = Σ4 = 0; off: Table 2's 5, 150, 150)
    sigma: list[float] = Field(
        default=[0.015, 0.0, 0.0, 0.0],
        min_length=4,
        max_length=4,
        description="adaptation rates Σ: θ̂2..θ̂4 adapt on s3, which the q-network creates on purpose to move the "
        "piston, so offsets learned twice drift against each other to their bounds in long or warm-started runs",
    )
    # stiffer loops with a faster velocity estimate (on: 50 / 200 / 5 ms; off: Table 2's 25 / 100 and 10 ms)
    k1_per_s: float = Field(50.0, gt=0.0, le=1e4)
    k3_per_s: float = Field(200.0, gt=0.0, le=1e6)
    td_h0_s: float = Field(0.005, gt=0.0, le=1.0, description="TD filter factor: 5 ms (arnnc: 10 ms)")
    gain_schedule: Literal["none", "mass"] = Field(
        "mass",
        description="mass: k1 and k3 scaled by √(M/(M + declared payload)), M = 1/θ1(0): the pneumatic spring's "
        "natural frequency falls as 1/√M, so the loops keep the same fraction of it",
    )
    k2_scaling: Literal["none", "theta1min"] = Field(
        "theta1min", description="load-aware θ1 bounds keep the robust gain k2/θ1min (see BacksteppingParams)"
    )
    u_db_v: float = Field(
        0.1, ge=0.0, lt=5.0, description="valve dead band jumped by the inversion (V): 2/3 of a 0.15 V overlap"
    )
    w_leakage_per_s: float = Field(
        0.02,
        ge=0.0,
        le=1e3,
        description="σ-modification of both weight laws, −σ·Ŵ (1/s; 0: off): what a disturbance taught is "
        "forgotten once it stops",
    )
    freeze_margin_m: float = Field(
        0.002, ge=0.0, le=1.0, description="hold θ̂ and Ŵ while |y| >= stroke/2 − margin, on a cushion (m; 0: off)"
    )
    freeze_pressure_margin_pa: float = Field(
        2.0e4,
        ge=0.0,
        le=2e5,
        description="hold θ̂ and Ŵ while a chamber is within this of atmosphere or supply, where the valve has no "
        "authority left (Pa; 0: off)",
    )
    freeze_on_saturation: bool = Field(
        True, description="hold θ̂ and Ŵ for the tick after the valve could not deliver q (anti-windup)"
    )

    @model_validator(mode="after")
    def _schedule(self):
        if self.gain_schedule == "mass" and self.theta0[0] <= 0:
            raise ValueError("gain_schedule: mass needs theta0[0] > 0")
        return self


class ARNNCPlus(_Backstepping):
    name = "arnnc_plus"
    description = (
        "ARNNC with a practitioner's modifications (stiffer loops, faster TD, load-aware bounds and gains, valve dead "
        "band, leakage, freeze on a cushion or saturation), each a switch"
    )
    adapt = True
    use_nn = True
    Params = ARNNCPlusParams
