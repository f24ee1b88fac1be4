"""``rig bench --tuned`` (rig/tools/bench/tuned.py): the two campaigns it asks for (the realistic suite's gains, and
a tune's best.yaml over them), the means it takes of their rows — per controller, per case, errors counted apart —
and the lines it prints for given figures. The campaigns are replaced by rows the test writes."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import rig.batch.campaign.runner as campaign_runner
from rig.batch.suite import load_suite
from rig.profile.catalog import shipped
from rig.tools.bench import tuned

SUITE = load_suite(shipped("paper/suite_realistic"))
CASES = [p.name for p in SUITE.profiles]
#: every run's s1rms (mm) by campaign and controller; ARC's first case gets 1 mm more on seed 2
S1RMS = {"hand": {"drc": 3.0, "arc": 2.0, "arnnc": 1.0}, "tuned": {"arc": 1.5, "arnnc": 0.5}}


@pytest.fixture
def campaigns(monkeypatch):
    """run_campaign replaced: it writes one row per case × controller × seed and returns its counts; the campaigns
    it was given, by name."""
    given = {}

    def run_campaign(campaign, out_dir, progress, figures, announce):
        label = campaign.spec.name.removeprefix("compare_")
        given[label] = campaign
        rows = []
        for case in CASES:
            for c in campaign.spec.controllers:
                for seed in campaign.spec.seeds:
                    s1 = S1RMS[label][c] + (1.0 if (c, case, seed) == ("arc", CASES[0], 2) else 0.0)
                    rows.append(
                        {
                            "controller": c,
                            "profile": case,
                            "seed": seed,
                            "s1rms_mm": s1,
                            "outcome": "PASS",
                            "ended_by": "criteria",
                        }
                    )
        if label == "hand":
            # an ERROR run (counted, its figure kept) and an interlock (counted) on ARNNC; a run without a figure
            rows[-1].update(outcome="ERROR", ended_by="bench")
            rows[-2].update(outcome="FAIL", ended_by="interlock", s1rms_mm=None)
        out_dir.mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(rows), out_dir / "campaign.parquet")
        return {"counts": {"PASS": len(rows)}}

    monkeypatch.setattr(campaign_runner, "run_campaign", run_campaign)
    return given


def test_the_hand_gains_and_the_tuned_ones_run_the_same_cases_and_seeds(tmp_path, campaigns):
    best = tmp_path / "best.yaml"
    best.write_text("overrides:\n  - controller.params.arc.k2=150\n")
    r = tuned.tuned_comparison(best, seeds=(1, 2), quiet=True)
    hand, tun = campaigns["hand"].spec, campaigns["tuned"].spec
    assert hand.controllers == ["drc", "arc", "arnnc"] and tun.controllers == ["arc", "arnnc"]
    assert hand.seeds == tun.seeds == [1, 2] and hand.profiles == tun.profiles and len(hand.profiles) == 8
    assert list(hand.overrides) == list(SUITE.spec.overrides)
    assert list(tun.overrides) == [*SUITE.spec.overrides, "controller.params.arc.k2=150"]  # the tuned gains last
    assert r["best_file"] == str(best) and r["seeds"] == [1, 2]
    assert r["hand"]["counts"] == {"PASS": 8 * 3 * 2} and r["tuned"]["counts"] == {"PASS": 8 * 2 * 2}


def test_the_means_are_over_every_case_and_seed_with_a_figure_and_errors_are_counted(tmp_path, campaigns):
    best = tmp_path / "best.yaml"
    best.write_text("overrides: [controller.params.arnnc.k2=150]\n")
    r = tuned.tuned_comparison(best, seeds=(1, 2), quiet=True)
    h, t = r["hand"], r["tuned"]
    assert h["drc"] == {"mean_s1rms_mm": 3.0, "errors": 0, "per_case": dict.fromkeys(CASES, 3.0)}
    # one of ARC's 16 runs 1 mm higher: its case's mean over two seeds +0.5 mm, the controller's +1/16 mm
    assert h["arc"]["mean_s1rms_mm"] == pytest.approx(2.0 + 1 / 16)
    assert h["arc"]["per_case"] == {**dict.fromkeys(CASES, 2.0), CASES[0]: 2.5}
    # ARNNC: the interlock's run has no figure (15 with one), and both it and the ERROR run are errors
    assert h["arnnc"]["mean_s1rms_mm"] == 1.0 and h["arnnc"]["errors"] == 2
    assert t["arnnc"] == {"mean_s1rms_mm": 0.5, "errors": 0, "per_case": dict.fromkeys(CASES, 0.5)}


def _figures(arc_tuned: float) -> dict:
    per = {"step": 1.0, "sine_025hz": 2.0}

    def c(mean, errors=0, scale=1.0):
        return {"mean_s1rms_mm": mean, "errors": errors, "per_case": {k: v * scale for k, v in per.items()}}

    return {
        "best_file": "best.yaml",
        "seeds": [1, 2, 3],
        "hand": {"drc": c(3.0), "arc": c(2.0, errors=1), "arnnc": c(1.0)},
        "tuned": {"arc": c(arc_tuned, scale=0.5), "arnnc": c(0.8, scale=0.25)},
    }


def test_format_tuned_prints_each_controllers_change_and_whether_the_ordering_held():
    lines = tuned.format_tuned(_figures(arc_tuned=1.5)).splitlines()
    assert lines == [
        "tuned (best.yaml) against suite_realistic.yaml's gains, 8 cases × seeds [1, 2, 3], mean s1rms:",
        "  drc   hand 3.0000 mm",
        "  arc   hand 2.0000 mm   tuned 1.5000 mm   (-25.0 %; errors 1 / 0)",
        "  arnnc hand 1.0000 mm   tuned 0.8000 mm   (-20.0 %; errors 0 / 0)",
        "  ordering ARNNC < ARC < DRC with the tuned gains: kept",
        "  per case, mean over seeds (mm): case: drc hand | arc hand → tuned | arnnc hand → tuned",
        "    step                1.000 |   1.000 →   0.500 |   1.000 →   0.250",
        "    sine_025hz          2.000 |   2.000 →   1.000 |   2.000 →   0.500",
    ]


def test_format_tuned_says_when_the_tuned_gains_break_the_ordering():
    text = tuned.format_tuned(_figures(arc_tuned=0.7))  # ARC below ARNNC's 0.8 mm
    assert "  ordering ARNNC < ARC < DRC with the tuned gains: NOT kept" in text.splitlines()
    assert "(-65.0 %; errors 1 / 0)" in text
