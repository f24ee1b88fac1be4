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
) = range(len(_PR))

# ---- state array layout ----------------------------------------------------------------------------------------
ST_TDX, ST_TDV, ST_INIT, ST_TH1, ST_TH2, ST_TH3, ST_TH4, ST_BAD = range(8)
N_ST = 8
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
    p = min(pr[PLIM], max(-pr[PLIM], p))
    s3 = pl - p
    # 7 partials and regressors
    dpx1, dpx2, dpt, dpth1, dpth2 = p_partials(x2, v1r, a1r, j1r, th1, n, pr)
    fpl = sab * pl - f
    psi2_1 = (ar - th2) / th1
    psi3_1 = (pr[W2] / pr[W3]) * sab * s2 - dpx2 * fpl
    psi3_2 = -dpx2
    # 8 adaptation rates (projection), ARC/ARNNC
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    r4 = 0.0
    if pr[ADAPT] != 0.0:
        w2 = pr[W2]
        w3 = pr[W3]
        r1 = project(st[ST_TH1], pr[SIG1] * (w2 * psi2_1 * s2 + w3 * psi3_1 * s3), pr[TH1MIN], pr[TH1MAX])
        r2 = project(st[ST_TH2], pr[SIG2] * (w2 * s2 + w3 * psi3_2 * s3), pr[TH2MIN], pr[TH2MAX])
        r3 = project(st[ST_TH3], pr[SIG3] * (w3 * s3), pr[TH3MIN], pr[TH3MAX])
        r4 = project(st[ST_TH4], pr[SIG4] * (w3 * (-k) * s3), pr[TH4MIN], pr[TH4MAX])
    # 9 calculable part of p-dot (the same tick's rates; NN: -(Ẇp·g + Wp·ġ)/(θ̂1·S̄a))
    pdc0 = dpx1 * x2 + dpt + dpth1 * r1 + dpth2 * r2
    ks1 = pr[KAPPA] * s1
    if use_nn:
        lp = pr[LAMP]
        dp = pr[DELP]
        acc = 0.0
        for j in range(g.shape[0]):
            rate = lp * g[j] * ks1
            if pr[NORMPROJ] == 0.0:
                rate = project(wp[j], rate, -dp, dp)
            acc += rate * g[j] + wp[j] * gd[j]
            gd[j] = rate  # ġ is spent: keep Ẇp here for the update below
        pdc0 += -acc / (th1 * sab)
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
    if use_nn and pr[NNINACC] != 0.0:
        q += dpx2 * nnp  # A25 option: x̂̇2 includes the network's acceleration estimate
    q = min(pr[QLIM], max(-pr[QLIM], q))
    # 11 valve inversion through the nominal model
    gp, gm = valve_gains(ypa, ypb, va, vb, ta, tb, pr)
    u = valve_u_of_q(q, gp, gm, pr)
    if not math.isfinite(u):
        st[ST_BAD] += 1.0
        u = 5.0
    # 12 updates
    if pr[ADAPT] != 0.0:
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
        for j in range(g.shape[0]):
            rq = lq * g[j] * ks1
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
    diag[D_U] = u
    diag[D_BAD] = st[ST_BAD]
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
    # §11 options
    weight_projection: Literal["element", "norm"] = Field("element", description="A12")
    nn_in_acceleration: bool = Field(False, description="A25: add Ŵpᵀg to the model acceleration x̂̇2")
    friction_at_reference: bool = Field(False, description="A26 / §3.9 iii: Coulomb term at ẋ1r, F' = b")
    heat_model: Literal["nominal", "none"] = Field("nominal", description="A20: Q = h·Aw·(Tr − T) or 0")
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
        return self


def pack_params(p: BacksteppingParams, dt_s: float, adapt: bool, use_nn: bool) -> np.ndarray:
    """The float64 parameter array of :func:`bs_step` (layout ``_PR``)."""
    sa = math.pi * p.bore_m**2 / 4
    sb = math.pi * (p.bore_m**2 - p.rod_m**2) / 4
    v = {
        "k1": p.k1_per_s,
        "k2": p.k2,
        "k3": p.k3_per_s,
        "w2": p.w2,
        "w3": p.w3,
        "sig1": p.sigma[0],
        "sig2": p.sigma[1],
        "sig3": p.sigma[2],
        "sig4": p.sigma[3],
        "th1min": p.theta_min[0],
        "th2min": p.theta_min[1],
        "th3min": p.theta_min[2],
        "th4min": p.theta_min[3],
        "th1max": p.theta_max[0],
        "th2max": p.theta_max[1],
        "th3max": p.theta_max[2],
        "th4max": p.theta_max[3],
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
        self._st[ST_TH1 : ST_TH4 + 1] = self.params.theta0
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
        lo, hi = np.array(self.params.theta_min), np.array(self.params.theta_max)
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
