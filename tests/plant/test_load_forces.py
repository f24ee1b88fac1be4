"""Load forces on the piston: the static equilibrium they shift, the zero-load path unchanged, the backends that may
and may not apply them."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import read_signals

from rig.core.errors import InputError
from rig.profile.load import load_profile_text
from rig.profile.reference import load_force
from rig.run.plan import RunRequest, plan_run
from rig.run.supervisor import run

# A plant whose static equilibrium is unique: no Coulomb or static friction (and a negligible bristle spring, else
# the LuGre state would hold the piston), a critical-centre valve (no overlap), noise-free sensors.
HOLD = """
schema_version: 1
name: hold
duration_s: 8
reference: {kind: trapezoid, positions_m: [0.0, 0.0], dwell_s: 1}
metrics: {window_s: 1}
plant:
  params: {fc_ext_n: 0, fc_ret_n: 0, fs_ext_n: 0, fs_ret_n: 0, sigma0_n_m: 1.0e-6, sigma1_ns_m: 0, overlap: 0,
           x_noise_m: 0, x_quant_m: 0, p_noise_pa: 0, p_quant_pa: 0, p_offset_max_pa: 0}
controller:
  params:
    baseline: {ki_v_per_m_s: 0}
"""


def _hold(extra: str = "", overrides=()):
    return load_profile_text(HOLD + extra, "hold.yaml", overrides)


def _mean_x(cols, t0, t1):
    m = (cols["t_s"] >= t0) & (cols["t_s"] < t1)
    return float(np.mean(cols["true_x_m"][m]))


def test_force_step_shifts_the_equilibrium_by_f_over_the_feedback_stiffness(tmp_path):
    """Baseline without integral action: at rest the valve sits at its null, so kp·Δe = kf·ΔF_pneumatic and the
    load force F moves the piston by F·kf/kp (docs/identification.md#load-forces)."""
    f = 100.0
    prof = _hold(f"disturbances: [{{kind: force_step, force_n: {f}, start_s: 4, end_s: 8}}]\n")
    res = run(RunRequest(prof, out_dir=tmp_path / "step", rerun="off"))
    cols = read_signals(res.out_dir)
    p = prof.params_for("baseline")
    predicted = f * p.kf_v_per_n / p.kp_v_per_m  # 3.33 mm towards +x
    shift = _mean_x(cols, 7.0, 8.0) - _mean_x(cols, 3.0, 4.0)
    assert shift == pytest.approx(predicted, rel=0.03)
    on = (cols["t_s"] >= 4) & (cols["t_s"] < 8)
    assert np.all(cols["load_force_n"][on] == f) and np.all(cols["load_force_n"][~on] == 0)
    # a spring as stiff as the feedback halves the shift: F / (kp/kf + k)
    k = p.kp_v_per_m / p.kf_v_per_n
    prof2 = _hold(
        f"disturbances: [{{kind: force_step, force_n: {f}, start_s: 4, end_s: 8}}, "
        f"{{kind: spring, stiffness_n_m: {k}}}]\n"
    )
    cols2 = read_signals(run(RunRequest(prof2, out_dir=tmp_path / "spring", rerun="off")).out_dir)
    shift2 = _mean_x(cols2, 7.0, 8.0) - _mean_x(cols2, 3.0, 4.0)
    assert shift2 == pytest.approx(predicted / 2, rel=0.05)
    assert np.all(cols2["load_stiffness_n_m"] == k)


def test_with_integral_action_the_force_step_is_rejected(tmp_path):
    prof = _hold(
        "disturbances: [{kind: force_step, force_n: 100, start_s: 2, end_s: 8}]\n",
        ["controller.params.baseline.ki_v_per_m_s=1000", "duration_s=8"],
    )
    cols = read_signals(run(RunRequest(prof, out_dir=tmp_path / "pi", rerun="off")).out_dir)
    assert abs(_mean_x(cols, 7.0, 8.0)) < 0.1e-3  # against the 3.3 mm without it


def test_a_zero_load_is_the_unloaded_plant_bit_for_bit(short_profile, tmp_path):
    base = run(RunRequest(short_profile, out_dir=tmp_path / "a", rerun="off"))
    zero = load_profile_text(
        "schema_version: 1\nname: short\nduration_s: 3\nseed: 7\n"
        "reference: {kind: sinusoid, amplitude_m: 0.05, frequency_hz: 0.5}\nmetrics: {window_s: 1}\n"
        "disturbances: [{kind: force_step, force_n: 0, start_s: 0, end_s: 3}, {kind: spring, stiffness_n_m: 0}]\n",
        "zero.yaml",
    )
    loaded = run(RunRequest(zero, out_dir=tmp_path / "b", rerun="off"))
    a, b = read_signals(base.out_dir), read_signals(loaded.out_dir)
    assert "load_force_n" not in a and "load_force_n" in b
    for c in ("y_x_m", "y_pa_pa", "y_pb_pa", "u_v", "true_x_m", "true_ta_k"):
        assert np.array_equal(a[c], b[c]), c


def test_load_force_arrays():
    prof = _hold(
        "disturbances: [{kind: force_sine, amplitude_n: 10, frequency_hz: 1, offset_n: 5, start_s: 1, end_s: 2},"
        " {kind: spring, stiffness_n_m: 1000, preload_n: 20, x_ref_m: 0.01, start_s: 1.5},"
        " {kind: sensor_step, magnitude_m: 0.001, start_s: 0, end_s: 1}]\n"
    )
    t = np.array([0.5, 1.25, 1.75, 3.0])
    f, k = load_force(prof.spec.disturbances, t)
    assert f[0] == 0 and f[1] == pytest.approx(5 + 10 * np.sin(2 * np.pi * 0.25))
    assert f[2] == pytest.approx(5 + 10 * np.sin(2 * np.pi * 0.75) - 20 + 1000 * 0.01)
    assert f[3] == pytest.approx(-20 + 10) and list(k) == [0, 0, 1000, 1000]
    assert load_force([], t) is None


def test_load_forces_on_the_can_path(tmp_path):
    prof = _hold("disturbances: [{kind: force_step, force_n: 50, start_s: 0.5, end_s: 2}]\n", ["duration_s=2"])
    with pytest.raises(InputError, match="on a bench the load is physical") as e:
        plan_run(RunRequest(prof, backend="can", backend_options={"interface": "virtual", "channel": "lf0"}))
    assert "\n" not in str(e.value)
    # the emulator is the simulated plant behind the bus: it applies the load, as the sim backend does
    can = run(
        RunRequest(
            prof,
            backend="can",
            out_dir=tmp_path / "can",
            rerun="off",
            backend_options={"interface": "virtual", "channel": "lf1", "emulator": True},
        )
    )
    sim = run(RunRequest(prof, out_dir=tmp_path / "sim", rerun="off"))
    a, b = read_signals(can.out_dir), read_signals(sim.out_dir)
    assert can.outcome == "PASS", can.reason
    assert np.allclose(a["y_x_m"], b["y_x_m"], atol=1e-5)  # the DAQ frame's position resolution
    assert np.array_equal(a["load_force_n"], b["load_force_n"])


def test_a_backend_that_cannot_apply_loads_refuses_them():
    prof = _hold("disturbances: [{kind: force_step, force_n: 50, start_s: 0.5, end_s: 2}]\n")
    with pytest.raises(InputError, match="cannot apply load forces"):
        plan_run(RunRequest(prof, backend="rig_examples.linear_cylinder:LinearCylinder"))
