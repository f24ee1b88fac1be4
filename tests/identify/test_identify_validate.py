"""Validating a fit (rig/identify/validate.py): the open-loop rms of a held-out recording with only its sensors'
offsets fitted — zero, with the offsets recovered, on an exact recording of known offsets — and the closed-loop run
of the recording's profile and controller on the calibrated sim, with a seed of its own."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile, open_loop

from rig.core.errors import InputError, ProfileError
from rig.identify.base import Base, base_from
from rig.identify.recordings import Recording, load_recording
from rig.identify.validate import (
    check_base,
    closed_loop,
    default_threads,
    fit_offsets_only,
    open_loop_rms,
    recorded_metrics,
)
from rig.plant.kernels import X_PA, X_PB, X_V, X_X
from rig.run.plan import RunRequest
from rig.run.supervisor import run

PERIOD_S = 1e-3
N = 301
QUIET = {"x_noise_m": 0.0, "x_quant_m": 0.0, "p_noise_pa": 0.0, "p_quant_pa": 0.0, "p_offset_max_pa": 0.0}
#: the plant the held-out recording was made with: not the base's friction
TRUE = {"fc_ext_n": 55.0}
BASE = Base("test", "faithful", QUIET)
OA_PA, OB_PA = 2000.0, -1500.0


@pytest.fixture(scope="module")
def held_out():
    """The sim's run (plant: base + TRUE) with pressure sensors reading OA_PA / OB_PA high; two segments with
    their exact start states as measured."""
    u_v = 5.0 + 1.5 * np.sin(2 * np.pi * 6 * np.arange(N) * PERIOD_S)
    y, truth = open_loop(BASE.plant(**TRUE), u_v, PERIOD_S)
    y[:, 1:] += [OA_PA, OB_PA]
    rec = Recording("held", Path("held"), None, PERIOD_S, u_v, y, np.zeros((N, 2)), 0.0, ("x", "pa", "pb"))
    rec.starts = np.array([0, 150, N - 1])
    rec.init = truth[[0, 150]][:, [X_X, X_V, X_PA, X_PB]] + [0.0, 0.0, OA_PA, OB_PA]
    rec.seg_of_row = np.where(np.arange(N) > 150, 1, 0)
    return rec


def test_the_offsets_only_problem_fixes_the_plant_at_the_values_given(held_out):
    prob = fit_offsets_only(held_out, BASE, TRUE)
    assert prob.labels == ["held:pa_offset_pa", "held:pb_offset_pa"] and prob.n_plant == 0
    assert prob.base.params == {**QUIET, **TRUE} and prob.plant(prob.x0).fc_ext_n == 55.0
    assert BASE.params == QUIET  # the base itself is left as it was


def test_at_the_true_plant_the_open_loop_rms_is_zero_and_the_offsets_are_recovered(held_out):
    rms, theta, _ = open_loop_rms(held_out, BASE, TRUE)
    assert theta == pytest.approx([OA_PA, OB_PA], abs=1.0)
    assert rms["x_m"] < 1e-9 and rms["pa_pa"] < 1.0 and rms["pb_pa"] < 1.0


def test_at_a_wrong_plant_the_open_loop_rms_shows_it(held_out):
    right, _, _ = open_loop_rms(held_out, BASE, TRUE)
    wrong, _, _ = open_loop_rms(held_out, BASE, {"fc_ext_n": 3 * TRUE["fc_ext_n"]})
    assert wrong["x_m"] > 1e-4 > right["x_m"]  # tenths of a millimetre against nothing


def test_a_position_only_recording_has_no_offsets_to_fit(held_out):
    x_only = Recording("x", Path("x"), None, PERIOD_S, held_out.u_v, held_out.y, held_out.load, 0.0, ("x",))
    x_only.starts, x_only.init, x_only.seg_of_row = held_out.starts, held_out.init, held_out.seg_of_row
    rms, theta, prob = open_loop_rms(x_only, BASE, TRUE)
    assert len(theta) == 0 and prob.labels == [] and set(rms) == {"x_m"} and rms["x_m"] < 1e-9


@pytest.fixture(scope="module")
def arc_recording(tmp_path_factory):
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"])
    d = tmp_path_factory.mktemp("validate") / "rec"
    res = run(RunRequest(prof, controller="arc", seed=3, out_dir=d, rerun="off"))
    assert res.outcome == "PASS", res.reason
    return load_recording(d)


def test_the_closed_loop_check_runs_the_recordings_profile_and_controller_with_a_seed_of_its_own(
    arc_recording, tmp_path
):
    rec = arc_recording
    out = closed_loop(rec, base_from(None, [rec]), {"fc_ext_n": 45.0}, tmp_path / "cl")
    assert (out["controller"], out["seed"], out["out_dir"]) == ("arc", 3 + 1000, str(tmp_path / "cl"))
    record = json.loads((tmp_path / "cl" / "record.json").read_text())
    assert record["seed"] == 1003 and record["backend"]["name"] == "sim" and record["controller"]["name"] == "arc"
    assert record["profile"]["loaded"]["plant"]["params"]["fc_ext_n"] == 45.0
    assert (out["outcome"], out["s1rms_mm"], out["s1m_mm"]) == (
        record["outcome"], record["metrics"]["s1rms_mm"], record["metrics"]["s1m_mm"]
    )  # fmt: skip
    assert recorded_metrics(rec) == {k: rec.record["metrics"][k] for k in ("s1rms_mm", "s1m_mm")}


def test_a_recording_without_its_profile_cannot_be_checked_in_closed_loop(held_out, tmp_path):
    with pytest.raises(InputError, match=r"^held: no record.json with its profile: the closed-loop check needs it$"):
        closed_loop(held_out, BASE, {}, tmp_path / "cl")
    assert not (tmp_path / "cl").exists()
    assert recorded_metrics(held_out) == {"s1rms_mm": None, "s1m_mm": None}


def test_a_base_plant_that_does_not_validate_is_a_profile_error_naming_its_source():
    check_base(BASE)
    with pytest.raises(ProfileError, match=r"^base\.yaml: plant: .*rod_m \(0\.1\) must be smaller than bore_m"):
        check_base(Base("base.yaml", "faithful", {"bore_m": 0.05, "rod_m": 0.1}))


def test_the_default_threads_are_the_cpus_this_process_may_use():
    assert default_threads() == len(os.sched_getaffinity(0))
