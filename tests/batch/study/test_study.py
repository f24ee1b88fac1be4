"""The readings study: planning (a reading on a clean base), the analysis (ordering, 2× of the paper, ERROR, the
rule), the physical reasons derived from a run's signature, readings.md end to end on a toy study, and the CLI."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from helpers import STUDY_CASE, rig

from rig.batch.study.ranking import case_findings, rank_key, reading_stats
from rig.batch.study.runner import plan, run_study
from rig.batch.study.signature import physical_reason
from rig.batch.study.spec import GeneralCase, Study, general_overrides, load_study, reading_overrides
from rig.core.errors import ProfileError


def _toy(tmp_path, readings: str, extra: str = "") -> Study:
    """A study over two short cases named like the paper's (so the paper's Table 3 applies)."""
    (tmp_path / "sine_025hz.yaml").write_text(STUDY_CASE.format(name="sine_025hz", payload=0))
    (tmp_path / "load_5kg.yaml").write_text(STUDY_CASE.format(name="load_5kg", payload=5))
    (tmp_path / "suite.yaml").write_text(
        "schema_version: 1\nname: toy\ncontrollers: [drc]\nprofiles: [sine_025hz.yaml, load_5kg.yaml]\n"
    )
    (tmp_path / "study.yaml").write_text(
        "schema_version: 1\nname: toy_study\nsuite: suite.yaml\ncontrollers: [drc, arc, arnnc]\nseeds: [1]\n"
        + "readings:\n"
        + textwrap.indent(textwrap.dedent(readings), "  ")
        + textwrap.dedent(extra)
    )
    return load_study(tmp_path / "study.yaml")


READINGS = """
- {name: shipped, shipped: true}
- {name: defaults}
- {name: far, label: A26, literal: false, set: {friction_at_reference: true}}
- {name: payload, literal: false, set: {declared_payload_kg: "$plant.payload_kg", k2_scaling: theta1min}}
"""


def test_a_reading_is_applied_on_a_clean_base(tmp_path):
    st = _toy(tmp_path, READINGS)
    load = next(p for p in st.cases if p.name == "load_5kg")
    far = reading_overrides(st, st.spec.readings[2], load)
    # every field any reading touches is reset to each controller's default, then the reading's own values
    assert "controller.params.arc.friction_at_reference=true" in far
    assert "controller.params.arc.declared_payload_kg=0.0" in far and "controller.params.drc.k2_scaling=none" in far
    pay = reading_overrides(st, st.spec.readings[3], load)
    assert "controller.params.arnnc.declared_payload_kg=5.0" in pay  # the case's declared payload
    assert "controller.params.arnnc.friction_at_reference=false" in pay
    assert reading_overrides(st, st.spec.readings[0], load) == []  # shipped: nothing


def test_a_generalisation_override_keeps_its_text_and_resolves_the_payload(tmp_path):
    _toy(tmp_path, "- {name: defaults}\n")  # the case files
    case = GeneralCase(
        name="heavy",
        profile="sine_025hz.yaml",
        overrides=[
            "plant.payload_kg=3",
            "controller.params.{c}.k2=200",
            "controller.params.{c}.declared_payload_kg=$plant.payload_kg",
        ],
    )
    over = general_overrides(["arc", "baseline"], case, tmp_path / "sine_025hz.yaml")
    assert "controller.params.arc.k2=200" in over  # as written: a number, not the text '200'
    assert "controller.params.arc.declared_payload_kg=3.0" in over
    assert not any("baseline" in o for o in over)  # only the controllers that have the field


def test_a_bad_reading_is_one_line_naming_it(tmp_path):
    with pytest.raises(ProfileError, match=r"readings\.bad: .*controller\.params\.drc\.no_such_gain: unknown field"):
        _toy(tmp_path, "- {name: bad, set: {no_such_gain: 1}}\n")
    with pytest.raises(ProfileError, match=r"readings\.bad: .*\$plant\.mass"):
        _toy(tmp_path, '- {name: bad, set: {declared_payload_kg: "$plant.mass"}}\n')
    with pytest.raises(ProfileError, match="two readings share the name"):
        _toy(tmp_path, "- {name: a}\n- {name: a}\n")
    with pytest.raises(ProfileError, match=r"warm_start\.cases: 'step' is not a case"):
        _toy(tmp_path, "- {name: a}\n", "warm_start: {cases: [step]}\n")


def _row(case, c, seed, s1, outcome="PASS", sig=None, reason=""):
    return {
        "case": case,
        "controller": c,
        "seed": seed,
        "outcome": outcome,
        "reason": reason,
        "metrics": {"s1rms_mm": s1} if s1 is not None else {},
        "signature": sig or {},
    }


def test_reading_stats_count_ordering_paper_and_errors():
    rows = [
        # sine_025hz: paper 0.854 / 0.629 / 0.190; ordered and ARNNC below the paper on seed 1; seed 2 ARNNC > ARC
        _row("sine_025hz", "drc", 1, 0.8),
        _row("sine_025hz", "arc", 1, 0.3),
        _row("sine_025hz", "arnnc", 1, 0.15),
        _row("sine_025hz", "drc", 2, 0.8),
        _row("sine_025hz", "arc", 2, 0.3),
        _row("sine_025hz", "arnnc", 2, 0.35),
        # load_5kg: DRC 10× the paper, ARC an ERROR
        _row("load_5kg", "drc", 1, 12.0),
        _row("load_5kg", "arc", 1, None, "ERROR", reason="interlock: chamber pressure pb = 700 kPa at t = 1.2 s"),
        _row("load_5kg", "arnnc", 1, 0.2),
    ]
    st = reading_stats(rows, ["sine_025hz", "load_5kg"], [1, 2], ["drc", "arc", "arnnc"])
    assert st["ordering_per_seed"] == {1: 1, 2: 0}
    assert st["arnnc_at_or_below_paper_per_seed"] == {1: 2, 2: 0}
    assert st["errors"] == 1 and st["runs"] == 9
    assert st["within_2x"] == 7  # all but DRC at 12 mm and the ERROR (ARNNC 0.35 <= 2 × 0.19)
    f = case_findings(rows, "load_5kg", [1], ["drc", "arc", "arnnc"])
    assert "ARC ERROR (s1)" in f["failed"] and f["why"].startswith("ended ERROR: interlock: chamber pressure")
    g = case_findings(rows, "sine_025hz", [1, 2], ["drc", "arc", "arnnc"])
    assert g["failed"] == ["ARNNC ≥ ARC (s2)", "ARNNC > paper (s2)"]
    assert case_findings(rows[:3], "sine_025hz", [1], ["drc", "arc", "arnnc"]) is None


def test_the_rule_ranks_errors_then_ordering_then_2x():
    a = {"errors": 0, "ordering": 10, "within_2x": 50, "arnnc_at_or_below_paper": 3, "sum_log_ratio": 9.0}
    b = {"errors": 0, "ordering": 12, "within_2x": 40, "arnnc_at_or_below_paper": 1, "sum_log_ratio": 20.0}
    c = {"errors": 1, "ordering": 20, "within_2x": 70, "arnnc_at_or_below_paper": 9, "sum_log_ratio": 1.0}
    rule = ["no_error", "ordering", "within_2x", "arnnc_at_or_below_paper"]
    assert sorted(["a", "b", "c"], key=lambda n: rank_key({"a": a, "b": b, "c": c}[n], rule)) == ["b", "a", "c"]
    assert sorted(["a", "b"], key=lambda n: rank_key({"a": a, "b": b}[n], ["within_2x"])) == ["a", "b"]


@pytest.mark.parametrize(
    "sig, outcome, reason, expect",
    [
        ({}, "ERROR", "interlock: measured position 101.0 mm at t = 1.932 s", "ended ERROR: interlock: measured"),
        ({"on_stop_low": 0.2, "on_stop_high": 0.0}, "PASS", "", "on the bottom cushion 20% of the window"),
        ({"osc": 0.6, "f_osc_hz": 16.0, "hf": 0.8}, "PASS", "", "an oscillation at 16.0 Hz holds 60% of the error"),
        ({"osc": 0.1, "f_osc_hz": 16.0, "hf": 0.8}, "PASS", "", "80% of the error's power above 3 Hz, no single"),
        ({"hunt": 0.3}, "PASS", "", "hunts while the reference rests (moving 30% of that time"),
        ({"stick": 0.2, "s3_rms_bar": 0.2}, "PASS", "", "stuck 20% of the time the reference moves (stiction); pre"),
        ({"theta_bound": {"theta1": ["min", 1.0]}, "bias": -0.9, "mean_mm": -5.0}, "FAIL", "", "θ̂1 at its min"),
        ({"bias": -0.9, "mean_mm": -5.0}, "FAIL", "", "a steady offset (mean s1 -5.00 mm)"),
        ({"peak_at_reversal": True}, "PASS", "", "the largest error at a velocity reversal"),
        ({"bias": 0.1}, "PASS", "", "a periodic residual error"),
    ],
)
def test_physical_reasons_come_from_the_signature(sig, outcome, reason, expect):
    assert expect in physical_reason(sig, outcome, reason)


def test_a_toy_study_end_to_end(tmp_path):
    extra = """
    variants:
      controller: arnnc_plus
      extra_cases: [{name: longer, profile: sine_025hz.yaml, overrides: [duration_s=3]}]
      items:
        - {name: all}
        - {name: no_leakage, set: {w_leakage_per_s: 0}}
    generalisation:
      controllers: [arnnc]
      seeds: [1]
      cases:
        - {name: slow, profile: sine_025hz.yaml, overrides: [reference.frequency_hz=1.0]}
        - name: heavy
          profile: sine_025hz.yaml
          overrides: [plant.payload_kg=3, "controller.params.{c}.declared_payload_kg=$plant.payload_kg"]
    warm_start: {controllers: [arnnc], cases: [sine_025hz], seeds: [1]}
    """
    st = _toy(tmp_path, READINGS, extra)
    tasks = plan(st)
    heavy = next(t for t in tasks if t.group == "heavy")
    assert "controller.params.arnnc.declared_payload_kg=3.0" in heavy.overrides
    res = run_study(st, tmp_path / "out", jobs=1, progress=False)
    assert len(res["runs"]) == len(tasks) == 4 * 2 * 3 + (2 * 2 + 2 * 2 + 2) + 2 + 3
    an = res["analysis"]
    assert an["winner"] in ("defaults", "far", "payload") and an["ranking"][-1] == "shipped"
    assert an["shipped_differs"] == [] if an["winner"] == "defaults" else an["shipped_differs"]
    md = (tmp_path / "out" / "readings.md").read_text()
    for head in (
        "## Readings",
        "**Winner under the rule",
        "## `arnnc_plus`: each modification",
        "## Beyond the paper",
        "## Warm start",
    ):
        assert head in md
    ws = an["warm_start"]["sine_025hz|arnnc"]["seeds"][0]
    assert ws["first_period"][0] > 0 and ws["first_period"][1] > 0  # measured, not asserted
    # signals are dropped, records kept
    rec = next((tmp_path / "out" / "runs").rglob("record.json"))
    assert not (rec.parent / "signals.parquet").exists()
    assert json.loads((tmp_path / "out" / "study.json").read_text())["runs_planned"] == len(tasks)


def test_cli_study_dry_run_and_bad_sections():
    r = rig("study", "profiles/paper/study.yaml", "--dry-run")
    assert r.returncode == 0, r.stderr
    assert "runs planned" in r.stdout
    r = rig("study", "profiles/paper/study.yaml", "--sections", "tables")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--sections" in r.stderr


@pytest.mark.system
def test_a_study_runs_in_the_suites_worker_processes(tmp_path):
    st = _toy(tmp_path, "- {name: defaults}\n", "warm_start: {controllers: [arnnc], cases: [sine_025hz], seeds: [1]}\n")
    res = run_study(st, tmp_path / "out", jobs=2, progress=False)
    assert len(res["runs"]) == 2 * 3 + 3 and not res["interrupted"]
    assert all(r["outcome"] in ("PASS", "FAIL") for r in res["runs"])
    warm = next(r for r in res["runs"] if r.get("role") == "warm")
    train = next(r for r in res["runs"] if r.get("role") == "train")
    assert warm["outcome"] in ("PASS", "FAIL") and warm["signature"]
    # the second wave started from what the first learned: the warm run's record names the training run, and the θ̂
    # it started from is the one the training run left
    started = json.loads((Path(warm["out_dir"]) / "record.json").read_text())["controller"]["warm_start"]
    assert Path(started["from"]).resolve() == Path(train["out_dir"]).resolve()
    learned = json.loads((Path(train["out_dir"]) / "controller_state.json").read_text())
    assert started["theta"] == learned["theta"] and started["theta"] != [0.0, 0.0, 0.0, 0.0]
