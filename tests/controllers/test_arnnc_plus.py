"""arnnc_plus: ARNNC on the same backstepping core with a practitioner's modifications, each a switch."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile, read_signals

from rig.controllers import controller_class, controller_names
from rig.controllers.backstepping.laws import ARNNCPlus, Backstepping
from rig.controllers.backstepping.layout import (
    D_FROZEN,
    D_S1,
    K1,
    K2,
    K3,
    NN_WP,
    NN_WQ,
    PR_LAYOUT,
    ST_SAT,
    ST_TH1,
    ST_TH4,
    TH1MIN,
)
from rig.controllers.backstepping.params import ARNNC_PLUS_SWITCHES, ARNNCPlusParams, BacksteppingParams, pack_params
from rig.controllers.base import sinusoid_trajectory
from rig.core.formats import set_text
from rig.run.plan import RunRequest
from rig.run.supervisor import run

ALL_OFF = {k: v for sw in ARNNC_PLUS_SWITCHES.values() for k, v in sw.items()}


def test_arnnc_plus_is_registered_on_the_backstepping_core():
    assert "arnnc_plus" in controller_names()
    cls = controller_class("arnnc_plus")
    assert cls is ARNNCPlus and issubclass(cls, Backstepping) and cls.adapt and cls.use_nn


def test_each_switch_off_is_arnncs_default():
    """The off values of every switch are exactly ARNNC's defaults, and every switch is on by default. A field that
    only arnnc_plus has cannot be compared with ARNNC's: switched off it must leave the kernel's parameters exactly
    ARNNC's, and switched on (alone) it must change them — with a declared payload, without which the mass schedule
    is the identity."""
    arnnc = BacksteppingParams().model_dump()
    plus = ARNNCPlusParams().model_dump()
    for name, fields in ARNNC_PLUS_SWITCHES.items():
        for k, off in fields.items():
            assert k in plus, (name, k)
            assert plus[k] != off, f"switch {name} is off by default ({k} = {plus[k]})"
            if k in arnnc:
                assert arnnc[k] == off, (name, k)
    packed_off = _packed(ARNNCPlusParams(**ALL_OFF))
    arnnc_packed = _packed(BacksteppingParams())
    assert {n: v for n, v in packed_off.items() if v != arnnc_packed[n]} == {}
    only_plus = [k for k in ALL_OFF if k not in arnnc]
    assert only_plus, "every switch is a field ARNNC has: this half of the test checks nothing"
    loaded = {**ALL_OFF, "declared_payload_kg": 3.0}
    base = _packed(ARNNCPlusParams(**loaded))
    for k in only_plus:
        on = _packed(ARNNCPlusParams(**{**loaded, k: plus[k]}))
        changed = [n for n in PR_LAYOUT.names if on[n] != base[n]]
        assert changed, f"{k} switched on alone changes no slot of the kernel's parameter array"


def _packed(params) -> dict[str, float]:
    """The kernel's parameter array for arnnc_plus's switches (adapt, networks), by slot name."""
    return PR_LAYOUT.as_dict(pack_params(params, 1e-3, ARNNCPlus.adapt, ARNNCPlus.use_nn))


def test_with_every_switch_off_arnnc_plus_is_arnnc_bit_for_bit(tmp_path):
    over = [f"controller.params.arnnc_plus.{k}={set_text(v)}" for k, v in ALL_OFF.items()]
    a = run(RunRequest(make_profile(SHORT_PROFILE), controller="arnnc", seed=3, logs_root=tmp_path))
    b = run(RunRequest(make_profile(SHORT_PROFILE, over), controller="arnnc_plus", seed=3, logs_root=tmp_path))
    sa, sb = read_signals(a.out_dir), read_signals(b.out_dir)
    # arnnc_plus shows its two estimates too; switched off they are the nominal supply and friction throughout
    assert set(sb) - set(sa) == {"ctrl_ps_est_pa", "ctrl_friction_af_n"} and set(sa) <= set(sb)
    assert np.all(sb["ctrl_ps_est_pa"] == 6.0e5) and np.all(sb["ctrl_friction_af_n"] == 35.0)
    for k in sa:
        assert np.array_equal(sa[k], sb[k], equal_nan=True), k
    # and with its modifications on it is a different controller
    c = run(RunRequest(make_profile(SHORT_PROFILE), controller="arnnc_plus", seed=3, logs_root=tmp_path))
    assert not np.array_equal(read_signals(c.out_dir)["u_v"], sa["u_v"])


def _plus(**kw):
    c = ARNNCPlus(ARNNCPlusParams(**kw), 1e-3, sinusoid_trajectory())
    return c


def test_leakage_decays_the_weights_while_s1_is_held_at_zero():
    """σ-modification: with the measured position exactly on the reference (s1 = 0) the weight laws have no
    learning term, and both weight vectors decay as (1 − σ·T)^n; without leakage they stay put."""
    sigma = 0.5
    for leak in (sigma, 0.0):
        c = _plus(w_leakage_per_s=leak, freeze_on_saturation=False, freeze_pressure_margin_pa=0.0)
        rng = np.random.default_rng(3)
        w0p, w0q = rng.uniform(-0.3, 0.3, 48), rng.uniform(-20, 20, 48)
        c._nn[NN_WP], c._nn[NN_WQ] = w0p, w0q
        traj = c.trajectory.sample(np.arange(0, 2.0, 1e-3))
        for k, r in enumerate(traj):
            c.step(k * 1e-3, np.array([r[0], 3.5e5, 3.9e5]), r)
            assert c.diagnostics()[D_S1] == 0.0
        n = len(traj)
        if leak:
            np.testing.assert_allclose(c._nn[NN_WQ], w0q * (1 - sigma * 1e-3) ** n, rtol=1e-9)
            np.testing.assert_allclose(c._nn[NN_WP], w0p * (1 - sigma * 1e-3) ** n, rtol=1e-9)
            assert np.linalg.norm(c._nn[NN_WQ]) < 0.4 * np.linalg.norm(w0q)
        else:
            assert np.array_equal(c._nn[NN_WQ], w0q) and np.array_equal(c._nn[NN_WP], w0p)


def _drive(c, y_m, ticks=300, pa=3.5e5, pb=3.9e5):
    """Hold the measurement at y_m (away from a moving reference, so s1, s2, s3 are large); return θ̂ and Ŵq before
    and after."""
    before = (c._st[ST_TH1 : ST_TH4 + 1].copy(), c._nn[NN_WQ].copy())
    traj = c.trajectory.sample(np.arange(ticks) * 1e-3)
    frozen = []
    for k, r in enumerate(traj):
        c.step(k * 1e-3, np.array([y_m, pa, pb]), r)
        frozen.append(c.diagnostics()[D_FROZEN])
    return before, (c._st[ST_TH1 : ST_TH4 + 1].copy(), c._nn[NN_WQ].copy()), np.array(frozen)


def test_the_freeze_holds_theta_and_the_weights_on_a_cushion():
    """Measured position within freeze_margin_m of a stroke end (the top cushion at +100 mm): θ̂ and Ŵ do not move;
    10 mm further in, with the same margin, they adapt."""
    kw = dict(freeze_on_saturation=False, freeze_pressure_margin_pa=0.0, w_leakage_per_s=0.0)
    c = _plus(freeze_margin_m=0.002, **kw)
    (th0, w0), (th1, w1), frozen = _drive(c, 0.0995)
    assert np.all(frozen == 1.0)
    assert np.array_equal(th0, th1) and np.array_equal(w0, w1)
    c = _plus(freeze_margin_m=0.002, **kw)
    (th0, w0), (th1, w1), frozen = _drive(c, 0.0895)
    assert np.all(frozen == 0.0) and not np.array_equal(th0, th1) and not np.array_equal(w0, w1)
    c = _plus(freeze_margin_m=0.0, **kw)
    (th0, _), (th1, _), _ = _drive(c, 0.0995)
    assert not np.array_equal(th0, th1)  # the switch off: adapts on the cushion like arnnc


def test_the_freeze_holds_on_an_exhausted_chamber_and_after_a_saturated_command():
    kw = dict(freeze_margin_m=0.0, w_leakage_per_s=0.0)
    # chamber A at atmosphere (+10 kPa): within the 20 kPa margin
    c = _plus(freeze_on_saturation=False, freeze_pressure_margin_pa=2e4, **kw)
    (th0, w0), (th1, w1), frozen = _drive(c, 0.0, pa=1.013e5 + 1e4)
    assert np.all(frozen == 1.0) and np.array_equal(th0, th1) and np.array_equal(w0, w1)
    # a command the valve cannot deliver (60 mm from the reference): frozen from the tick after it
    c = _plus(freeze_on_saturation=True, freeze_pressure_margin_pa=0.0, **kw)
    _, _, frozen = _drive(c, 0.06, ticks=50)
    assert frozen[0] == 0.0 and np.all(frozen[1:] == 1.0)
    assert c._st[ST_SAT] == 1.0


def test_the_gain_schedule_scales_k1_and_k3_with_the_declared_mass():
    """An option of arnnc_plus (off by default since issue 21: with the re-tuned gains it costs the loaded cases)."""
    kw = dict(gain_schedule="mass", k1_per_s=50.0, k3_per_s=200.0)
    p0 = ARNNCPlusParams(**kw)
    p8 = ARNNCPlusParams(declared_payload_kg=8.0, **kw)
    a, b = pack_params(p0, 1e-3, True, True), pack_params(p8, 1e-3, True, True)
    f = math.sqrt((1 / 0.66) / (1 / 0.66 + 8.0))
    assert a[K1] == 50.0 and a[K3] == 200.0  # no payload: the gains as given
    assert b[K1] == pytest.approx(50.0 * f) and b[K3] == pytest.approx(200.0 * f)
    off = pack_params(ARNNCPlusParams(declared_payload_kg=8.0, k1_per_s=50.0), 1e-3, True, True)
    assert off[K1] == 50.0 and off[K3] == ARNNCPlusParams().k3_per_s  # the default: no schedule
    # load-aware bounds keep k2/θ1min
    assert b[K2] / b[TH1MIN] == pytest.approx(ARNNCPlusParams().k2 / 0.41)


def test_arnnc_plus_fields_are_validated():
    from rig.core.errors import ProfileError

    with pytest.raises(ProfileError, match=r"controller\.params\.arnnc_plus\.w_leakage_per_s"):
        make_profile(SHORT_PROFILE, ["controller.params.arnnc_plus.w_leakage_per_s=-1"])
    with pytest.raises(ProfileError, match=r"controller\.params\.arnnc\.w_leakage_per_s: unknown field"):
        make_profile(SHORT_PROFILE, ["controller.params.arnnc.w_leakage_per_s=0.1"])  # arnnc is the paper's
