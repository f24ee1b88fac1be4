"""``rig bench --identify`` (rig/tools/bench/identify.py): the perturbed "true" plant as overrides, each parameter's
error against the truth (the valve null's against its offset from the centre), the rows it keeps of a fit, the
held-out predictions it asks for, and the report printed for given figures. The recording, the fit and the runs
are replaced: the real thing takes minutes, and its figures are printed, never judged."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from rig.profile.catalog import shipped
from rig.tools.bench import identify


def test_the_truth_is_the_default_plant_perturbed_as_overrides_the_profile_loader_accepts():
    sets = identify._truth_sets({"spool_hz": 250.0})
    parsed = dict(s.split("=") for s in sets)
    # every value as its repr: it reads back exactly
    assert {k: float(v) for k, v in parsed.items()} == {
        f"plant.params.{k}": v for k, v in {**identify.TRUTH, "spool_hz": 250.0}.items()
    }
    assert "plant.params.fc_ext_n=56.0" in sets and "plant.params.spool_hz=250.0" in sets  # the extra one wins
    from rig.profile.load import load_profile

    plant = load_profile(identify.EXCITATION, identify._truth_sets()).plant
    assert plant.fc_ext_n == pytest.approx(40.0 * 1.4) and plant.u_null_v == pytest.approx(5.07)


@pytest.mark.parametrize(
    ("name", "value", "true", "error"),
    [
        ("fc_ext_n", 61.6, 56.0, 0.1),  # relative to the true value
        ("v0a_m3", 3.0e-5, 3.75e-5, -0.2),
        ("u_null_v", 5.077, 5.07, 0.1),  # relative to the null's 0.07 V offset from 5.0 V, not to 5.07 V
    ],
)
def test_rel_error_is_relative_to_the_truth_and_the_nulls_to_its_offset_from_the_centre(name, value, true, error):
    assert identify.rel_error(name, value, true) == pytest.approx(error)


def _fit_result():
    params = [
        SimpleNamespace(name="fc_ext_n", base=40.0, value=58.8, se=1.4, note="", status="fitted"),
        SimpleNamespace(name="u_null_v", base=5.02, value=5.06, se=0.005, note="rugged cost", status="fitted"),
        SimpleNamespace(name="spool_hz", base=100.0, value=None, se=None, note="", status="not determined"),
    ]
    return SimpleNamespace(
        params=params,
        evals=120,
        eval_ms_median=35.0,
        iterations=9,
        rms_sigma={"base": 4.2, "fit": 1.1},
        overlay_params=lambda: {"fc_ext_n": 58.8},
    )


def test_identify_goals_keeps_each_parameters_error_and_z_and_predicts_from_the_first_fit(monkeypatch, tmp_path):
    recorded, predicted = [], []
    monkeypatch.setattr(
        identify, "_record", lambda prof, ctl, out, seed, sets: recorded.append((prof, ctl, seed, sets)) or out
    )
    monkeypatch.setattr(identify, "load_recording", lambda d: SimpleNamespace(n=60_001, dir=d))
    monkeypatch.setattr(identify, "prepare", lambda rec, trim_s: None)
    monkeypatch.setattr(identify, "fit", lambda recs, base, names, threads, say: _fit_result())
    monkeypatch.setattr(identify, "_predictions", lambda values, tmpd, quiet: predicted.append(values) or ["p"])
    r = identify.identify_goals(threads=2, seeds=2, quiet=True)
    # two noise realisations of the chirp on the true plant, seeds 11 and 12, under the baseline controller
    assert [(p, c, s) for p, c, s, _ in recorded] == [
        (identify.EXCITATION, "baseline", 11),
        (identify.EXCITATION, "baseline", 12),
    ]
    assert recorded[0][3] == identify._truth_sets()
    assert predicted == [{"fc_ext_n": 58.8}] and r["predictions"] == ["p"]  # the first fit only
    assert r["threads"] == 2 and r["truth"] == identify.TRUTH and [f["seed"] for f in r["fits"]] == [11, 12]
    f = r["fits"][0]
    assert (f["ticks"], f["evals"], f["iterations"], f["weighted_rms"]) == (60_001, 120, 9, {"base": 4.2, "fit": 1.1})
    fc, null, spool = f["params"]
    assert fc["rel_error"] == pytest.approx(0.05) and fc["z"] == pytest.approx(2.0) and not fc["rugged"]
    assert null["rel_error"] == pytest.approx(-1 / 7) and null["rugged"] is True
    assert spool["value"] is None and "rel_error" not in spool and "z" not in spool
    assert spool["status"] == "not determined" and spool["true"] == 300.0


def test_predictions_run_each_held_out_case_on_the_truth_and_both_sims_paired_and_unpaired(monkeypatch, tmp_path):
    runs = []

    def s1rms(prof, ctl, sets, seed, out):
        runs.append(
            (
                Path(prof).stem,
                ctl,
                "truth" if sets == identify._truth_sets() else "calibrated" if sets else "uncalibrated",
                seed,
            )
        )
        return float(seed)

    monkeypatch.setattr(identify, "_s1rms", s1rms)
    rows = identify._predictions({"fc_ext_n": 58.8}, tmp_path, quiet=True)
    assert [(r["profile"], r["controller"]) for r in rows] == [
        ("paper/sine_025hz", "baseline"),
        ("paper/step", "arnnc"),
    ]
    seeds = list(identify.PREDICTION_SEEDS)
    for r in rows:
        assert r["seeds"] == seeds and r["true_s1rms_mm"] == [float(s) for s in seeds]
        for label in ("calibrated", "uncalibrated"):
            assert r[f"{label}_paired_s1rms_mm"] == [
                float(s) for s in seeds
            ]  # the truth's seeds: only the plant differs
            assert r[f"{label}_unpaired_s1rms_mm"] == [float(s + 1000) for s in seeds]  # other noise, as a bench's
    assert len(runs) == 2 * 5 * 5 and ("sine_025hz", "baseline", "calibrated", 1001) in runs


def test_s1rms_is_the_runs_metric(tmp_path):
    v = identify._s1rms(
        shipped("paper/step"), "baseline", ["duration_s=0.5", "metrics.window_s=0.25"], 3, tmp_path / "r"
    )
    rec = (tmp_path / "r" / "record.json").read_text()
    assert math.isfinite(v) and v > 0 and f'"s1rms_mm": {v}' in rec


def test_format_goals_prints_each_parameter_its_verdicts_and_the_predictions():
    fit = {
        "seed": 11,
        "wall_s": 75.25,
        "evals": 120,
        "eval_ms_median": 35.4,
        "iterations": 9,
        "ticks": 60001,
        "weighted_rms": {"base": 4.2, "fit": 1.1},
        "params": [
            {"name": "fc_ext_n", "true": 56.0, "value": 58.8, "se": 1.4, "rel_error": 0.05, "z": 2.0, "rugged": False},
            {
                "name": "u_null_v",
                "true": 5.07,
                "value": 5.06,
                "se": 0.0025,
                "rel_error": -1 / 7,
                "z": -4.0,
                "rugged": True,
            },
            {"name": "spool_hz", "true": 300.0, "value": None, "se": None, "rugged": False},
        ],
    }
    pred = {
        "profile": "paper/step",
        "controller": "arnnc",
        "seeds": [1, 2],
        "true_s1rms_mm": [2.0, 4.0],
        "calibrated_paired_s1rms_mm": [2.2, 4.4],
        "calibrated_unpaired_s1rms_mm": [3.3, 3.3],
        "uncalibrated_paired_s1rms_mm": [1.0, 2.0],
        "uncalibrated_unpaired_s1rms_mm": [1.5, 1.5],
    }
    lines = identify.format_goals({"threads": 2, "fits": [fit], "predictions": [pred]}).splitlines()
    assert lines[2] == (
        "  seed 11: 3 parameters + 2 sensor offsets from 60001 ticks in 75.2 s (2 threads); 120 "
        "residual evaluations, 35 ms each (median), 9 iterations; weighted rms 4.2 -> 1.1"
    )
    assert lines[4].split() == ["fc_ext_n", "56", "58.8", "±", "1.4", "+5.00", "%", "2.00", "yes", "yes"]
    assert lines[5].split() == [
        "u_null_v",
        "5.07",
        "5.06",
        "±",
        "0.0025",
        "-14.29",
        "%",
        "4.00",
        "NO",
        "NO",
        "(rugged",
        "cost)",
    ]
    assert lines[6] == "    spool_hz              300   not determined"
    assert lines[7] == "    within 10 %: 1/3; truth within 3 se: 1/3"
    assert lines[8] == ("  held out paper/step × arnnc, s1rms over seeds 1–2: true plant mean 3 mm (seed to seed 2–4)")
    assert lines[9] == (
        "    calibrated   sim: same seeds mean 3.3 mm (+10.0 % per seed, mean); other seeds mean "
        "3.3 mm (+10.0 % against the true mean)"
    )
    assert lines[10] == (
        "    uncalibrated sim: same seeds mean 1.5 mm (-50.0 % per seed, mean); other seeds mean "
        "1.5 mm (-50.0 % against the true mean)"
    )
