"""arnnc_plus across the cylinder's tolerances (issue 21): the supply estimate, the spool-lag inversion and the
friction estimate, each a field that can be switched off, and with them off (and the re-tuned gains at their
earlier values) arnnc_plus is the earlier one bit for bit."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile, read_signals, rig, rig_process

from rig.controllers.backstepping.laws import ARNNCPlus
from rig.controllers.backstepping.layout import PR_LAYOUT, ST_XI
from rig.controllers.backstepping.params import ARNNCPlusParams, BacksteppingParams, pack_params
from rig.controllers.base import sinusoid_trajectory
from rig.run.plan import RunRequest
from rig.run.supervisor import run

#: arnnc_plus as it was before issue 21: the values of every field issue 21 added or re-tuned
BEFORE_ISSUE_21 = {
    "k1_per_s": 50.0,
    "k2": 1000.0,
    "k3_per_s": 200.0,
    "td_h0_s": 0.005,
    "lambda_p": 0.5,
    "lambda_q": 50.0,
    "u_db_v": 0.1,
    "w_leakage_per_s": 0.02,
    "friction_at_reference": False,
    "gain_schedule": "mass",
    "tau_spool_s": 0.0,
    "ps_est_tau_s": 0.0,
    "friction_adapt_n_per_m": 0.0,
}
#: sha256 of u_v, y_x_m, ctrl_q_bar_s, ctrl_theta1, ctrl_wq_norm of the short profile, seed 3, taken with the
#: arnnc_plus of commit 6595e71 (before issue 21), on the nominal plant and on a slow-spool, high-supply, loaded one
GOLDEN = {
    (): "5c2e79f3e7162c8c4ea94bc56f5ecb0c29a04984d23ff97726f42cbd97ce5129",
    (
        "plant.params.spool_hz=250",
        "plant.params.ps_pa=6.8e5",
        "plant.payload_kg=2",
    ): "d2eb3b75260881b7c6ed98c3e122f37437984566a2745f417b83b38ec9773323",
}
NEW_SWITCHES = ("tau_spool_s", "ps_est_tau_s", "friction_adapt_n_per_m")


def _yaml(v):
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


def _over(values):
    return [f"controller.params.arnnc_plus.{k}={_yaml(v)}" for k, v in values.items()]


def _digest(sig):
    h = hashlib.sha256()
    for k in ("u_v", "y_x_m", "ctrl_q_bar_s", "ctrl_theta1", "ctrl_wq_norm"):
        h.update(sig[k].tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("plant", list(GOLDEN))
def test_with_the_new_switches_off_arnnc_plus_is_the_earlier_one_bit_for_bit(plant, tmp_path):
    prof = make_profile(SHORT_PROFILE, list(plant) + _over(BEFORE_ISSUE_21))
    r = run(RunRequest(prof, controller="arnnc_plus", seed=3, logs_root=tmp_path, rerun="off"))
    assert _digest(read_signals(r.out_dir)) == GOLDEN[plant]


@pytest.mark.parametrize("field", NEW_SWITCHES)
def test_each_new_switch_changes_the_command_when_on(field, tmp_path):
    """On its own (everything else as before issue 21), each new switch moves the command; off it does not."""
    plant = ["plant.params.spool_hz=250", "plant.params.ps_pa=6.8e5", "plant.payload_kg=2"]
    on = {"tau_spool_s": 0.001, "ps_est_tau_s": 2.0, "friction_adapt_n_per_m": 1000.0}[field]
    prof = make_profile(SHORT_PROFILE, plant + _over({**BEFORE_ISSUE_21, field: on}))
    r = run(RunRequest(prof, controller="arnnc_plus", seed=3, logs_root=tmp_path, rerun="off"))
    assert _digest(read_signals(r.out_dir)) != GOLDEN[tuple(plant)]


def test_the_defaults_switch_the_new_modifications_on():
    p = ARNNCPlusParams()
    for field in NEW_SWITCHES:
        assert getattr(p, field) > 0.0, field
    arnnc = BacksteppingParams()
    for field in NEW_SWITCHES:
        assert not hasattr(arnnc, field), f"{field} belongs to arnnc_plus only"


def test_the_new_slots_pack_their_fields_and_zero_when_off():
    """Each new field is one slot of the parameter array; switched off, every new slot is 0, as for arnnc."""
    on = PR_LAYOUT.as_dict(pack_params(ARNNCPlusParams(), 1e-3, True, True))
    assert on["sp_a"] == math.exp(-1e-3 / 0.0007) and on["ps_tau"] == 2.0
    assert (on["af_gam"], on["af_min"], on["af_max"]) == (16000.0, 10.0, 90.0)
    off = {k: 0.0 for k in NEW_SWITCHES}
    packed_off = PR_LAYOUT.as_dict(pack_params(ARNNCPlusParams(**off), 1e-3, True, True))
    arnnc = PR_LAYOUT.as_dict(pack_params(BacksteppingParams(), 1e-3, True, True))
    for slot in ("sp_a", "ps_tau", "af_gam", "af_min", "af_max"):
        assert packed_off[slot] == arnnc[slot] == 0.0, slot


def _step_pair(tau):
    """The same measurements and reference fed to arnnc_plus with the spool-lag inversion off and on."""
    off = ARNNCPlus(ARNNCPlusParams(tau_spool_s=0.0), 1e-3, sinusoid_trajectory())
    on = ARNNCPlus(ARNNCPlusParams(tau_spool_s=tau), 1e-3, sinusoid_trajectory())
    return off, on


def test_the_spool_lag_inversion_makes_a_first_order_spool_deliver_the_wanted_opening():
    """Open loop: the same measurement sequence into arnnc_plus with and without the inversion. A first-order spool
    with the model's own time constant, driven by the compensated command, reaches at each next tick exactly the
    opening the uncompensated command asked for (deadbeat), except while the inversion is clipped to [0, 10] V. The
    uncompensated command through the same spool lags it."""
    tau, dt = 0.0012, 1e-3
    a = math.exp(-dt / tau)
    off, on = _step_pair(tau)
    rng = np.random.default_rng(5)
    traj = off.trajectory.sample(np.arange(0, 1.0, dt))
    xi = 0.0  # the "true" first-order spool driven by the compensated command
    xi_plain = 0.0  # the same spool driven by the uncompensated command
    err, err_plain, checked = [], [], 0
    for k, r in enumerate(traj):
        y = r[0] + rng.normal(0, 2e-4)
        meas = np.array([y, 4.6e5 + rng.normal(0, 3e3), 4.85e5 + rng.normal(0, 3e3)])
        u_want = off.step(k * dt, meas, r)
        u_cmd = on.step(k * dt, meas, r)
        v_want, v_cmd = (u_want - 5.0) / 5.0, (u_cmd - 5.0) / 5.0
        xi = a * xi + (1 - a) * v_cmd
        xi_plain = a * xi_plain + (1 - a) * v_want
        if abs(v_cmd) < 1.0:
            err.append(abs(xi - v_want))
            err_plain.append(abs(xi_plain - v_want))
            checked += 1
        else:
            xi = on._st[ST_XI]  # clipped: the model spool follows what was really commanded
    assert checked > 900
    assert max(err) < 1e-12
    assert np.mean(err_plain) > 1e-3  # without the inversion the spool does lag


def test_the_supply_estimate_converges_on_plants_with_another_supply(tmp_path):
    """The rig measures no supply pressure: the estimate (the mean chamber pressure over the centre-equilibrium
    ratio) starts from the nominal 6 bar and settles within 1.5 % of the plant's 5 or 7 bar."""
    for ps in (5.0e5, 7.0e5):
        prof = make_profile(
            SHORT_PROFILE, [f"plant.params.ps_pa={ps}", "duration_s=12", "controller.params.arnnc_plus.ps_est_tau_s=1"]
        )
        r = run(RunRequest(prof, controller="arnnc_plus", seed=3, logs_root=tmp_path, rerun="off"))
        est = read_signals(r.out_dir)["ctrl_ps_est_pa"]
        assert est[0] == pytest.approx(6.0e5, rel=0.02)
        assert abs(np.mean(est[-2000:]) / ps - 1.0) < 0.015, (ps, np.mean(est[-2000:]))
        # and off, the controller keeps the nominal supply
    prof = make_profile(SHORT_PROFILE, ["plant.params.ps_pa=7e5", "controller.params.arnnc_plus.ps_est_tau_s=0"])
    r = run(RunRequest(prof, controller="arnnc_plus", seed=3, logs_root=tmp_path, rerun="off"))
    assert np.all(read_signals(r.out_dir)["ctrl_ps_est_pa"] == 6.0e5)


def test_the_friction_estimate_follows_the_plants_friction(tmp_path):
    """Coulomb friction half or one and a half times the plant's default: the estimate of the nominal 35 N moves
    towards the lower or the higher friction, and stays within its bounds."""
    ends = {}
    for f in (0.5, 1.5):
        fr = {k: v * f for k, v in dict(fc_ext_n=40.0, fc_ret_n=32.0, fs_ext_n=60.0, fs_ret_n=50.0).items()}
        over = [f"plant.params.{k}={v}" for k, v in fr.items()]
        over += ["duration_s=12", "reference.amplitude_m=0.08", "reference.frequency_hz=0.25"]
        over += _over({"friction_adapt_n_per_m": 3000.0, "friction_af_min_n": 10.0, "friction_af_max_n": 90.0})
        r = run(RunRequest(make_profile(SHORT_PROFILE, over), controller="arnnc_plus", seed=3, logs_root=tmp_path))
        af = read_signals(r.out_dir)["ctrl_friction_af_n"]
        assert af[0] == pytest.approx(35.0, abs=0.5) and np.all((af >= 10.0) & (af <= 90.0))
        ends[f] = float(np.mean(af[-4000:]))
    assert ends[0.5] < 30.0 < 40.0 < ends[1.5], ends


def test_the_new_switches_give_the_same_bits_without_jit(tmp_path):
    """The kernel with every new switch on runs as plain Python (NUMBA_DISABLE_JIT=1) with the same bits."""
    prof = tmp_path / "short.yaml"
    prof.write_text(SHORT_PROFILE)
    args = ["run", str(prof), "--controller", "arnnc_plus", "--rerun", "off", "--set", "duration_s=1.0"]
    args += ["--set", "metrics.window_s=0.5", "--set", "plant.params.ps_pa=6.6e5", "--set", "plant.payload_kg=2"]
    outs = []
    for name, env in (("plain", {"NUMBA_DISABLE_JIT": "1"}), ("jit", {})):
        r = (rig_process if env else rig)(*args, "--out", tmp_path / name, env=env)  # numba reads it as it starts
        assert r.returncode in (0, 1), r.stderr
        outs.append(read_signals(tmp_path / name))
    assert outs[0].keys() == outs[1].keys()
    for k in outs[0]:
        assert np.array_equal(outs[0][k], outs[1][k], equal_nan=True), k
