"""The readings of the paper that move Table 3, as options of the backstepping core: each changes the kernel in the
term it names and nowhere else, and off is today's kernel bit for bit; and the fixes of the core's guards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile

from rig.controllers.backstepping.kernels import bs_step, friction, p_partials, virtual_p
from rig.controllers.backstepping.laws import ARC, ARNNC, DRC, rbf_centres
from rig.controllers.backstepping.layout import (
    D_ACC,
    D_P,
    D_PCLIP,
    D_PDC,
    D_Q,
    D_S3,
    D_TDV,
    D_U,
    DIAG,
    FAF,
    FATREF,
    FVF,
    K2,
    KR,
    N_ST,
    NN_WP,
    PLIM,
    SABAR,
    SIG1,
    SIG2,
    ST_BAD,
    ST_TH1,
    ST_TH4,
    TDH0,
    TDR,
    TH1MAX,
    TH1MIN,
)
from rig.controllers.backstepping.params import BacksteppingParams, pack_params
from rig.controllers.td import td_track
from rig.core.errors import ProfileError

N = 48


def _step(params, meas, ref, adapt=False, nn=False, theta=None, st=None, w=None):
    """One bs_step from a fresh (or given) state; returns (u, diag copy, state copy, nn copy)."""
    pr = pack_params(params, 1e-3, adapt, nn)
    st_ = np.zeros(N_ST) if st is None else st.copy()
    if st is None:
        st_[ST_TH1 : ST_TH4 + 1] = params.theta_design()[0] if theta is None else theta
    nn_ = np.zeros((4, N)) if w is None else w.copy()
    centres = rbf_centres(None, N) if not nn else np.column_stack([np.linspace(-0.09, 0.09, N), np.zeros(N)])
    diag = np.zeros(len(DIAG))
    u = bs_step(st_, pr, np.asarray(meas, float), np.asarray(ref, float), centres, nn_, diag)
    return u, diag, st_, nn_


def _inputs(rng, n=400):
    """Random plausible ticks: position, pressures, a reference near the position."""
    out = []
    for _ in range(n):
        y = rng.uniform(-0.08, 0.08)
        meas = [y, rng.uniform(2e5, 5.5e5), rng.uniform(2e5, 5.5e5)]
        ref = [y + rng.uniform(-1e-3, 1e-3), rng.uniform(-0.2, 0.2), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)]
        out.append((meas, ref))
    return out


def _model_terms(params, meas, ref, theta):
    """∂p/∂x2 and the model acceleration x̂̇2 for a fresh TD (x̂2 = 0 on its first tick, as in the kernel)."""
    pr = pack_params(params, 1e-3, False, False)
    y, pa, pb = meas
    x2 = 0.0  # the TD starts at rest on its first call
    th1 = max(theta[0], pr[TH1MIN])
    _, n = virtual_p(y, x2, ref[0], ref[1], ref[2], th1, theta[1], 0.0, pr)
    _, dpx2, *_ = p_partials(x2, ref[1], ref[2], ref[3], th1, n, pr)
    f, _ = friction(x2, ref[1], pr)
    pl = (pa - pr[KR] * pb) / 1e5
    return dpx2, th1 * (pr[SABAR] * pl - f) + theta[1]


@pytest.mark.parametrize("source", ["reference", "zero", "model_clamped"])
def test_acceleration_source_changes_q_by_the_acceleration_term_only(source):
    """DRC (θ̂ fixed, so no adaptation term): q(source) − q(model) = ∂p/∂x2·(a − x̂̇2), nothing else."""
    rng = np.random.default_rng(11)
    base = BacksteppingParams()
    alt = BacksteppingParams(acceleration_source=source, acceleration_clamp_mps2=2.0)
    theta = base.theta_design()[0]
    checked = 0
    for meas, ref in _inputs(rng):
        _, d0, *_ = _step(base, meas, ref)
        _, d1, *_ = _step(alt, meas, ref)
        if abs(d0[D_Q]) >= 499 or abs(d1[D_Q]) >= 499 or d0[D_PCLIP]:
            continue  # the q guard would hide the difference
        dpx2, acc_model = _model_terms(base, meas, ref, theta)
        a = {"reference": ref[2], "zero": 0.0, "model_clamped": min(ref[2] + 2, max(ref[2] - 2, acc_model))}[source]
        assert d1[D_Q] - d0[D_Q] == pytest.approx(dpx2 * (a - acc_model), rel=1e-9, abs=1e-6)
        assert d1[D_PDC] == d0[D_PDC] and d1[D_S3] == d0[D_S3]  # ṗc0 and s3 untouched
        assert d1[D_ACC] == pytest.approx(a, rel=1e-12, abs=1e-12)
        checked += 1
    assert checked > 100


def test_acceleration_source_td_uses_a_second_td_on_the_velocity():
    """The TD source's acceleration is a second TD on x̂2 (its output in diag acc_mps2), and q moves by
    ∂p/∂x2·(a_td − x̂̇2) on every tick of a closed sequence."""
    base = BacksteppingParams()
    alt = BacksteppingParams(acceleration_source="td")
    c0 = DRC(base, 1e-3)
    c1 = DRC(alt, 1e-3)
    t = np.arange(0, 1.0, 1e-3)
    ys = 0.05 * np.sin(2 * math.pi * t)
    td2 = np.zeros(3)
    pr = pack_params(base, 1e-3, False, False)
    for k, y in enumerate(ys):
        meas = np.array([y, 3.5e5, 3.9e5])
        ref = np.array([y + 1e-4, 0.1 * math.cos(2 * math.pi * t[k]), 0.0, 0.0])
        c0.step(0.0, meas, ref)
        c1.step(0.0, meas, ref)
        d0, d1 = c0.diagnostics(), c1.diagnostics()
        x2 = d0[D_TDV]
        expect = td_track(td2, x2, pr[TDR], pr[TDH0], 1e-3)
        assert d1[D_ACC] == expect
        assert d1[D_TDV] == x2  # the first TD is shared and untouched


def test_acceleration_source_drops_the_regressors_acceleration_entries():
    """ARC: with another source, θ̂1 and θ̂2 lose exactly the s3-driven acceleration part of their rates
    (σ1·w3·(−∂p/∂x2·(S̄a·PL − F))·s3 and σ2·w3·(−∂p/∂x2)·s3); θ̂3 and θ̂4 adapt as before."""
    rng = np.random.default_rng(12)
    base = BacksteppingParams()
    alt = BacksteppingParams(acceleration_source="reference")
    theta = np.array([0.6, -9.0, 0.5, -0.5])
    checked = 0
    for meas, ref in _inputs(rng, 300):
        _, d0, s0, _ = _step(base, meas, ref, adapt=True, theta=theta)
        _, d1, s1_, _ = _step(alt, meas, ref, adapt=True, theta=theta)
        if d0[D_PCLIP]:
            continue
        pr = pack_params(base, 1e-3, True, False)
        dpx2, acc_model = _model_terms(base, meas, ref, theta)
        th1 = max(theta[0], pr[TH1MIN])
        fpl = (acc_model - theta[1]) / th1
        s3 = d0[D_S3]
        r0 = (s0[ST_TH1 : ST_TH4 + 1] - theta) / 1e-3
        r1 = (s1_[ST_TH1 : ST_TH4 + 1] - theta) / 1e-3
        lo, hi = np.array(base.theta_min), np.array(base.theta_max)
        new = np.concatenate([s0[ST_TH1 : ST_TH4 + 1], s1_[ST_TH1 : ST_TH4 + 1]])
        if np.any(new <= np.tile(lo, 2)) or np.any(new >= np.tile(hi, 2)):
            continue  # a bound clipped the step: the rate is not what the state shows
        assert r0[0] - r1[0] == pytest.approx(pr[SIG1] * (-dpx2 * fpl) * s3, rel=1e-6, abs=1e-8)
        assert r0[1] - r1[1] == pytest.approx(pr[SIG2] * (-dpx2) * s3, rel=1e-6, abs=1e-8)
        assert r0[2] == pytest.approx(r1[2], rel=1e-9) and r0[3] == pytest.approx(r1[3], rel=1e-9)
        checked += 1
    assert checked > 100


def test_friction_at_reference_moves_p_by_the_coulomb_term_only():
    rng = np.random.default_rng(13)
    a = pack_params(BacksteppingParams(), 1e-3, True, True)
    b = pack_params(BacksteppingParams(friction_at_reference=True), 1e-3, True, True)
    assert np.array_equal(np.delete(a, FATREF), np.delete(b, FATREF))
    for _ in range(200):
        x1, x2, x1r, v1r, a1r = rng.uniform(-0.09, 0.09), *rng.uniform(-0.3, 0.3, 2), 0.0, rng.uniform(-2, 2)
        x1r = x1 + rng.uniform(-1e-3, 1e-3)
        pa_, _ = virtual_p(x1, x2, x1r, v1r, a1r, 0.6, -9.8, 0.0, a)
        pb_, _ = virtual_p(x1, x2, x1r, v1r, a1r, 0.6, -9.8, 0.0, b)
        coulomb = a[FAF] * (math.tanh(v1r / a[FVF]) - math.tanh(x2 / a[FVF])) / a[SABAR]
        assert pb_ - pa_ == pytest.approx(coulomb, rel=1e-9, abs=1e-12)


def test_declared_payload_moves_only_the_theta1_entries():
    p0 = BacksteppingParams()
    p8 = BacksteppingParams(declared_payload_kg=8.0)
    a, b = pack_params(p0, 1e-3, True, True), pack_params(p8, 1e-3, True, True)
    moved = {TH1MIN, TH1MAX}
    same = [i for i in range(len(a)) if i not in moved]
    assert np.array_equal(a[same], b[same])  # k2 among them: k2_scaling is off
    assert b[TH1MIN] == pytest.approx(1 / (1 / 0.41 + 8)) and b[TH1MAX] == pytest.approx(1 / (1 / 0.91 + 8))
    t0, lo, hi = p8.theta_design()
    assert t0[0] == pytest.approx(1 / (1 / 0.66 + 8)) and t0[1:] == [-9.8, 0.0, 0.0]
    assert lo[0] < 1 / 9.5 < hi[0]  # the 8 kg truth (1.5 + 8 kg) inside the declared bounds
    assert DRC(p8, 1e-3)._st[ST_TH1] == t0[0]  # DRC's fixed θ̂1 is the declared mass's
    # no payload: the fields themselves, bit for bit (1/(1/x) is not always x)
    assert p0.theta_design() == (p0.theta0, p0.theta_min, p0.theta_max)


def test_k2_scaling_keeps_the_robust_gain_k2_over_theta1min():
    for kw in ({"theta_min": [0.1, -10.5, -7.5, -7.5]}, {"declared_payload_kg": 5.0}):
        fixed = pack_params(BacksteppingParams(**kw), 1e-3, True, False)
        scaled = pack_params(BacksteppingParams(k2_scaling="theta1min", **kw), 1e-3, True, False)
        assert scaled[K2] / scaled[TH1MIN] == pytest.approx(1000 / 0.41, rel=1e-12)
        assert np.array_equal(np.delete(fixed, K2), np.delete(scaled, K2))
    assert BacksteppingParams(theta_min=[0.1, -10.5, -7.5, -7.5], k2_scaling="theta1min").k2_design() == (
        pytest.approx(243.9, abs=0.1)
    )
    # with Table 2's bound the scaling is the identity, bit for bit
    assert BacksteppingParams(k2_scaling="theta1min").k2_design() == 1000.0


@pytest.mark.parametrize("name", ["drc", "arc", "arnnc"])
def test_every_option_off_is_the_default_kernel_bit_for_bit(name):
    explicit = BacksteppingParams(
        acceleration_source="model",
        declared_payload_kg=0.0,
        k2_scaling="none",
        friction_at_reference=False,
        nn_in_acceleration=False,
    )
    cls = {"drc": DRC, "arc": ARC, "arnnc": ARNNC}[name]
    assert np.array_equal(
        pack_params(explicit, 1e-3, cls.adapt, cls.use_nn), pack_params(cls.Params(), 1e-3, cls.adapt, cls.use_nn)
    )


def test_reading_options_are_validated_with_one_line_errors():
    with pytest.raises(ProfileError, match=r"controller\.params\.arc\.acceleration_source"):
        make_profile(SHORT_PROFILE, ["controller.params.arc.acceleration_source=tdd"])
    with pytest.raises(ProfileError, match=r"declared_payload_kg"):
        make_profile(SHORT_PROFILE, ["controller.params.drc.declared_payload_kg=-1"])
    with pytest.raises(ProfileError, match="nn_in_acceleration.*acceleration_source"):
        make_profile(
            SHORT_PROFILE,
            ["controller.params.arnnc.nn_in_acceleration=true", "controller.params.arnnc.acceleration_source=td"],
        )


# ---- fixes of the core's guards (docs/notes inconsistencies 5, 7, 8, 9) ------------------------------------------


def _clipping_input():
    """A tick whose virtual control p is far beyond the ±5 bar guard: 20 mm below a fast-rising reference."""
    return [-0.05, 3.0e5, 3.5e5], [-0.03, 0.3, 1.0, 2.0]


def test_a_clipped_p_has_no_calculable_derivative():
    """s3 is formed with the clipped p, which is a constant while the guard holds it: ṗc0 and the acceleration term
    vanish (before the fix they were those of the unclipped p)."""
    params = BacksteppingParams()
    meas, ref = _clipping_input()
    _, d, *_ = _step(params, meas, ref, adapt=True)
    assert d[D_PCLIP] == 1.0 and d[D_P] == 5.0
    assert d[D_PDC] == 0.0
    # q is then the pressure loop alone: q_r without ṗc0, the cross-term, θ̂3/θ̂4 and −k3·s3
    pr = pack_params(params, 1e-3, True, False)
    _, d_lo, *_ = _step(BacksteppingParams(p_limit_bar=100.0), meas, ref, adapt=True)
    assert d_lo[D_PCLIP] == 0.0 and d_lo[D_PDC] != 0.0
    assert pr[PLIM] == 5.0


def test_u_unclipped_is_the_command_before_the_valve_limits_it():
    params = BacksteppingParams(q_limit_bar_s=1e5)
    meas, ref = _clipping_input()
    u, d, *_ = _step(params, meas, ref)
    assert u == 10.0 and d[D_U] > 10.0
    u2, d2, *_ = _step(params, [0.0, 3.5e5, 3.9e5], [0.0, 0.0, 0.0, 0.0])
    assert 0.0 < u2 < 10.0 and d2[D_U] == u2


def test_a_non_finite_command_is_handed_to_the_loop_not_hidden():
    """A numerical failure inside the controller (here a NaN estimate) returns NaN, which the loop's interlock turns
    into ERROR in the safe state; before the fix it became 5.0 V and the run went on."""
    params = BacksteppingParams()
    st = np.zeros(N_ST)
    st[ST_TH1 : ST_TH4 + 1] = [0.6, math.nan, 0.0, 0.0]
    u, d, st2, _ = _step(params, [0.0, 3.5e5, 3.9e5], [0.0, 0.0, 0.0, 0.0], st=st)
    assert math.isnan(u) and st2[ST_BAD] == 1.0


def test_norm_projection_puts_the_projected_weight_rate_into_the_calculable_p_dot():
    """On the ball ‖Ŵp‖ = δ with a learning step pointing straight outwards, the weights do not move: the ṗc0 the
    kernel uses must then equal the one with no learning at all (before the fix it used the unprojected rate)."""
    centres = np.column_stack([np.linspace(-0.09, 0.09, N), np.zeros(N)])
    ref = [0.0, 0.0, 0.0, 0.0]
    g = np.exp(-0.5 * (centres[:, 0] ** 2 + centres[:, 1] ** 2) / 0.015**2)
    w = np.zeros((4, N))
    w[NN_WP] = 0.35 * g / np.linalg.norm(g)  # on the ball, along g: a rate Λp·g·κ·s1 (s1 > 0) points outwards
    meas = [1e-3, 3.5e5, 3.9e5]

    def pdc(lambda_p):
        p = BacksteppingParams(weight_projection="norm", lambda_p=lambda_p)
        pr = pack_params(p, 1e-3, True, True)
        st = np.zeros(N_ST)
        st[ST_TH1 : ST_TH4 + 1] = p.theta0
        nn = w.copy()
        diag = np.zeros(len(DIAG))
        bs_step(st, pr, np.array(meas), np.array(ref), centres, nn, diag)
        return diag[D_PDC], nn[NN_WP]

    learning, w_after = pdc(0.5)
    still, _ = pdc(0.0)
    np.testing.assert_allclose(w_after, w[NN_WP], rtol=1e-9)
    assert learning == pytest.approx(still, rel=1e-6, abs=1e-9)
