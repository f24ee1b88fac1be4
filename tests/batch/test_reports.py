"""The reports the batch commands write, byte for byte against golden files (tests/golden/): the suite's summary,
table and JUnit file, Table 3 of the paper suite (seed 1, recorded from a real run), a campaign's summary, a tune's
summary and best gains, a readings study's readings.md and analysis, and identify.md with its overlay and JSON.

Each input is fixed (a recorded summary, or rows made here from a seeded generator), so a report that changes by a
byte fails; a change meant to change a report regenerates its golden file with
``PYTHONPATH=tests python tests/batch/test_reports.py``.
"""

from __future__ import annotations

import json
import re
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import STUDY_CASE, TESTS

GOLDEN = TESTS / "golden"
PAPER_SUITE = GOLDEN / "paper_suite_summary.json"


def _paper_suite(tmp: Path) -> dict:
    """The paper suite's summary (seed 1), its run records reduced to the controller parameters Table 3 reads."""
    summary = json.loads(PAPER_SUITE.read_text())
    for r in summary["runs"]:
        d = tmp / r["out_dir"]
        d.mkdir(parents=True)
        (d / "record.json").write_text(json.dumps({"controller": {"name": r["controller"], "params": r["params"]}}))
        r["out_dir"] = str(d)
    return summary


def _machine_free(xml: str) -> str:
    """A JUnit file without what differs between machines and commits: host name and versions."""
    xml = re.sub(r'hostname="[^"]*"', 'hostname="HOST"', xml)
    xml = re.sub(r'\n *<property name="rig\.commit" value="[^"]*" />', "", xml)  # absent outside a checkout
    return re.sub(r'(<property name="[a-z-]+\.(version|commit)" value=)"[^"]*"', r'\1"V"', xml)


def suite_reports(tmp: Path) -> dict[str, str]:
    from rig.batch.suite import summary_markdown, summary_table, write_junit
    from rig.batch.table3 import table3_markdown

    summary = _paper_suite(tmp)
    summary.setdefault("started_utc", "2026-01-01T12:00:00.000000Z")  # the recorded summary predates the field
    summary.setdefault("metric_windows_s", [12.0])  # so do the windows (the paper's cases: 12 s)
    summary.setdefault("uut", {"dut": "SN-0042", "operator": "alice", "station": None})  # and the unit (issue 27)
    write_junit(summary, tmp / "junit.xml")
    junit = _machine_free((tmp / "junit.xml").read_text().replace(str(tmp), "TMP"))
    interrupted = dict(summary, interrupted=True, runs=summary["runs"][:7])
    interrupted["runs"][3] = dict(interrupted["runs"][3], outcome="ABORTED", reason="interrupted")
    return {
        "suite_summary.md": summary_markdown(summary),
        "suite_summary_interrupted.md": summary_markdown(interrupted),
        "suite_table.txt": summary_table(summary),
        "suite_junit.xml": junit,
        "table3.md": table3_markdown(summary),
        "table3_arc_and_plus.md": table3_markdown(
            dict(
                summary,
                controllers=["arc", "arnnc_plus"],
                runs=[r for r in summary["runs"] if r["controller"] in ("arc", "arnnc_plus")],
            )
        ),
        "table3_without_arnnc_plus.md": table3_markdown(
            dict(
                summary,
                controllers=["drc", "arc", "arnnc"],
                runs=[r for r in interrupted["runs"] if r["controller"] != "arnnc_plus"],
            )
        ),
    }


def _campaign_rows() -> list[dict]:
    rng = np.random.default_rng(7)
    rows = []
    for i in range(60):
        c = ("arc", "arnnc", "drc")[i % 3]
        p = ("sine_025hz", "step")[(i // 3) % 2]
        v = float(rng.lognormal(0.0, 0.6)) * (1.0, 0.4, 2.0)[i % 3]
        outcome = "ERROR" if i % 17 == 5 else ("PASS" if v < 1.2 else "FAIL")
        rows.append(
            {
                "key": f"{i:016x}",
                "point": i // 6,
                "profile": p,
                "plant.params.fc_ext_n": float(30 + 2 * (i // 6)),
                "friction": int(i % 4),
                "controller": c,
                "seed": 1 + i % 2,
                "outcome": outcome,
                "reason": "boom at 1.000 s" if outcome == "ERROR" else "",
                "s1rms_mm": None if outcome == "ERROR" else v,
                "s1m_mm": None if outcome == "ERROR" else 2.5 * v,
                # a campaign resumed with another --dut: the summary names both, with their counts
                "dut": "SN-A" if i < 40 else "SN-B",
                "operator": "alice",
                "station": "bench-7",
            }
        )
    return rows


def campaign_reports(tmp: Path) -> dict[str, str]:
    from rig.batch.campaign.report import stats_table, write_summary

    rows = _campaign_rows()
    meta = {
        "campaign": "golden",
        "counts": {k: sum(r["outcome"] == k for r in rows) for k in ("PASS", "FAIL", "ERROR", "ABORTED")},
        "runs_planned": 64,
        "interrupted": True,
        "wall_s": 12.345,
        "runs_this_time": 50,
        "runs_done_before": 10,
        "swept_columns": ["plant.params.fc_ext_n", "friction"],
    }
    stats = write_summary(rows, meta, tmp)
    many_errors = [dict(r, outcome="ERROR", reason=f"error {i}") for i, r in enumerate(rows[:25])]
    (tmp / "e").mkdir()
    write_summary(many_errors, dict(meta, interrupted=False, swept_columns=[]), tmp / "e")
    return {
        "campaign_summary.md": (tmp / "summary.md").read_text(),
        "campaign_summary_errors.md": (tmp / "e" / "summary.md").read_text(),
        "campaign_stats.txt": stats_table(stats["controllers"], fmt="simple"),
        "campaign_stats.json": json.dumps(stats, indent=1, sort_keys=True),
    }


def _tune_summary() -> dict:
    base = {
        "trial": 0,
        "value": 0.51234,
        "params": {"controller.params.arc.k1_per_s": 25.0, "controller.params.arc.x": "a"},
    }
    best = {
        "trial": 17,
        "value": -0.1234567,
        "params": {"controller.params.arc.k1_per_s": 68.123456789, "controller.params.arc.x": "b"},
        "metric_mean": 0.3,
        "n_errors": 0,
    }
    val = {
        "seeds": [1, 2, 3],
        "base": {"mean": 1.5412, "metric": "s1rms_mm", "per_profile": {"step": 1.2, "sine_025hz": 1.9}},
        "best": {"mean": 0.245, "metric": "s1rms_mm", "per_profile": {"step": 0.2, "sine_025hz": None}},
        "change_pct": -84.1,
    }
    return {
        "tune": "golden",
        "objective": {"metric": "s1rms_mm", "aggregate": "mean_log", "error_penalty": 1000.0},
        "profiles": ["step", "sine_025hz"],
        "seeds": [1],
        "trials_per_controller": 40,
        "wall_s": 961.4,
        "interrupted": False,
        "storage": "sqlite:///DIR/study.db",
        "controllers": {
            "arc": {
                "trials_complete": 40,
                "best": best,
                "base": base,
                "validation": val,
                "figures": ["history_arc.png"],
            },
            "arnnc": {"trials_complete": 0},
            "drc": {"trials_complete": 3, "best": dict(best, params={"controller.params.drc.k1_per_s": 3})},
        },
    }


def tune_reports(tmp: Path) -> dict[str, str]:
    from rig.batch.tune import report

    summary = _tune_summary()
    tune = SimpleNamespace(
        spec=SimpleNamespace(objective=SimpleNamespace(aggregate="mean_log", metric="s1rms_mm"), seeds=[1, 2]),
        bases=[({}, SimpleNamespace(name="step"), ""), ({}, SimpleNamespace(name="sine_025hz"), "")],
        overrides=("plant.preset=realistic", "controller.params.arc.k2=200", "controller.params.drc.k2=5"),
        source=Path("profiles/campaigns/tune.yaml"),
    )
    report.write_best(tune, summary["controllers"], tmp, summary)
    return {
        "tune_summary.md": report.summary_markdown(summary),
        "tune_best.yaml": (tmp / "best.yaml").read_text(),
    }


STUDY = """
schema_version: 1
name: golden_study
suite: suite.yaml
controllers: [drc, arc, arnnc]
seeds: [1, 2]
readings:
  - {name: shipped, shipped: true}
  - {name: defaults, label: A7, description: "the controllers' defaults"}
  - {name: far, label: A26, literal: false, why: "a reason", set: {friction_at_reference: true}}
  - name: payload
    literal: false
    set: {declared_payload_kg: "$plant.payload_kg", k2_scaling: theta1min}
    set_for: {arc: {td_h0_s: 1.0e-05}}
variants:
  controller: arnnc_plus
  extra_cases: [{name: longer, profile: sine_025hz.yaml, description: a longer run, overrides: [duration_s=3]}]
  items:
    - {name: all}
    - {name: no_leakage, set: {w_leakage_per_s: 0}}
generalisation:
  controllers: [arc, arnnc]
  seeds: [1]
  cases:
    - {name: slow, profile: sine_025hz.yaml, description: slower, overrides: [reference.frequency_hz=1.0]}
    - name: heavy
      profile: sine_025hz.yaml
      overrides: [plant.payload_kg=3, "controller.params.{c}.declared_payload_kg=$plant.payload_kg"]
warm_start: {controllers: [arnnc], cases: [sine_025hz], seeds: [1, 2]}
"""

_SIGNATURES = [
    {"on_stop_low": 0.2, "on_stop_high": 0.0, "valve_sat": 0.05},
    {"osc": 0.6, "f_osc_hz": 16.0, "hf": 0.8, "w_bound": 0.2},
    {"osc": 0.1, "f_osc_hz": 16.0, "hf": 0.8, "hunt": 0.3},
    {"stick": 0.2, "s3_rms_bar": 0.2, "theta_bound": {"theta1": ["min", 1.0], "theta2": ["max", 0.2]}},
    {"bias": -0.9, "mean_mm": -5.0, "reversal_power": 0.8, "reversal_time": 0.2, "reversal_half_s": 0.25},
    {"rest_power": 0.9, "rest_time": 0.3},
    {"peak_at_reversal": True},
    {"bias": 0.1},
    {},
]


def study_reports(tmp: Path) -> dict[str, str]:
    from rig.batch.study.ranking import analyse
    from rig.batch.study.report import readings_markdown
    from rig.batch.study.runner import plan
    from rig.batch.study.spec import load_study

    (tmp / "sine_025hz.yaml").write_text(STUDY_CASE.format(name="sine_025hz", payload=0))
    (tmp / "load_5kg.yaml").write_text(STUDY_CASE.format(name="load_5kg", payload=5))
    (tmp / "suite.yaml").write_text(
        "schema_version: 1\nname: toy\ncontrollers: [drc]\nprofiles: [sine_025hz.yaml, load_5kg.yaml]\n"
    )
    (tmp / "study.yaml").write_text(textwrap.dedent(STUDY))
    study = load_study(tmp / "study.yaml")
    tasks = plan(study)
    rng = np.random.default_rng(3)
    scale = {"drc": 0.9, "arc": 0.6, "arnnc": 0.2, "arnnc_plus": 0.15}
    rows = []
    for i, t in enumerate(tasks):
        s1 = float(scale[t.controller] * rng.lognormal(0.0, 0.5)) * (3.0 if t.case == "load_5kg" else 1.0)
        outcome = "ERROR" if i % 23 == 7 else ("PASS" if s1 < 1 else "FAIL")
        sig = dict(_SIGNATURES[i % len(_SIGNATURES)])
        if t.section == "warm_start":
            sig.update(s1rms_first_period_mm=s1 * (8.0 if t.role == "cold" else 1.0), s1rms_0_10s_mm=s1 * 2)
        rows.append(
            {
                "profile": t.case,
                "controller": t.controller,
                "seed": t.seed,
                "outcome": outcome,
                "reason": "interlock: chamber pressure pb = 700 kPa at t = 1.2 s" if outcome == "ERROR" else "ok",
                "metrics": {} if outcome == "ERROR" else {"s1rms_mm": s1},
                "out_dir": f"runs/{t.key}",
                "wall_s": 1.0 + i / 100,
                "signature": sig,
                "section": t.section,
                "group": t.group,
                "case": t.case,
                "role": t.role,
            }
        )
    result = {
        "source": "study.yaml",
        "runs": rows,
        "wall_s": 123.4,
        "jobs": 2,
        "run_wall_sum_s": sum(r["wall_s"] for r in rows),
        "interrupted": True,
    }
    result["analysis"] = analyse(study, rows)
    return {
        "study_plan.txt": "\n".join(f"{t.key} {' '.join(t.overrides)} {t.warm_from}" for t in tasks) + "\n",
        "study_readings.md": readings_markdown(study, result),
        "study_analysis.json": json.dumps(result["analysis"], indent=1, sort_keys=True),
    }


def identify_reports(tmp: Path, monkeypatch) -> dict[str, str]:
    from rig.identify import report
    from rig.identify.base import Base
    from rig.identify.stats import ParamResult

    monkeypatch.setattr("rig.record.files.utc_now", lambda: "2025-01-01T00:00:00.000000Z")

    def rec(name, signals, n, segments):
        return SimpleNamespace(
            name=name,
            path=Path("logs") / name,
            record={"controller": {"name": "arnnc"}, "backend": {"name": "sim"}},
            signals=signals,
            n=n,
            duration_s=(n - 1) * 1e-3,
            starts=np.arange(segments + 1),
        )

    recs = [rec("chirp", ("x", "pa", "pb"), 60001, 120), rec("steps", ("x",), 20001, 40)]
    params = [
        ParamResult("fc_ext_n", 40.0, 43.21, 0.5, "determined"),
        ParamResult("fs_ext_n", 50.0, 0.000123, 0.0000456, "determined", note="the cost along it is rugged"),
        ParamResult("v0a_m3", 1e-6, 2.5e-6, 1e-7, "determined", note="rugged too"),
        ParamResult("stop_k_n_m", 1e6, None, None, "not determined", "the residuals do not depend on it"),
        ParamResult("u_null_v", 0.0, 0.0, 0.0, "determined"),
    ]
    rms = {
        "chirp": {
            "base": {"x_m": 1.2e-4, "pa_pa": 1500.0, "pb_pa": 1700.0},
            "fit": {"x_m": 2.1e-5, "pa_pa": 400.0, "pb_pa": 420.0},
        },
        "steps": {"base": {"x_m": 3e-4}, "fit": {"x_m": 5e-5}},
    }
    corr = np.array([[1.0, 0.95, -0.2, np.nan], [0.95, 1.0, 0.1, 0.0], [-0.2, 0.1, 1.0, 0.5], [np.nan, 0.0, 0.5, 1.0]])
    res = SimpleNamespace(
        params=params,
        offsets={"chirp": (120.0, 5.0, -340.0, 6.0)},
        stats={"rank": 3, "condition": 1.234e5, "singular_values": [10.0, 1.0, 1e-4], "corr": corr},
        rms=rms,
        rms_sigma={"base": 5.4321, "fit": 1.0123},
        labels=["fc_ext_n", "fs_ext_n", "v0a_m3", "chirp:pa_offset_pa"],
        evals=321,
        eval_ms_median=12.34,
        iterations=9,
        wall_s=98.7,
        problem=SimpleNamespace(sigma_x=3.2e-6, sigma_p=450.0, n_rows=180003),
    )
    base = Base("profiles/identify/chirp.yaml", "faithful", {"fc_ext_n": 40.0})
    settings = {
        "segment_s": 0.5,
        "smooth_ms": {"chirp": [50.0, 50.0], "steps": [5.0, 5.0]},
        "start_speed_mps": 0.02,
        "threads": 2,
    }
    validation = [
        {
            "name": "held",
            "open_loop": {
                "base": {"x_m": 2e-4, "pa_pa": 1000.0, "pb_pa": 900.0},
                "fit": {"x_m": 4e-5, "pa_pa": 500.0, "pb_pa": 450.0},
            },
            "seed_offset": 1000,
            "closed_loop": {
                "recorded": {"s1rms_mm": 0.5, "s1m_mm": None},
                "calibrated": {"s1rms_mm": 0.52, "s1m_mm": 1.1},
                "base": {"s1rms_mm": 0.9, "s1m_mm": None},
                "controller": "arnnc",
                "seed": 1001,
            },
        },
        {"name": "other", "open_loop": {"base": {"x_m": 1e-4}, "fit": {"x_m": 3e-5}}, "closed_loop_note": "No check."},
    ]
    report.write_plant_fit(tmp / "plant_fit.yaml", res, base, recs)
    report.write_json(tmp / "identify.json", res, base, settings, validation)
    none_fitted = SimpleNamespace(**{**res.__dict__, "params": params[3:4], "offsets": {}})
    report.write_plant_fit(tmp / "none.yaml", none_fitted, Base("b.yaml", "realistic", {}), recs[:1])
    return {
        "identify.md": report.report_markdown(res, base, recs, settings, validation, ["fit_chirp.png"]),
        "identify_no_validation.md": report.report_markdown(none_fitted, base, recs, settings, [], []),
        "identify_plant_fit.yaml": (tmp / "plant_fit.yaml").read_text(),
        "identify_none_fitted.yaml": (tmp / "none.yaml").read_text(),
        "identify.json": (tmp / "identify.json").read_text(),
    }


def _all(tmp: Path, monkeypatch) -> dict[str, str]:
    out: dict[str, str] = {}
    for name, make in (("suite", suite_reports), ("campaign", campaign_reports), ("tune", tune_reports)):
        (tmp / name).mkdir()
        out.update(make(tmp / name))
    (tmp / "study").mkdir()
    out.update(study_reports(tmp / "study"))
    (tmp / "identify").mkdir()
    out.update(identify_reports(tmp / "identify", monkeypatch))
    return out


REPORTS = (
    ["suite_summary.md", "suite_summary_interrupted.md", "suite_table.txt", "suite_junit.xml", "table3.md"]
    + ["table3_arc_and_plus.md"]
    + ["table3_without_arnnc_plus.md", "campaign_summary.md", "campaign_summary_errors.md", "campaign_stats.txt"]
    + ["campaign_stats.json", "tune_summary.md", "tune_best.yaml", "study_plan.txt", "study_readings.md"]
    + ["study_analysis.json", "identify.md", "identify_no_validation.md", "identify_plant_fit.yaml"]
    + ["identify_none_fitted.yaml", "identify.json"]
)


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        return _all(tmp_path_factory.mktemp("reports"), mp)


def test_table3_names_the_metric_window_the_overrides_left(tmp_path):
    from rig.batch.table3 import table3_markdown

    summary = _paper_suite(tmp_path)
    text = table3_markdown(dict(summary, metric_windows_s=[2.0], overrides=["metrics.window_s=2"]))
    assert "Metrics over the last 2 s from the measured position" in text and "the paper's is 12 s" in text
    assert "last 12 s" not in text  # it said "the last 12 s" whatever the window


def test_a_resume_with_nothing_left_says_so_not_zero_seconds_and_counts_take_their_plural():
    from rig.batch.campaign.report import this_time
    from rig.core.formats import count_of

    assert this_time({"runs_this_time": 0, "runs_done_before": 8, "wall_s": 0.01}) == (
        "all 8 runs done before (nothing left to run this time)"
    )
    assert this_time({"runs_this_time": 1, "runs_done_before": 0, "wall_s": 2.0}) == "1 run this time in 2.0 s wall"
    assert [count_of(n, "run") for n in (0, 1, 8)] == ["0 runs", "1 run", "8 runs"]


def test_every_report_is_compared(reports):
    assert sorted(reports) == sorted(REPORTS)


@pytest.mark.parametrize("name", REPORTS)
def test_report_is_byte_for_byte_the_golden_one(reports, name):
    assert reports[name] == (GOLDEN / name).read_text(), f"{name} differs from tests/golden/{name}"


if __name__ == "__main__":  # regenerate the golden files (only when a report is meant to change)
    import tempfile

    with tempfile.TemporaryDirectory() as d, pytest.MonkeyPatch.context() as mp:
        for name, text in _all(Path(d), mp).items():
            (GOLDEN / name).write_text(text)
            print(f"wrote {GOLDEN / name}", file=sys.stderr)


def test_campaign_figure_axes_name_the_field_and_its_unit():
    from rig.batch.campaign.report import axis_label

    assert axis_label("plant.params.fc_ext_n") == "plant.params.fc_ext_n (N)"
    assert axis_label("plant.payload_kg") == "plant.payload_kg (kg)" and axis_label("s1rms_mm") == "s1rms_mm (mm)"
    assert axis_label("friction") == "friction" and axis_label("controller.params.arc.k2") == "controller.params.arc.k2"


def test_a_summary_from_before_the_unit_under_test_was_kept_has_no_line_for_it(tmp_path):
    from rig.batch.campaign.report import write_summary
    from rig.batch.suite import summary_markdown

    summary = json.loads(PAPER_SUITE.read_text())  # recorded before issue 27: no uut
    summary.setdefault("started_utc", "2026-01-01T12:00:00.000000Z")
    assert "uut" not in summary and "Unit under test" not in summary_markdown(summary)
    rows = [{k: v for k, v in r.items() if k not in ("dut", "operator", "station")} for r in _campaign_rows()]
    meta = {"campaign": "old", "counts": {k: sum(r["outcome"] == k for r in rows) for k in ("PASS", "FAIL", "ERROR",
            "ABORTED")}, "runs_planned": 60, "interrupted": False, "wall_s": 1.0, "runs_this_time": 60,
            "runs_done_before": 0}  # fmt: skip
    write_summary(rows, meta, tmp_path)
    assert "Unit under test" not in (tmp_path / "summary.md").read_text()
