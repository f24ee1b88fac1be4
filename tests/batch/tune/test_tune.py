"""rig tune: a two-parameter toy space with a known optimum, the study resumed from SQLite, the best gains as an
overrides file that rig run and rig suite accept, and one-line errors for a bad tune file."""

from __future__ import annotations

import json
import os

import optuna
import pytest
from campaign_plugins import OPTIMUM
from helpers import REPO, TESTS, one_line, rig

from rig.batch.tune.runner import run_tune
from rig.batch.tune.spec import BEST_FILE, Objective, aggregate, load_tune, run_value
from rig.core.errors import ProfileError

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}

TOY = """
schema_version: 1
name: toy
duration_s: 1
reference: {kind: sinusoid, amplitude_m: 0.001, frequency_hz: 0.01}
controller: {name: "campaign_plugins:Toy"}
backend: {name: "campaign_plugins:Echo"}
metrics: {window_s: 0.5}
"""

TUNE = """
schema_version: 1
name: toy
profiles: [toy.yaml]
controllers: ["campaign_plugins:Toy"]
space:
  controller.params.{controller}.a: {low: -1, high: 1}
  controller.params.toy.b: {low: -1, high: 1}
objective: {metric: s1rms_mm, aggregate: mean}
trials: 40
batch: 4
sampler: {seed: 3}
"""


@pytest.fixture
def toy(tmp_path):
    (tmp_path / "toy.yaml").write_text(TOY)
    (tmp_path / "tune.yaml").write_text(TUNE)
    return tmp_path


@pytest.mark.system
def test_toy_study_finds_the_optimum_and_resumes(toy):
    tune = load_tune(toy / "tune.yaml")
    assert list(tune.spaces["campaign_plugins:Toy"]) == ["controller.params.toy.a", "controller.params.toy.b"]
    out = toy / "out"
    s = run_tune(tune, out, workers=2, progress=False)
    res = s["controllers"]["campaign_plugins:Toy"]
    best = res["best"]["params"]
    a, b = best["controller.params.toy.a"], best["controller.params.toy.b"]
    assert abs(a - OPTIMUM[0]) < 0.25 and abs(b - OPTIMUM[1]) < 0.25, best
    # the base gains (a = b = 0) are the first trial; the objective is the mean s1rms: e = d² + 0.01 mm
    assert res["base"]["trial"] == 0 and res["base"]["value"] == pytest.approx(0.3**2 + 0.2**2 + 0.01, rel=1e-3)
    assert res["best"]["value"] < 0.08 and res["trials_complete"] == 40
    for f in (
        "history_campaign_plugins_Toy.png",
        "importance_campaign_plugins_Toy.png",
        "trials_campaign_plugins_Toy.parquet",
    ):
        assert (out / f).stat().st_size > 1000, f
    assert "| `controller.params.toy.a` |" in (out / "tune_summary.md").read_text()

    # resumable: the study lives in SQLite under the output directory
    s2 = run_tune(load_tune(toy / "tune.yaml"), out, workers=1, resume=True, trials=45, progress=False)
    assert s2["controllers"]["campaign_plugins:Toy"]["trials_complete"] == 45
    study = optuna.load_study(study_name="toy-campaign_plugins:Toy", storage=f"sqlite:///{out / 'study.db'}")
    assert sum(t.state.name == "COMPLETE" for t in study.trials) == 45
    # what a dashboard shows: the objective's name, its unit and what the study ran (it was an unnamed value)
    assert study.metric_names == [f"{load_tune(toy / 'tune.yaml').spec.objective.aggregate}(s1rms_mm)"]
    attrs = study.user_attrs
    assert (
        attrs["metric"] == "s1rms_mm" and attrs["metric_unit"] == "mm" and attrs["controller"] == "campaign_plugins:Toy"
    )
    assert (
        attrs["tune_file"] == str(toy / "tune.yaml")
        and attrs["profiles"]
        and "over profiles × seeds" in attrs["objective"]
    )

    # the best gains are an overrides file that rig run and rig suite accept, and give the best trial's value
    r = rig(
        "run",
        str(toy / "toy.yaml"),
        "--set-file",
        str(out / BEST_FILE),
        "--rerun",
        "off",
        "--json",
        "--out",
        str(toy / "run"),
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["metrics"]["s1rms_mm"] == study.best_value
    (toy / "suite.yaml").write_text(
        "schema_version: 1\nname: s\ncontrollers: ['campaign_plugins:Toy']\nprofiles: [toy.yaml]\n"
    )
    r = rig(
        "suite",
        str(toy / "suite.yaml"),
        "--set-file",
        str(out / BEST_FILE),
        "--rerun",
        "off",
        "--quiet",
        "--out",
        str(toy / "suite"),
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    runs = json.loads((toy / "suite" / "summary.json").read_text())["runs"]
    assert runs[0]["metrics"]["s1rms_mm"] == study.best_value


def test_objective_counts_errors_as_the_penalty():
    obj = Objective(metric="s1rms_mm", aggregate="mean_log", error_penalty=100.0)
    rows = [
        {"outcome": "PASS", "s1rms_mm": 1.0},
        {"outcome": "FAIL", "s1rms_mm": 2.0},
        {"outcome": "ERROR"},
        {"outcome": "PASS", "s1rms_mm": None},
    ]
    vals = [run_value(r, obj) for r in rows]
    assert vals == [1.0, 2.0, 100.0, 100.0]
    assert aggregate(vals, "mean_log") == pytest.approx((0 + 0.6931471805599453 + 2 * 4.605170185988092) / 4)
    assert aggregate([1.0, 3.0], "mean") == 2.0 and aggregate([1.0, 3.0], "max") == 3.0


@pytest.mark.parametrize(
    "change,words",
    [
        (
            ("controller.params.toy.b: {low: -1, high: 1}", "plant.params.fc_ext_n: {low: 1, high: 2}"),
            "space.plant.params.fc_ext_n: only controller gains are tuned",
        ),
        (
            ("controller.params.toy.b: {low: -1, high: 1}", "controller.params.toy.b: {low: -1, high: 11}"),
            "space.controller.params.toy.b: the value 11.0 is invalid",
        ),
        (
            ("controller.params.toy.b: {low: -1, high: 1}", "controller.params.drc.b: {low: -1, high: 1}"),
            "drc is not one of the controllers tuned",
        ),
        (("metric: s1rms_mm", "metric: nope"), "metric: unknown metric 'nope'"),
        (("{low: -1, high: 1}", "{low: 1, high: -1}"), "low (1) must be < high (-1)"),
    ],
)
def test_bad_tune_file_is_one_line(toy, change, words):
    (toy / "tune.yaml").write_text(TUNE.replace(*change))
    with pytest.raises(ProfileError) as e:
        load_tune(toy / "tune.yaml")
    assert words in str(e.value) and "\n" not in str(e.value)


@pytest.mark.system
def test_tune_dry_run_writes_nothing_and_json_is_the_summary_alone(toy):
    r = rig("tune", toy / "tune.yaml", "--dry-run", "--out", toy / "dry")
    assert r.returncode == 0 and "nothing run (--dry-run)" in r.stdout and not (toy / "dry").exists(), r.stderr
    r = rig("tune", toy / "tune.yaml", "--trials", "3", "--workers", "1", "--json", "--quiet", "--out", toy / "j")
    s = json.loads(r.stdout)
    assert r.returncode == 0 and s["controllers"]["campaign_plugins:Toy"]["trials_complete"] == 3, r.stderr


ARC_TUNE = """
schema_version: 1
name: t
profiles: [{profile}]
controllers: [arc]
seeds: [1]
overrides: [duration_s=1, metrics.window_s=0.5]
space:
  controller.params.{{controller}}.k1_per_s: {{low: 5, high: 100, log: true}}
trials: 2
"""


@pytest.mark.system
@pytest.mark.parametrize("url", ["nosuchdb://x", "sqlite:///{text}", "sqlite:///{dir}"], ids=["driver", "text", "dir"])
def test_a_bad_optuna_storage_is_one_line_and_leaves_no_directory(tmp_path, url):
    (tmp_path / "t.yaml").write_text(ARC_TUNE.format(profile=REPO / "profiles" / "paper" / "sine_025hz.yaml"))
    (tmp_path / "not-a-db").write_text("a text file")
    url = url.format(text=tmp_path / "not-a-db", dir=tmp_path)
    r = rig("tune", tmp_path / "t.yaml", "--storage", url, "--out", tmp_path / "out", "--quiet", "--workers", "1")
    assert f"--storage {url}: cannot open it as an Optuna database" in one_line(r, 2)
    assert not (tmp_path / "out").exists() and (tmp_path / "not-a-db").read_text() == "a text file"


def test_the_best_trial_is_named_by_its_number_and_the_count_of_complete_trials_apart():
    from rig.batch.tune.report import best_trial_text

    text = best_trial_text({"best": {"trial": 10}, "trials": 12, "trials_complete": 7})  # it said "trial 10 of 7"
    assert text == "trial #10 (numbered from 0; 7 of 12 trials complete)"
