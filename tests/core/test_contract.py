"""What both sides of the loop agree on (rig/core/contract.py): the measurement and reference columns in the order a
run records them, the valve's 0–10 V range that every command is clipped to, and the centred safe command a run
ends on."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile, read_signals

from rig.controllers.baseline import BaselineController
from rig.core.contract import MEASUREMENT_NAMES, REF_COLUMNS, SAFE_COMMAND_V, U_MAX_V, U_MIN_V
from rig.drivers.sim import SimBackend
from rig.plant.params import PlantParams
from rig.run.plan import RunRequest
from rig.run.supervisor import run


class _BeyondTheValve(BaselineController):
    """Asks for 12 V and −3 V on alternate ticks: the piston barely moves, and every command is out of range."""

    name = "beyond-the-valve"

    def step(self, t_s, meas, ref):
        return 12.0 if round(t_s / self.period_s) % 2 == 0 else -3.0


@pytest.fixture(scope="module")
def beyond_run(tmp_path_factory):
    prof = make_profile(SHORT_PROFILE, ["duration_s=0.3", "metrics.window_s=0.1", "reference.phase_rad=0"])
    d = tmp_path_factory.mktemp("contract") / "r"
    return run(RunRequest(prof, controller="test_contract:_BeyondTheValve", out_dir=d, rerun="off"))


def test_the_valve_range_holds_the_safe_command_at_its_centre():
    assert U_MIN_V < SAFE_COMMAND_V < U_MAX_V and SAFE_COMMAND_V == (U_MIN_V + U_MAX_V) / 2


def test_a_backend_delivers_the_measurement_in_the_contracts_order_and_holds_the_safe_command():
    b = SimBackend(PlantParams(x_noise_m=0, x_quant_m=0, p_noise_pa=0, p_quant_pa=0, p_offset_max_pa=0), 1e-3, 2, 0,
                   0.01)  # fmt: skip
    assert b.safe_command() == SAFE_COMMAND_V
    with b:
        b.open()
        meas = b.read(0)
        truth = dict(zip(SimBackend.truth_names, b.truth(), strict=True))
    # noise-free sensors: the measurement is the state, position then the two chamber pressures
    assert len(MEASUREMENT_NAMES) == 3 and list(meas) == [truth["true_" + n[2:]] for n in MEASUREMENT_NAMES]
    assert meas[0] == 0.01


def test_a_run_records_the_reference_and_the_measurement_under_the_contracts_names(beyond_run):
    sig = read_signals(beyond_run.out_dir)
    names = list(sig)
    assert names[2 : 2 + len(REF_COLUMNS) + len(MEASUREMENT_NAMES)] == [*REF_COLUMNS, *MEASUREMENT_NAMES]
    # the reference columns are position, velocity, acceleration, jerk: 0.05 sin(πt), so v = 0.05π cos(πt)
    t = sig["t_s"]
    np.testing.assert_allclose(sig["ref_x_m"], 0.05 * np.sin(np.pi * t), atol=1e-12)
    np.testing.assert_allclose(sig["ref_v_mps"], 0.05 * np.pi * np.cos(np.pi * t), atol=1e-12)


def test_every_command_is_clipped_to_the_valve_range_and_the_run_ends_on_the_safe_command(beyond_run):
    sig = read_signals(beyond_run.out_dir)
    asked, applied = sig["u_ctrl_v"], sig["u_v"]
    assert set(asked) == {12.0, -3.0}
    np.testing.assert_array_equal(applied, np.where(asked > U_MAX_V, U_MAX_V, U_MIN_V))
    assert beyond_run.record["safe_stop"]["command_v"] == SAFE_COMMAND_V
