"""rig compare (rig/analysis/compare.py): a seeded repeat is exit 0, a changed gain or a run cut short a
regression."""

from __future__ import annotations

import json

import pytest
from helpers import QUICK, SHORT_PROFILE, make_profile

from rig.cli import main
from rig.run.plan import RunRequest
from rig.run.supervisor import run

# -- rig compare ------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def baseline_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    prof = make_profile(SHORT_PROFILE, QUICK)
    a = run(RunRequest(prof, controller="baseline", seed=5, out_dir=d / "a", rerun="off"))
    b = run(RunRequest(prof, controller="baseline", seed=5, out_dir=d / "b", rerun="off"))
    weak = make_profile(SHORT_PROFILE, [*QUICK, "controller.params.baseline.kp_v_per_m=30"])
    c = run(RunRequest(weak, controller="baseline", seed=5, out_dir=d / "c", rerun="off"))
    return a, b, c


def test_compare_a_seeded_repeat_is_exit_0(baseline_runs, capsys):
    a, b, _ = baseline_runs
    assert main(["compare", str(a.out_dir), str(b.out_dir), "--tolerance", "0", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["changed"] == [] and d["regressed"] == []
    assert all(m["ratio"] in (1.0, None) for m in d["metrics"])
    assert (b.out_dir / "compare.png").exists()


def test_compare_a_changed_gain_is_exit_1_and_names_it(baseline_runs, capsys):
    a, _, c = baseline_runs
    assert main(["compare", str(a.out_dir), str(c.out_dir), "--tolerance", "0", "--no-plot"]) == 1
    out = capsys.readouterr().out
    assert "controller.params.kp_v_per_m" in out and "profile.controller.params.baseline.kp_v_per_m" in out
    assert "REGRESSED" in out and "s1rms_mm" in out
    # a loose enough tolerance lets it through; an unknown metric is bad input
    ratio = c.record["metrics"]["s1rms_mm"] / a.record["metrics"]["s1rms_mm"]
    s1m = c.record["metrics"]["s1m_mm"] / a.record["metrics"]["s1m_mm"]
    tol = max(ratio, s1m)  # comfortably above both ratios - 1
    assert main(["compare", str(a.out_dir), str(c.out_dir), "--tolerance", f"{tol:.3f}", "--no-plot"]) == 0
    assert main(["compare", str(a.out_dir), str(c.out_dir), "--metric", "nonsense_mm", "--no-plot"]) == 2


def test_compare_against_a_run_that_stopped_early_is_a_regression(baseline_runs, tmp_path, capsys):
    a = baseline_runs[0]
    prof = make_profile(SHORT_PROFILE + "safety: {x_limit_m: 0.03}\n", [*QUICK, "reference.phase_rad=0"])
    trip = run(RunRequest(prof, controller="baseline", seed=5, out_dir=tmp_path / "trip", rerun="off"))
    assert trip.outcome == "FAIL" and trip.record["ended_by"] == "interlock"
    assert trip.record["metrics"]["s1rms_mm"] is None
    assert main(["compare", str(a.out_dir), str(trip.out_dir), "--no-plot"]) == 1
    assert "missing in B" in capsys.readouterr().out
    assert main(["compare", str(trip.out_dir), str(a.out_dir), "--no-plot"]) == 2  # nothing to compare against
