"""rig.cli.schema: the JSON Schemas of profiles and records, generated from their models: the shipped copies are
the generated ones, every shipped profile and a written record validate, and what the models refuse the schemas
refuse too."""

from __future__ import annotations

import json

import jsonschema
import pytest
from helpers import REPO, one_line, rig

from rig.cli.catalog import file_kind
from rig.cli.schema import SCHEMAS, json_schema, schema_text
from rig.core.yamlio import load_yaml_file
from rig.profile.catalog import shipped_files


@pytest.mark.parametrize("kind", SCHEMAS)
def test_the_shipped_schemas_are_the_generated_ones(kind):
    shipped = REPO / "docs" / "schemas" / SCHEMAS[kind][3]
    assert shipped.read_text() == schema_text(kind), f"regenerate it: rig schema {kind} --out {shipped}"
    jsonschema.Draft202012Validator.check_schema(json_schema(kind))


def test_every_shipped_profile_validates_and_a_broken_one_does_not():
    v = jsonschema.Draft202012Validator(json_schema("profile"))
    profiles = [f for f in shipped_files() if file_kind(load_yaml_file(f)) == "profile"]
    assert len(profiles) >= 8
    for f in profiles:
        assert not list(v.iter_errors(load_yaml_file(f))), f
    data = load_yaml_file(REPO / "profiles/paper/sine_025hz.yaml")
    for broken in ({**data, "duration_s": "40"}, {**data, "durations": 40}, {**data, "reference": {"kind": "x"}}):
        assert list(v.iter_errors(broken)), broken


def test_a_written_record_validates_and_a_damaged_one_does_not(tmp_path):
    out = tmp_path / "r"
    r = rig("run", "paper/step", "--out", out, "--rerun", "off", "--set", "duration_s=1", "--set",
            "metrics.window_s=0.5")  # fmt: skip
    assert r.returncode in (0, 1), r.stderr
    rec = json.loads((out / "record.json").read_text())
    v = jsonschema.Draft202012Validator(json_schema("record"))
    assert not list(v.iter_errors(rec))
    assert list(v.iter_errors({**rec, "outcome": "MAYBE"})) and list(v.iter_errors({**rec, "seed": "one"}))


def test_the_command_prints_or_writes_it(tmp_path):
    r = rig("schema", "record")
    assert r.returncode == 0 and json.loads(r.stdout)["title"] == "a rig run's record.json"
    r = rig("schema", "profile", "--out", tmp_path / "p.json")
    assert r.returncode == 0 and r.stdout.strip() == str(tmp_path / "p.json")
    assert json.loads((tmp_path / "p.json").read_text())["title"] == "a rig test profile (YAML)"
    assert "no such directory" in one_line(rig("schema", "profile", "--out", tmp_path / "no" / "p.json"), 2)
    assert "invalid choice: 'recrod'" in one_line(rig("schema", "recrod"), 2)
