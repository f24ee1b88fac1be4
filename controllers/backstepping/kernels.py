"""The backstepping core per tick as numba kernels (docs/controllers.md#tick): the TD, s1-s3, p with its analytic
partials, q, the projection, the RBF networks and the inversion of the nominal valve model.
"""

from __future__ import annotations

import math

from numba import njit

from rig.controllers.backstepping.layout import (
    ACCCLAMP,
    ACCSRC,
    ADAPT,
    AFGAM,
    AFMAX,
    AFMIN,
    AWAE,
    AWBE,
    BCRIT,
    C1,
    D_ACC,
    D_AF,
    D_BAD,
    D_FROZEN,
    D_NNP,
    D_NNQ,
    D_P,
    D_PCLIP,
    D_PDC,
    D_PS,
    D_Q,
    D_S1,
    D_S2,
    D_S3,
    D_TDV,
    D_TDX,
    D_TH1,
    D_TH2,
    D_TH3,
    D_TH4,
    D_U,
    D_WPN,
    D_WQN,
    DELP,
    DELQ,
    DT,
    EPS_G,
    FAF,
    FATREF,
    FB,
    FREEZEP,
    FREEZESAT,
    FREEZEX,
    FVF,
    HNOM,
    K1,
    K2,
    K3,
    KAPPA,
    KR,
    LAMP,
    LAMQ,
    LEAKW,
    NN,
    NN_G,
    NN_GD,
    NN_WP,
    NN_WQ,
    NNINACC,
    NORMPROJ,
    NPOLY,
    P0,
    PEB,
    PERIM,
    PLIM,
    PS,
    PSTAU,
    QLIM,
    RBFD,
    RLAM,
    SA,
    SABAR,
    SB,
    SEMAX,
    SIG1,
    SIG2,
    SIG3,
    SIG4,
    SPA,
    ST_AF,
    ST_BAD,
    ST_PS,
    ST_SAT,
    ST_TD2INIT,
    ST_TD2X,
    ST_TDX,
    ST_TH1,
    ST_TH2,
    ST_TH3,
    ST_TH4,
    ST_XI,
    STROKE,
    TDH0,
    TDR,
    TH1MAX,
    TH1MIN,
    TH2MAX,
    TH2MIN,
    TH3MAX,
    TH3MIN,
    TH4MAX,
    TH4MIN,
    TR,
    UDB,
    V0A,
    V0B,
    W2,
    W3,
)
from rig.controllers.td import td_track
from rig.core.physics import GAMMA, PA_PER_BAR, R_J_KGK, flow_function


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
    return valve_gains_ps(pa, pb, va, vb, ta, tb, pr[PS], pr)


@njit(cache=True)
def valve_gains_ps(pa, pb, va, vb, ta, tb, ps, pr):
    """:func:`valve_gains` for a supply pressure ``ps`` (Pa) other than the nominal one (arnnc_plus's estimate)."""
    c = GAMMA * R_J_KGK / PA_PER_BAR
    c1 = pr[C1]
    b = pr[BCRIT]
    rl = pr[RLAM]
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
    return friction_af(x2, v1r, pr[FAF], pr)


@njit(cache=True)
def friction_af(x2, v1r, af, pr):
    """:func:`friction` with the Coulomb amplitude ``af`` (N): the nominal one, or arnnc_plus's estimate."""
    vf = pr[FVF]
    base = pr[FB] * x2 + pr[P0] * (pr[SA] - pr[SB])
    if pr[FATREF] != 0.0:
        return base + af * math.tanh(v1r / vf), pr[FB]
    th = math.tanh(x2 / vf)
    return base + af * th, pr[FB] + af / vf * (1.0 - th * th)


@njit(cache=True)
def virtual_p(x1, x2, x1r, v1r, a1r, th1, th2, nnp, pr):
    """The virtual load pressure p (bar) and N for a state, reference and estimates (docs/controllers.md)."""
    return virtual_p_af(x1, x2, x1r, v1r, a1r, th1, th2, nnp, pr[FAF], pr)


@njit(cache=True)
def virtual_p_af(x1, x2, x1r, v1r, a1r, th1, th2, nnp, af, pr):
    """:func:`virtual_p` with the Coulomb amplitude ``af`` (N)."""
    k1 = pr[K1]
    s1 = x1 - x1r
    s2 = x2 - v1r + k1 * s1
    ar = a1r - k1 * (x2 - v1r)
    f, _ = friction_af(x2, v1r, af, pr)
    n = ar - th2 - nnp
    sab = pr[SABAR]
    return n / (th1 * sab) + f / sab - pr[K2] * s2 / (pr[TH1MIN] * sab), n


@njit(cache=True)
def p_partials(x2, v1r, a1r, j1r, th1, n, pr):
    """Analytic ∂p/∂x1, ∂p/∂x2, ∂p/∂t (explicit), ∂p/∂θ̂1, ∂p/∂θ̂2, bar per SI unit.

    docs/controllers.md#pressure-layer
    """
    return p_partials_af(x2, v1r, a1r, j1r, th1, n, pr[FAF], pr)


@njit(cache=True)
def p_partials_af(x2, v1r, a1r, j1r, th1, n, af, pr):
    """:func:`p_partials` with the Coulomb amplitude ``af`` (N)."""
    k1 = pr[K1]
    k2 = pr[K2]
    sab = pr[SABAR]
    t1m = pr[TH1MIN]
    _, fd = friction_af(x2, v1r, af, pr)
    dpx1 = -k1 * k2 / (t1m * sab)
    dpx2 = -k1 / (th1 * sab) + fd / sab - k2 / (t1m * sab)
    dpt = (j1r + k1 * a1r) / (th1 * sab) + k2 * (a1r + k1 * v1r) / (t1m * sab)
    if pr[FATREF] != 0.0:
        th = math.tanh(v1r / pr[FVF])
        dpt += af / pr[FVF] * (1.0 - th * th) * a1r / sab  # d/dt of the Coulomb term at ẋ1r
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
def supply_estimate(st, pr, ypa, ypb, dt):
    """arnnc_plus's supply pressure (Pa), updated in ``st``: the rig measures none. A four-way valve keeps the
    chambers about its centre equilibrium p_eb = (peb/ps)·ps on average (both exhaust to p0 and charge from ps through
    like edges), so the mean of the two measured pressures over a few seconds, divided by that ratio, is the supply
    the bench has (docs/controllers.md#arnnc_plus)."""
    ratio = pr[PEB] / pr[PS]
    ps = st[ST_PS] + (dt / pr[PSTAU]) * (0.5 * (ypa + ypb) / ratio - st[ST_PS])
    ps = min(2.0 * pr[PS], max(max(ypa, ypb), ps))
    st[ST_PS] = ps
    return ps


@njit(cache=True)
def friction_rate(af, pr, x2, v1r, s2, frozen):
    """arnnc_plus's friction estimate: its rate Âf' (N/s) and the regressor Sf. ṡ2 ⊃ θ1·(Âf − Af)·Sf, so
    V ⊃ θ1(Âf − Af)²/(2γ) gives Âf' = −γ·w2·Sf·s2 (the unknown θ1 > 0 cancels): moving up too fast (Sf, s2 > 0)
    means less friction than assumed."""
    sf = math.tanh((v1r if pr[FATREF] != 0.0 else x2) / pr[FVF])
    r_af = 0.0
    if pr[ADAPT] != 0.0 and not frozen:
        r_af = project(af, -pr[AFGAM] * pr[W2] * sf * s2, pr[AFMIN], pr[AFMAX])
    return r_af, sf


@njit(cache=True)
def spool_lead(st, spa, u):
    """arnnc_plus's spool-lag inversion: the command (V) for the wanted one ``u``. The spool follows the command as
    ξ' = (v − ξ)/τ, so an opening asked for now arrives late and the pressure loop loses phase; command the v that
    brings the modelled spool ξ̂ to the wanted opening at the next tick, ξ̂+ = a·ξ̂ + (1 − a)·v, a = exp(−T/τ)."""
    xi = st[ST_XI]
    v = ((u - 5.0) * 0.2 - spa * xi) / (1.0 - spa)
    v = min(1.0, max(-1.0, v))
    st[ST_XI] = spa * xi + (1.0 - spa) * v
    return 5.0 + 5.0 * v


@njit(cache=True)
def bs_step(st, pr, meas, ref, centres, nn, diag):  # noqa: C901 - a numba kernel: one tick, straight-line for speed (README)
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
    ps = pr[PS]
    peb = pr[PEB]
    if pr[PSTAU] > 0.0:
        ps = supply_estimate(st, pr, ypa, ypb, dt)
        peb = (pr[PEB] / pr[PS]) * ps
    ta = tr * (ypa / peb) ** expo
    tb = tr * (ypb / peb) ** expo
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
    # 6 virtual control p and s3 (arnnc_plus may use its estimate of the Coulomb friction)
    af_on = pr[AFGAM] > 0.0
    af = st[ST_AF] if af_on else pr[FAF]
    f, _ = friction_af(x2, v1r, af, pr)
    p, n = virtual_p_af(y, x2, x1r, v1r, a1r, th1, th2, nnp, af, pr)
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
        dpx1, dpx2, dpt, dpth1, dpth2 = p_partials_af(x2, v1r, a1r, j1r, th1, n, af, pr)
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
    if fpm > 0.0 and (min(ypa, ypb) <= p0 + fpm or max(ypa, ypb) >= ps - fpm):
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
    r_af = 0.0
    sf = 0.0
    if af_on:
        r_af, sf = friction_rate(af, pr, x2, v1r, s2, frozen)
    # 9 calculable part of p-dot (the same tick's rates; NN: -(Ẇp·g + Wp·ġ)/(θ̂1·S̄a))
    pdc0 = dpx1 * x2 + dpt + dpth1 * r1 + dpth2 * r2
    if af_on and not clipped:
        pdc0 += sf * r_af / sab  # ∂p/∂Âf·Âf'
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
    gp, gm = valve_gains_ps(ypa, ypb, va, vb, ta, tb, ps, pr)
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
    if pr[SPA] > 0.0 and not math.isnan(u):
        u = spool_lead(st, pr[SPA], u)
    # 12 updates
    if pr[ADAPT] != 0.0 and not frozen:
        st[ST_TH1] = min(pr[TH1MAX], max(pr[TH1MIN], st[ST_TH1] + dt * r1))
        st[ST_TH2] = min(pr[TH2MAX], max(pr[TH2MIN], st[ST_TH2] + dt * r2))
        st[ST_TH3] = min(pr[TH3MAX], max(pr[TH3MIN], st[ST_TH3] + dt * r3))
        st[ST_TH4] = min(pr[TH4MAX], max(pr[TH4MIN], st[ST_TH4] + dt * r4))
        if af_on:
            st[ST_AF] = min(pr[AFMAX], max(pr[AFMIN], af + dt * r_af))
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
    if diag.shape[0] > D_AF:  # arnnc_plus's estimates: the paper's controllers' arrays end before them
        diag[D_PS] = ps
        diag[D_AF] = st[ST_AF] if af_on else af
    return u
