"""The paper's controllers: oracles for the analytic pieces, switch identities, and properties of the output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile, read_signals
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.controllers import controller_class, controller_names
from rig.controllers.backstepping.kernels import (
    bs_step,
    p_partials,
    project,
    rbf,
    valve_gains,
    valve_q_of_u,
    valve_u_of_q,
    virtual_p,
)
from rig.controllers.backstepping.laws import rbf_centres
from rig.controllers.backstepping.layout import (
    D_PDC,
    D_TH1,
    D_TH2,
    D_TH3,
    D_TH4,
    DIAG,
    DIAG_LAYOUT,
    N_NN,
    N_ST,
    NN_LAYOUT,
    NN_WP,
    NN_WQ,
    PR_LAYOUT,
    ST_LAYOUT,
    ST_TH1,
    ST_TH4,
)
from rig.controllers.backstepping.params import ARNNC_PLUS_SWITCHES, BacksteppingParams, pack_params
from rig.controllers.td import td_step
from rig.profile.models import SinusoidRef, SmoothedStepRef
from rig.profile.reference import evaluate, trajectory
from rig.run.plan import RunRequest
from rig.run.supervisor import run

REF = SinusoidRef(kind="sinusoid", amplitude_m=0.09, frequency_hz=0.25)
TRAJ = trajectory(REF, 40.0)


def _pr(**kw):
    return pack_params(BacksteppingParams(**kw), 1e-3, True, True)


#: the parameter arrays the hand-written packing (three spellings of every slot, before issue 17) gave, by slot name
SAVED_PACKING = json.loads((Path(__file__).parent / "backstepping_packing.json").read_text())["cases"]


@pytest.mark.parametrize("case", SAVED_PACKING, ids=lambda c: f"{c['controller']}-{'-'.join(c['params']) or 'default'}")
def test_the_declared_layout_packs_what_the_hand_written_one_did(case):
    """pack_params, computed from the one declaration of each slot, gives bit for bit the arrays the three hand-kept
    spellings gave, for DRC, ARC, ARNNC and arnnc_plus with defaults, switches off, payloads and readings."""
    cls = controller_class(case["controller"])
    packed = PR_LAYOUT.as_dict(pack_params(cls.Params(**case["params"]), case["dt_s"], cls.adapt, cls.use_nn))
    saved = {name: float.fromhex(v) for name, v in case["packed"].items()}
    assert set(saved) <= set(packed), "slots of the saved layout are gone"
    differ = {n: (packed[n], v) for n, v in saved.items() if packed[n].hex() != v.hex()}
    assert differ == {}


def test_arnnc_plus_with_every_switch_off_packs_arnncs_saved_array():
    all_off = {k: v for sw in ARNNC_PLUS_SWITCHES.values() for k, v in sw.items()}
    (arnnc,) = [c for c in SAVED_PACKING if c["controller"] == "arnnc" and not c["params"]]
    cls = controller_class("arnnc_plus")
    packed = PR_LAYOUT.as_dict(pack_params(cls.Params(**all_off), 1e-3, cls.adapt, cls.use_nn))
    assert {n: packed[n].hex() for n in arnnc["packed"]} == {
        n: float.fromhex(v).hex() for n, v in arnnc["packed"].items()
    }


def test_the_layouts_are_dense_and_named_once():
    """The state, network and diagnostic constants are 0 .. n-1 (none assigned by hand beside the declaration), the
    TD's state comes first (td_track works on st[0:3]), and a name declared twice is refused."""
    import rig.controllers.backstepping.layout as layout

    for lay, prefix in ((ST_LAYOUT, "ST_"), (NN_LAYOUT, "NN_"), (DIAG_LAYOUT, "D_")):
        consts = sorted(v for k, v in vars(layout).items() if k.startswith(prefix) and isinstance(v, int))
        assert consts == list(range(len(lay))) and len(set(lay.names)) == len(lay), lay.what
    assert (layout.ST_TDX, layout.ST_TDV, layout.ST_INIT) == (0, 1, 2)
    assert N_ST == len(ST_LAYOUT) and N_NN == len(NN_LAYOUT) and layout.DIAG_PLUS == DIAG_LAYOUT.names
    assert DIAG == DIAG_LAYOUT.names[: len(DIAG)]  # the paper's controllers show the first slots
    assert len(set(PR_LAYOUT.names)) == len(PR_LAYOUT)
    lay = layout.Layout("test")
    lay.slot("a")
    with pytest.raises(ValueError, match="test layout: slot 'a' declared twice"):
        lay.slot("a")
    with pytest.raises(TypeError, match="not filled from parameters"):
        ST_LAYOUT.pack(None)


def test_registry_has_the_paper_controllers():
    assert {"baseline", "drc", "arc", "arnnc"} <= set(controller_names())


@pytest.mark.parametrize("f_at_ref", [False, True])
def test_analytic_partials_of_p_match_finite_differences(f_at_ref):
    pr = _pr(friction_at_reference=f_at_ref)
    rng = np.random.default_rng(1)
    for _ in range(50):
        x1, x2 = rng.uniform(-0.09, 0.09), rng.uniform(-0.3, 0.3)
        t = rng.uniform(0, 8)
        th1, th2, nnp = rng.uniform(0.42, 0.9), rng.uniform(-10, 10), rng.uniform(-1, 1)

        def p(x1=x1, x2=x2, t=t, th1=th1, th2=th2, nnp=nnp):
            r = evaluate(REF, np.array([t]))[0]
            return virtual_p(x1, x2, r[0], r[1], r[2], th1, th2, nnp, pr)[0]

        r = evaluate(REF, np.array([t]))[0]
        _, n = virtual_p(x1, x2, r[0], r[1], r[2], th1, th2, nnp, pr)
        dx1, dx2, dt, dth1, dth2 = p_partials(x2, r[1], r[2], r[3], th1, n, pr)
        h = 1e-7
        fd = [
            (p(x1=x1 + h) - p(x1=x1 - h)) / (2 * h),
            (p(x2=x2 + h) - p(x2=x2 - h)) / (2 * h),
            (p(t=t + h) - p(t=t - h)) / (2 * h),
            (p(th1=th1 + h) - p(th1=th1 - h)) / (2 * h),
            (p(th2=th2 + h) - p(th2=th2 - h)) / (2 * h),
        ]
        for a, f in zip((dx1, dx2, dt, dth1, dth2), fd, strict=True):
            assert a == pytest.approx(f, rel=1e-4, abs=1e-6)


def test_rbf_time_derivative_matches_finite_differences():
    centres = rbf_centres(TRAJ, 48)
    n = centres.shape[0]
    g, gd, gp, gm, s1, s2 = (np.zeros(n) for _ in range(6))
    for t in np.linspace(0, 4, 23):
        h = 1e-6
        r0, rp, rm = evaluate(REF, np.array([t, t + h, t - h]))
        rbf(r0[0], r0[1], r0[2], centres, 0.015, g, gd)
        rbf(rp[0], rp[1], rp[2], centres, 0.015, gp, s1)
        rbf(rm[0], rm[1], rm[2], centres, 0.015, gm, s2)
        np.testing.assert_allclose(gd, (gp - gm) / (2 * h), rtol=1e-4, atol=1e-6)


def test_centres_lie_on_the_reference():
    c = rbf_centres(TRAJ, 48)
    w = 2 * math.pi * 0.25
    assert c.shape == (48, 2)
    np.testing.assert_allclose((c[:, 0] / 0.09) ** 2 + (c[:, 1] / (0.09 * w)) ** 2, 1.0, atol=1e-9)
    assert c[0] == pytest.approx([-0.09, 0.0], abs=1e-12)
    step = rbf_centres(trajectory(SmoothedStepRef(kind="smoothed_step"), 40.0), 48)
    assert step[0] == pytest.approx([-0.09, 0.0], abs=1e-6)
    assert step[24] == pytest.approx([0.09, 0.0], abs=2e-3)  # symmetry (docs/controllers.md#rbf-networks)
    d = np.hypot(*np.diff(step, axis=0).T)
    assert np.ptp(d) < 0.1 * d.mean()  # even in arc length


def test_valve_inversion_round_trips():
    pr = _pr()
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(2000):
        pa, pb = rng.uniform(1.2e5, 5.9e5, 2)
        va, vb = rng.uniform(3e-5, 3.4e-4, 2)
        ta, tb = rng.uniform(260, 320, 2)
        gp, gm = valve_gains(pa, pb, va, vb, ta, tb, pr)
        q = rng.uniform(-300, 300)
        u = valve_u_of_q(q, gp, gm, pr)
        assert 0.0 <= u <= 10.0
        if 0.0 < u < 10.0 and abs(u - 5.0) > 1e-9:
            assert valve_q_of_u(u, gp, gm, pr) == pytest.approx(q, rel=0.01)
            checked += 1
    assert checked > 500
    # monotonic in u
    gp, gm = valve_gains(4e5, 4e5, 1.7e-4, 1.7e-4, 293, 293, pr)
    qs = [valve_q_of_u(u, gp, gm, pr) for u in np.linspace(0, 10, 101)]
    assert np.all(np.diff(qs) >= 0)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e6, 1e6), st.floats(0.0, 1.5))
def test_projection_stops_only_the_rates_that_would_leave_the_bounds(rate, theta):
    """Yao's discontinuous projection: at or beyond a bound, a rate pushing outwards is zero; every other rate
    passes unchanged (it is what enters the calculable ṗ, so it must not be the clamp's job)."""
    lo, hi = 0.41, 0.91
    out = project(theta, rate, lo, hi)
    if (theta >= hi and rate > 0) or (theta <= lo and rate < 0):
        assert out == 0.0
    else:
        assert out == rate


def test_projected_rates_reach_the_calculable_p_dot():
    """θ̂ at its upper bounds with inputs that push θ̂1 and θ̂2 further up: ARC's calculable ṗ equals DRC's (the
    projected rates are zero); with the projection replaced by the identity it would not."""
    hi = np.array([0.91, 10.5, 7.5, 7.5])
    params = BacksteppingParams(theta0=list(hi))

    def step(adapt, theta, meas, ref):
        st_, nn, diag = np.zeros(N_ST), np.zeros((4, 48)), np.zeros(len(DIAG))
        st_[ST_TH1 : ST_TH4 + 1] = theta
        bs_step(st_, pack_params(params, 1e-3, adapt, False), meas, ref, np.zeros((48, 2)), nn, diag)
        return st_[ST_TH1 : ST_TH4 + 1].copy(), diag

    rng = np.random.default_rng(5)
    found = 0
    for _ in range(2000):
        meas = np.array([rng.uniform(-0.09, 0.09), rng.uniform(1.5e5, 6e5), rng.uniform(1.5e5, 6e5)])
        ref = np.array([meas[0] + rng.uniform(-2e-3, 2e-3), rng.uniform(-0.3, 0.3), rng.uniform(-2, 2), 0.0])
        inside = hi - np.array([1e-6, 1e-3, 1e-3, 1e-3])
        after, _ = step(True, inside, meas, ref)
        if not (after[0] > inside[0] and after[1] > inside[1]):
            continue  # this input does not push θ̂1 and θ̂2 outwards
        _, arc = step(True, hi, meas, ref)
        _, drc = step(False, hi, meas, ref)
        assert arc[D_PDC] == drc[D_PDC]
        found += 1
    assert found > 20, "too few inputs pushed both estimates outwards for the test to mean anything"


finite = st.floats(-1e7, 1e7, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(
    st.sampled_from(["drc", "arc", "arnnc"]),
    st.lists(st.tuples(finite, finite, finite, finite, finite, finite, finite), min_size=1, max_size=25),
)
def test_output_is_finite_and_within_0_10_v_for_any_finite_input(name, seq):
    c = controller_class(name)(controller_class(name).Params(), 1e-3, TRAJ)
    for y, pa, pb, x, v, a, j in seq:
        u = c.step(0.0, np.array([y, pa, pb]), np.array([x, v, a, j]))
        assert math.isfinite(u) and 0.0 <= u <= 10.0
    theta = c.diagnostics()[[D_TH1, D_TH2, D_TH3, D_TH4]]
    p = c.params
    assert np.all(theta >= np.array(p.theta_min) - 1e-12) and np.all(theta <= np.array(p.theta_max) + 1e-12)
    assert np.all(np.abs(c._nn[NN_WP]) <= p.delta_p) and np.all(np.abs(c._nn[NN_WQ]) <= p.delta_q)


def test_td_tracks_a_ramp_with_zero_steady_error():
    st_ = np.zeros(2)
    st_[0] = 0.0
    v = 0.0
    for k in range(3000):
        v = td_step(st_, 0.05 * k * 1e-3, 100.0, 0.01, 1e-3)
    assert v == pytest.approx(0.05, rel=1e-6)


@pytest.mark.parametrize("h0", [0.01, 0.03])
def test_td_lag_on_a_sine_is_about_2_h0(h0):
    """Linear region: a critically damped filter with ωn = 1/h0, i.e. a velocity lag ≈ 2·h0 (docs/controllers.md)."""
    w = 2 * math.pi * 0.25
    t = np.arange(0, 20, 1e-3)
    x = 0.09 * np.sin(w * t - math.pi / 2)
    st_ = np.array([x[0], 0.0])
    v = np.array([td_step(st_, xi, 100.0, h0, 1e-3) for xi in x])
    true_v = 0.09 * w * np.cos(w * t - math.pi / 2)
    lags = np.arange(0, 200) * 1e-3
    err = [np.mean((v[10000:] - np.interp(t[10000:] - lag, t, true_v)) ** 2) for lag in lags]
    best = lags[int(np.argmin(err))]
    assert best == pytest.approx(2 * h0, rel=0.15)


def _closed_loop(name, overrides=(), seed=3):
    prof = make_profile(SHORT_PROFILE, overrides)
    return run(RunRequest(prof, controller=name, seed=seed, out_dir=None, logs_root=_TMP[0]))


_TMP = [None]


@pytest.fixture(autouse=True)
def _logs(tmp_path):
    _TMP[0] = tmp_path


def test_arc_with_zero_sigma_is_bit_identical_to_drc():
    a = _closed_loop("drc")
    b = _closed_loop("arc", ["controller.params.arc.sigma=[0, 0, 0, 0]"])
    sa, sb = read_signals(a.out_dir), read_signals(b.out_dir)
    assert np.array_equal(sa["u_v"], sb["u_v"]) and np.array_equal(sa["y_x_m"], sb["y_x_m"])


def test_arnnc_with_zero_learning_rates_is_bit_identical_to_arc():
    a = _closed_loop("arc")
    b = _closed_loop("arnnc", ["controller.params.arnnc.lambda_p=0", "controller.params.arnnc.lambda_q=0"])
    sa, sb = read_signals(a.out_dir), read_signals(b.out_dir)
    assert np.array_equal(sa["u_v"], sb["u_v"]) and np.array_equal(sa["ctrl_theta1"], sb["ctrl_theta1"])


def test_the_switches_make_a_difference():
    d, a, n = (read_signals(_closed_loop(c).out_dir) for c in ("drc", "arc", "arnnc"))
    assert np.all(d["ctrl_theta1"] == 0.66)
    assert np.ptp(a["ctrl_theta1"]) > 0
    assert np.max(n["ctrl_wq_norm"]) > 0 and not np.array_equal(a["u_v"], n["u_v"])


@pytest.mark.parametrize("name", ["drc", "arc", "arnnc"])
def test_short_closed_loop_is_deterministic_and_tracks(name):
    a, b = _closed_loop(name), _closed_loop(name)
    assert a.outcome == "PASS", a.reason
    assert (a.out_dir / "signals.parquet").read_bytes() == (b.out_dir / "signals.parquet").read_bytes()
    assert a.record["metrics"]["true_s1rms_mm"] < 3.0
    for col in (
        "ctrl_s1_m",
        "ctrl_s2_mps",
        "ctrl_s3_bar",
        "ctrl_p_bar",
        "ctrl_q_bar_s",
        "ctrl_theta4",
        "ctrl_wp_norm",
        "ctrl_wq_norm",
        "ctrl_nnp_mps2",
        "ctrl_nnq_bar_s",
        "ctrl_td_v_mps",
        "ctrl_u_unclipped_v",
    ):
        assert col in read_signals(a.out_dir)


def test_gains_are_validated_like_every_other_field():
    from rig.core.errors import ProfileError

    with pytest.raises(ProfileError, match=r"controller\.params\.arnnc\.neurons"):
        make_profile(SHORT_PROFILE, ["controller.params.arnnc.neurons=0"])
    with pytest.raises(ProfileError, match=r"theta0\[0\]"):
        make_profile(SHORT_PROFILE, ["controller.params.arc.theta0=[0.2, -9.8, 0, 0]"])
    with pytest.raises(ProfileError, match="weight_projection"):
        make_profile(SHORT_PROFILE, ["controller.params.arnnc.weight_projection=ball"])
