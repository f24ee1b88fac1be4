"""rig compare (rig/analysis/compare.py): a seeded repeat is exit 0, a changed gain or a run cut short a
regression."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import QUICK, SHORT_PROFILE, make_profile

from rig.analysis import compare
from rig.cli import main
from rig.core.errors import InputError
from rig.record.read import RunDir
from rig.record.schema import RunRecord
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


# -- the module's functions on records built in memory: the gate's arithmetic, the fields compared, the texts ---------


def _run_dir(path, metrics, *, seed=1, kp=60.0, realtime=None, loop=None, outcome="PASS", counts=None, source=None):
    """A run directory as compare reads it (``RunDir``), its record made here: no run, no file."""
    raw = {
        "outcome": outcome,
        "profile": {"name": "short", "source": source or f"{path}.yaml", "loaded": {"duration_s": 2, "seed": seed}},
        "controller": {"name": "baseline", "params": {"kp_v_per_m": kp}},
        "backend": {"name": "sim", "counts": counts or {"reads": 2000}, "h_sim_s": 1e-4},
        "seed": seed,
        "versions": {"rig": "0.2.0"},
        "metrics": metrics,
        "loop": loop or {},
    }
    if realtime is not None:
        raw["realtime"] = realtime
    p = Path(path)
    return RunDir(p, RunRecord.from_json_dict(raw, p / "record.json"), raw)


M = {"s1rms_mm": 1.0, "s1m_mm": 2.0, "du_rms_v": 0.5}


@pytest.mark.parametrize(
    "name, a, b, tolerance, verdict",
    [
        ("s1rms_mm", 1.0, 1.0, 0.0, "same"),
        ("s1rms_mm", 1.0, 1.04, 0.05, "within tolerance"),
        ("s1rms_mm", 1.0, 1.06, 0.05, "regressed"),
        ("s1rms_mm", 1.0, 1.0 + 1e-12, 0.0, "regressed"),  # tolerance 0: any worsening at all
        ("s1rms_mm", 1.0, 0.5, 0.0, "improved"),
        ("late_max_us", 100.0, 200.0, 0.5, "regressed"),  # a loop figure: lower is better too
        ("du_rms_v", 1.0, 0.9, 0.05, "changed"),  # not lower-is-better: a change either way
        ("du_rms_v", 1.0, 1.1, 0.05, "changed"),
        ("du_rms_v", 1.0, 0.97, 0.05, "within tolerance"),
        ("s1rms_mm", None, 1.0, 0.05, "n/a"),
        ("s1rms_mm", 1.0, None, 0.05, "missing in B"),
    ],
)
def test_judge_applies_the_gate_of_the_metrics_kind(name, a, b, tolerance, verdict):
    assert compare.judge(name, a, b, tolerance) == verdict


def test_a_metric_rows_ratio_and_delta_are_none_where_they_cannot_be_formed():
    row = compare.MetricRow("s1rms_mm", 2.0, 3.0, True, "regressed")
    assert (row.ratio, row.delta) == (1.5, 1.0)
    assert compare.MetricRow("x", 0.0, 3.0, False, "changed").ratio is None  # B/A of a zero A
    assert compare.MetricRow("x", 0.0, 3.0, False, "changed").delta == 3.0
    assert (compare.MetricRow("x", 1.0, None, True, "missing in B").ratio, compare.MetricRow("x", None, 1.0, True,
            "n/a").delta) == (None, None)  # fmt: skip


def test_a_worse_gated_metric_is_a_regression_and_an_ungated_one_is_not():
    a = _run_dir("a", M)
    b = _run_dir("b", {**M, "s1rms_mm": 1.2, "du_rms_v": 5.0})
    c = compare.compare_runs(a, b, tolerance=0.05)
    assert [m.name for m in c.regressed] == ["s1rms_mm"] and c.exit_status == 1
    rows = {m.name: m for m in c.metrics}
    assert [m.name for m in c.metrics if m.gated] == list(compare.DEFAULT_METRICS)
    assert rows["du_rms_v"].verdict == "changed" and not rows["du_rms_v"].gated
    assert rows["s1m_mm"].verdict == "same"
    # a looser tolerance lets the same pair through; naming only s1m_mm gates it alone
    assert compare.compare_runs(a, b, tolerance=0.25).exit_status == 0
    only = compare.compare_runs(a, b, metrics=["s1m_mm", "s1m_mm"], tolerance=0.0)
    assert [m.name for m in only.metrics if m.gated] == ["s1m_mm"] and only.exit_status == 0


def test_a_gated_metric_that_b_lacks_is_a_regression():
    c = compare.compare_runs(_run_dir("a", M), _run_dir("b", {**M, "s1m_mm": None}, outcome="FAIL"))
    assert [(m.name, m.verdict) for m in c.regressed] == [("s1m_mm", "missing in B")] and c.exit_status == 1


@pytest.mark.parametrize("tolerance", [-0.01, math.nan, math.inf])
def test_a_tolerance_that_is_not_a_fraction_is_bad_input(tolerance):
    with pytest.raises(InputError, match=r"^--tolerance: expected a fraction >= 0 \(0\.05 = 5 % worse allowed\)"):
        compare.compare_runs(_run_dir("a", M), _run_dir("b", M), tolerance=tolerance)


def test_a_metric_that_cannot_be_judged_is_bad_input_naming_it():
    a, b = _run_dir("a", M), _run_dir("b", M)
    with pytest.raises(InputError, match=r"^--metric nonsense_mm: no such metric in these runs; valid: .*s1rms_mm"):
        compare.compare_runs(a, b, metrics=["nonsense_mm"])
    # a loop figure is a known name, but a lockstep reference run has no value for it
    with pytest.raises(InputError, match=r"^--metric late_max_us: the reference run a has no value for it \("):
        compare.compare_runs(a, b, metrics=["late_max_us"])
    stopped = _run_dir("s", {**M, "s1rms_mm": None}, outcome="FAIL")
    with pytest.raises(InputError, match=r"reference run s has no value for it \(outcome FAIL\); compare against"):
        compare.compare_runs(stopped, a)


def test_a_realtime_runs_loop_figures_are_compared_and_a_lockstep_runs_are_not():
    loop = {"late_max_us": 80.0, "late_over_200us": 0, "late_over_period": 0, "missed": 3, "late_p99_us": 2.0,
            "work_p99_us": 9.0}  # fmt: skip
    rt = compare.values(_run_dir("rt", M, realtime=True, loop=loop))
    assert rt["missed_ticks"] == 3 and rt["late_max_us"] == 80.0 and rt["s1rms_mm"] == 1.0
    assert set(compare.REALTIME_FIGURES) <= set(rt)
    assert compare.values(_run_dir("ls", M, realtime=False, loop=loop)) == M
    worse = _run_dir("rt2", M, realtime=True, loop={**loop, "late_max_us": 500.0})
    c = compare.compare_runs(_run_dir("rt", M, realtime=True, loop=loop), worse, metrics=["late_max_us"])
    assert [m.name for m in c.regressed] == ["late_max_us"]


def test_the_parameters_compared_are_what_was_asked_for_not_what_differs_between_any_two_runs():
    a = _run_dir("a", M, counts={"reads": 1}, source="one.yaml")
    b = _run_dir("b", M, seed=2, kp=30.0, counts={"reads": 2}, source="two.yaml")
    assert compare.parameter_diff(a, b) == [
        ("controller.params.kp_v_per_m", 60.0, 30.0),
        ("profile.seed", 1, 2),
        ("seed", 1, 2),
    ]
    assert compare.parameter_diff(a, _run_dir("c", M, counts={"reads": 9}, source="three.yaml")) == []
    # a field only one run has shows None for the other
    rt = _run_dir("rt", M, realtime=True)
    assert compare.asked_for(a)["realtime"] is None and ("realtime", None, True) in compare.parameter_diff(a, rt)
    assert compare.asked_for(a)["backend.h_sim_s"] == 1e-4 and "backend.counts.reads" not in compare.asked_for(a)


def test_the_gated_metrics_as_junit_cases_a_regression_a_failure():
    a, b = _run_dir("a", M), _run_dir("b", {**M, "s1rms_mm": 1.2})
    cases = compare.junit_cases(compare.compare_runs(a, b, tolerance=0.05))
    assert [(c.classname, c.name) for c in cases] == [
        ("rig.compare.short_baseline_seed_1", "s1rms_mm"),
        ("rig.compare.short_baseline_seed_1", "s1m_mm"),
    ]
    assert cases[0].failure == "s1rms_mm regressed: A 1 -> B 1.2 (tolerance 0.05)" and cases[1].failure is None
    assert cases[0].properties == {"a": 1.0, "b": 1.2, "ratio": 1.2, "tolerance": 0.05, "verdict": "regressed"}


def test_the_comparison_text_says_what_changed_and_the_gates_verdict():
    a, same = _run_dir("a", M), _run_dir("b", M)
    text = compare.comparison_text(compare.compare_runs(a, same))
    lines = text.splitlines()
    assert lines[:2] == ["A  a  short × baseline (seed 1): PASS", "B  b  short × baseline (seed 1): PASS"]
    assert "what changed: nothing (same profile, controller, parameters, backend, seed and versions)" in lines
    assert lines[-1] == "no regression beyond 0.05 (5%) in s1rms_mm, s1m_mm"
    worse = _run_dir("c", {**M, "s1rms_mm": 1.5, "s1m_mm": None}, kp=30.0)
    text = compare.comparison_text(compare.compare_runs(a, worse, tolerance=0.1))
    assert "what changed (1)" in text
    assert next(ln for ln in text.splitlines() if ln.startswith("controller.")).split() == [
        "controller.params.kp_v_per_m", "60", "30"
    ]  # fmt: skip
    row = next(ln for ln in text.splitlines() if ln.startswith("s1rms_mm"))
    assert row.split() == ["s1rms_mm", "gate", "1", "1.5", "1.5000", "+0.5", "regressed"]
    row = next(ln for ln in text.splitlines() if ln.startswith("s1m_mm"))
    assert row.split() == ["s1m_mm", "gate", "2", "–", "–", "–", "missing", "in", "B"]
    assert text.splitlines()[-1] == "REGRESSED beyond 0.1 (10%): s1rms_mm 1 -> 1.5; s1m_mm 2 -> –"


def test_a_long_value_is_cut_and_none_is_a_dash():
    assert compare._fmt(None) == "–" and compare._fmt(1 / 3) == "0.333333" and compare._fmt(7) == "7"
    assert compare._fmt("x" * 61) == "x" * 57 + "…" and compare._fmt("x" * 60) == "x" * 60
