"""Profiles: every shipped file validates; bad input gets one line naming file and field, and nothing else."""

from __future__ import annotations

import copy

import pytest
import yaml
from helpers import REPO, SHORT_PROFILE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rig.batch.study.spec import load_study
from rig.batch.suite import load_suite
from rig.core.errors import ProfileError
from rig.profile.load import load_profile, load_profile_text, profile_from_data
from rig.profile.overrides import apply_overrides
from rig.profile.stations import check_station

ALL_YAML = sorted((REPO / "profiles").rglob("*.yaml"))


def test_there_are_profiles():
    names = {p.name for p in (REPO / "profiles" / "paper").glob("*.yaml")}
    assert {
        "step.yaml",
        "sine_0125hz.yaml",
        "sine_025hz.yaml",
        "sine_05hz.yaml",
        "load_5kg.yaml",
        "load_8kg.yaml",
        "disturbance_step.yaml",
        "disturbance_sine.yaml",
        "suite.yaml",
    } <= names


@pytest.mark.system
@pytest.mark.parametrize("path", ALL_YAML, ids=lambda p: str(p.relative_to(REPO)))
def test_every_shipped_file_validates(path):
    from rig.batch.campaign.sweep import load_campaign
    from rig.batch.tune.spec import load_tune
    from rig.cli.catalog import file_kind

    kind = file_kind(yaml.safe_load(path.read_text()))
    loaders = {"campaign": load_campaign, "tune": load_tune, "suite": load_suite, "profile": load_profile,
               "station": check_station}  # fmt: skip
    (loaders | {"study": load_study})[kind](path)


def test_paper_cases_match_the_spec_table():
    d = REPO / "profiles" / "paper"
    assert load_profile(d / "step.yaml").spec.duration_s == 48
    assert load_profile(d / "sine_05hz.yaml").spec.duration_s == 30
    assert load_profile(d / "sine_0125hz.yaml").spec.reference.frequency_hz == 0.125
    assert load_profile(d / "load_8kg.yaml").plant.payload_kg == 8
    assert load_profile(d / "load_8kg.yaml").plant.mass_kg == pytest.approx(9.5)
    ds = load_profile(d / "disturbance_sine.yaml").spec.disturbances[0]
    assert (ds.kind, ds.amplitude_m, ds.frequency_hz, ds.start_s, ds.end_s) == ("sensor_sine", 0.01, 0.5, 12, 24)
    assert load_profile(d / "disturbance_step.yaml").spec.disturbances[0].magnitude_m == 0.01
    assert load_suite(d / "suite.yaml").spec.controllers


def _err(text: str, overrides=()) -> str:
    with pytest.raises(ProfileError) as e:
        load_profile_text(text, "p.yaml", overrides)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith("p.yaml") or msg.startswith("--set")
    return msg


def _with(change: str) -> str:
    return SHORT_PROFILE + change


@pytest.mark.parametrize(
    "text, expect",
    [
        (SHORT_PROFILE.replace("frequency_hz: 0.5", "frequency_hz: -1"), "reference.frequency_hz"),
        (SHORT_PROFILE.replace("kind: sinusoid", "kind: helix"), "'sinusoid', 'smoothed_step'"),
        (SHORT_PROFILE.replace("duration_s: 3", "duration_s: three"), "duration_s"),
        (SHORT_PROFILE.replace("schema_version: 1", "schema_version: 2"), "schema_version"),
        (_with("bogus_key: 1\n"), "bogus_key: unknown field; valid fields:"),
        (_with("plant: {preset: turbo}\n"), "valid presets: faithful, realistic"),
        (_with("plant: {params: {spool_hz: 0}}\n"), "plant.params.spool_hz"),
        (_with("plant: {params: {spol_hz: 100}}\n"), "plant.params.spol_hz: unknown field"),
        (_with("controller: {name: pidd}\n"), "valid controllers: arc, arnnc, arnnc_plus, baseline, drc"),
        (_with("controller: {params: {baseline: {kp: 1}}}\n"), "controller.params.baseline.kp: unknown field"),
        (_with("controller: {params: {baseline: {kp_v_per_m: -1}}}\n"), "controller.params.baseline.kp_v_per_m"),
        (_with("disturbances: [{kind: sensor_step, magnitude_m: 0.01, start_s: 2, end_s: 1}]\n"), "disturbances.0"),
        (_with("disturbances: [{kind: gust}]\n"), "'sensor_step', 'sensor_sine'"),
        (
            SHORT_PROFILE.replace("criteria:\n  s1rms_mm: {max: 50}", "criteria: {rms: {max: 1}}"),
            "unknown metric 'rms'",
        ),
        (SHORT_PROFILE.replace("criteria:\n  s1rms_mm: {max: 50}", "criteria: {s1rms_mm: {}}"), "min, max or both"),
        (SHORT_PROFILE.replace("window_s: 1", "window_s: 10"), "metrics.window_s: must be <= duration_s"),
        (SHORT_PROFILE + "name: again\n", "duplicate key 'name'"),
        ("reference: [1, 2\n", "malformed YAML"),
        ("- just a list\n", "expected a mapping"),
        ("", "expected a mapping"),
    ],
)
def test_bad_profiles_get_one_clear_line(text, expect):
    assert expect in _err(text)


def test_overrides_are_validated_like_the_file():
    p = load_profile_text(
        SHORT_PROFILE,
        "p.yaml",
        ["plant.payload_kg=5", "controller.params.baseline.kp_v_per_m=90", "reference.frequency_hz=0.25"],
    )
    assert p.plant.payload_kg == 5
    assert p.params_for("baseline").kp_v_per_m == 90
    assert p.spec.reference.frequency_hz == 0.25
    assert "plant.payload_kg" in _err(SHORT_PROFILE, ["plant.payload_kg=-3"])
    assert "expected KEY.PATH=VALUE" in _err(SHORT_PROFILE, ["plant.payload_kg"])
    assert "no such list item" in _err(SHORT_PROFILE, ["disturbances.0.start_s=1"])


def test_overrides_reach_list_items():
    data = {"a": [{"b": 1}, {"b": 2}]}
    assert apply_overrides(data, ["a.1.b=5"]) == {"a": [{"b": 1}, {"b": 5}]}
    assert data["a"][1]["b"] == 2, "the input must not change"
    with pytest.raises(ProfileError, match="out of range"):
        apply_overrides(data, ["a.2.b=5"])


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(ProfileError, match="no such file"):
        load_profile(tmp_path / "nope.yaml")
    with pytest.raises(ProfileError, match="is a directory"):
        load_profile(tmp_path)


def test_suite_errors_name_the_entry(tmp_path):
    s = tmp_path / "s.yaml"
    s.write_text("schema_version: 1\nname: s\nprofiles: [missing.yaml]\n")
    with pytest.raises(ProfileError, match=r"profiles\.0: no such profile file"):
        load_suite(s)
    s.write_text("schema_version: 1\nname: s\ncontrollers: [nope]\nprofiles: [x.yaml]\n")
    with pytest.raises(ProfileError, match=r"controllers\.0: unknown controller"):
        load_suite(s)


# -- property: mutated profiles raise only ProfileError -------------------------------------------------------

BASE = yaml.safe_load((REPO / "profiles" / "paper" / "disturbance_sine.yaml").read_text())
BASE_STEP = yaml.safe_load((REPO / "profiles" / "paper" / "step.yaml").read_text())

values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated(draw):
    data = copy.deepcopy(draw(st.sampled_from([BASE, BASE_STEP])))
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in _paths(data) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = data
        for part in path[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        key = path[-1]
        if action == "replace":
            parent[key] = draw(values)
        elif action == "delete":
            del parent[key]
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(values)
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_profiles_raise_only_profile_error(data):
    try:
        profile_from_data(data, "mutant.yaml")
    except ProfileError as e:
        assert "\n" not in str(e) and str(e).startswith("mutant.yaml")


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_text_raises_only_profile_error(text):
    try:
        load_profile_text(text, "noise.yaml")
    except ProfileError:
        pass
