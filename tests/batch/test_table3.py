"""Table 3 report, figures and warm starts: the pieces `rig suite` and `rig run --warm-start` add for the paper."""

from __future__ import annotations

import json

import pytest
from helpers import REPO, SHORT_PROFILE, make_profile

from rig.batch.suite import load_suite, run_suite
from rig.batch.table3 import table3_markdown, write_paper_report
from rig.core.errors import InputError
from rig.run.plan import RunRequest
from rig.run.supervisor import run


def _fake_summary(tmp_path, outcome="PASS"):
    runs = []
    for i, c in enumerate(("drc", "arc", "arnnc")):
        runs.append(
            {
                "profile": "sine_025hz",
                "controller": c,
                "outcome": outcome,
                "reason": "x",
                "metrics": {"s1rms_mm": [0.8, 0.5, 0.2][i], "s1m_mm": 2.0, "s1r_pct": 0.5},
                "out_dir": str(tmp_path / c),
            }
        )
    return {"suite": "t", "controllers": ["drc", "arc", "arnnc"], "seed": 1, "overrides": [], "runs": runs}


def test_table3_lists_sim_beside_paper_and_checks_the_goals(tmp_path):
    md = table3_markdown(_fake_summary(tmp_path))
    assert "| 90 sin(0.5πt − 0.5π), free | arnnc | PASS | 0.2000 | 0.1901 | 1.05 |" in md
    assert "Ordering ARNNC < ARC < DRC holds in 1 of 1 cases" in md
    assert "at or below the paper's in 0 of 1" in md


def test_table3_is_not_written_for_other_suites(tmp_path):
    s = _fake_summary(tmp_path)
    for r in s["runs"]:
        r["profile"] = "my_case"
    assert write_paper_report(s, tmp_path) == ([], [])


@pytest.mark.slow
def test_the_paper_suite_writes_table3_and_figures(tmp_path):
    suite = load_suite(REPO / "profiles" / "paper" / "suite.yaml")
    summary = run_suite(suite, ["drc", "arc", "arnnc"], tmp_path, jobs=2, progress=False)
    assert (tmp_path / "table3.md").exists() and (tmp_path / "fig_step_tracking.png").exists()
    assert len(list(tmp_path.glob("fig_*_error.png"))) == 8
    assert summary["counts"]["ERROR"] == 0


def test_a_two_case_paper_suite_writes_table3_and_figures(tmp_path):
    s = tmp_path / "suite.yaml"
    src = REPO / "profiles" / "paper"
    s.write_text(
        f"schema_version: 1\nname: mini\ncontrollers: [drc, arnnc]\nprofiles: [{src / 'step.yaml'}, "
        f"{src / 'sine_05hz.yaml'}]\noverrides: [duration_s=14, metrics.window_s=6]\n"
    )
    summary = run_suite(load_suite(s), ["drc", "arnnc"], tmp_path / "out", jobs=1, progress=False)
    out = tmp_path / "out"
    assert summary["overrides"] == ["duration_s=14", "metrics.window_s=6"]
    assert (out / "table3.md").exists() and (out / "fig_step_tracking.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "fig_sine_05hz_error.png").exists()
    assert "| Smoothed step ±90 mm | arnnc |" in (out / "table3.md").read_text()


def test_warm_start_starts_from_the_saved_state(tmp_path):
    prof = make_profile(SHORT_PROFILE)
    cold = run(RunRequest(prof, controller="arnnc", out_dir=tmp_path / "cold"))
    state = json.loads((cold.out_dir / "controller_state.json").read_text())
    assert len(state["wq"]) == 48 and any(w != 0 for w in state["wq"])
    warm = run(RunRequest(prof, controller="arnnc", out_dir=tmp_path / "warm", warm_start=cold.out_dir))
    assert warm.record["controller"]["warm_start"]["theta"] == state["theta"]
    import pyarrow.parquet as pq

    t = pq.read_table(warm.out_dir / "signals.parquet")
    assert t.column("ctrl_wq_norm").to_numpy()[0] == pytest.approx(sum(w * w for w in state["wq"]) ** 0.5, rel=0.05)


def test_warm_start_errors_are_input_errors(tmp_path):
    prof = make_profile(SHORT_PROFILE)
    with pytest.raises(InputError, match="no controller_state.json"):
        run(RunRequest(prof, controller="arc", out_dir=tmp_path / "a", warm_start=tmp_path))
    src = run(RunRequest(prof, controller="arnnc", out_dir=tmp_path / "src"))
    with pytest.raises(InputError, match="learns nothing"):
        run(RunRequest(prof, controller="drc", out_dir=tmp_path / "b", warm_start=src.out_dir))
    other = make_profile(SHORT_PROFILE.replace("frequency_hz: 0.5", "frequency_hz: 0.25"))
    with pytest.raises(InputError, match="RBF centres differ"):
        run(RunRequest(other, controller="arnnc", out_dir=tmp_path / "c", warm_start=src.out_dir))
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "controller_state.json").write_text("{nope")
    with pytest.raises(InputError, match="not a readable JSON"):
        run(RunRequest(prof, controller="arc", out_dir=tmp_path / "d", warm_start=tmp_path / "bad"))


def test_convergence_window_defaults_to_one_reference_period(tmp_path):
    res = run(RunRequest(make_profile(SHORT_PROFILE), out_dir=tmp_path / "r"))
    assert res.record["metrics"]["convergence_window_s"] == 2.0  # 0.5 Hz: max(2 s, 2 s)
    prof = make_profile(
        SHORT_PROFILE.replace("frequency_hz: 0.5", "frequency_hz: 0.25"), ["duration_s=6", "metrics.window_s=5"]
    )
    assert run(RunRequest(prof, out_dir=tmp_path / "q")).record["metrics"]["convergence_window_s"] == 4.0


def test_table3_names_the_readings_that_differ_from_the_literal_text(tmp_path):
    s = _fake_summary(tmp_path)
    for r in s["runs"]:
        d = tmp_path / r["controller"]
        d.mkdir()
        params = {"friction_at_reference": r["controller"] != "drc", "declared_payload_kg": 0.0}
        (d / "record.json").write_text(json.dumps({"controller": {"name": r["controller"], "params": params}}))
    md = table3_markdown(s)
    assert "- A26 `friction_at_reference: true` (literal: `false`)" in md
    assert "the Coulomb friction term at the reference velocity ẋ1r; ARC, ARNNC, all cases. Why:" in md.replace(
        "— Coulomb", "— the Coulomb"
    )
    assert "declared_payload_kg" not in md  # at its literal value: not a departure


def test_table3_compares_arnnc_plus_with_the_papers_arnnc(tmp_path):
    s = _fake_summary(tmp_path)
    s["controllers"].append("arnnc_plus")
    s["runs"].append(
        {
            "profile": "sine_025hz",
            "controller": "arnnc_plus",
            "outcome": "PASS",
            "reason": "",
            "metrics": {"s1rms_mm": 0.1, "s1m_mm": 0.5, "s1r_pct": 0.1},
            "out_dir": str(tmp_path / "p"),
        }
    )
    md = table3_markdown(s)
    assert "| 90 sin(0.5πt − 0.5π), free | arnnc_plus | PASS | 0.1000 | 0.1901 | 0.53 |" in md
    assert "| 90 sin(0.5πt − 0.5π), free | 0.1000 | 0.1901 | 0.53 | yes | yes | yes |" in md
    assert "at or below the paper's ARNNC in 1 of 1 cases, below this rig's ARC in 1 of 1" in md
