"""Validation errors as one line (rig/profile/messages.py): ``FILE: FIELD.PATH: what was expected, got VALUE``, the
union tag pydantic adds left out of the path, the valid fields named for an unknown one, the count of the others,
a prefix for a section validated on its own, and never a line break."""

from __future__ import annotations

import pytest
from pydantic import BaseModel, ValidationError, field_validator

from rig.plant.params import PlantParams
from rig.profile.messages import validation_message
from rig.profile.models import ProfileSpec

BASE = {
    "schema_version": 1,
    "name": "p",
    "duration_s": 3,
    "reference": {"kind": "sinusoid", "amplitude_m": 0.05, "frequency_hz": 0.5},
}


def _message(data, model=ProfileSpec, **kw):
    with pytest.raises(ValidationError) as e:
        model.model_validate(data)
    return validation_message(e.value, "p.yaml", model=model, **kw)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"reference": {**BASE["reference"], "amplitud": 1}},
         "p.yaml: reference.amplitud: unknown field (did you mean 'amplitude_m'?); valid fields: amplitude_m, "
         "frequency_hz, kind, offset_m, phase_rad"),
        ({"metrics": {"window_s": 1, "x": 2}},
         "p.yaml: metrics.x: unknown field; valid fields: convergence_window_s, window_s"),
        ({"duration_s": None}, "p.yaml: duration_s: Input should be a valid number, got None"),
        ({"duration_s": "abc"}, "p.yaml: duration_s: Input should be a valid number, got 'abc'"),
        ({"duration_s": [1]}, "p.yaml: duration_s: Input should be a valid number"),  # a collection is not echoed
        ({"schema_version": 2}, "p.yaml: schema_version: Input should be 1, got 2"),
        ({"reference": {"kind": "sine"}},
         "p.yaml: reference: Input tag 'sine' found using 'kind' does not match any of the expected tags: 'sinusoid', "
         "'smoothed_step', 'chirp', 'multisine', 'trapezoid', 'table'"),
        ({"reference": {**BASE["reference"], 1: 2}}, "p.yaml: reference: field names must be strings, got 1"),
    ],
)  # fmt: skip
def test_the_first_error_is_one_line_naming_the_field_as_the_user_wrote_it(change, message):
    assert _message({**BASE, **change}) == message


def test_a_missing_field_inside_a_list_is_named_by_its_index_and_the_others_are_counted():
    dist = {"kind": "sensor_step", "start_s": 1, "end_s": 2}
    assert _message({**BASE, "disturbances": [dist]}) == "p.yaml: disturbances.0.magnitude_m: required field missing"
    assert (
        _message({k: v for k, v in BASE.items() if k != "duration_s"}) == "p.yaml: duration_s: required field missing"
    )
    assert _message({**BASE, "name": "bad name!", "duration_s": "x", "colour": 1}).endswith(
        ", got 'bad name!' (and 2 more)"
    )


def test_a_sections_error_carries_its_prefix():
    assert _message({"bore_m": -1}, PlantParams, prefix="plant.params") == (
        "p.yaml: plant.params.bore_m: Input should be greater than 0, got -1"
    )


def test_a_sections_error_between_its_fields_names_the_section_then_the_problem():
    # rig validate printed "plant.params.rod_m (0.1) must be smaller than bore_m (0.05)": as if rod_m were the field
    # and "(0.1) must be ..." what it expected
    assert _message({"bore_m": 0.05, "rod_m": 0.1}, PlantParams, prefix="plant.params") == (
        "p.yaml: plant.params: rod_m (0.1) must be smaller than bore_m (0.05)"
    )


class _Noted(BaseModel):
    note: str

    @field_validator("note")
    @classmethod
    def _one_word(cls, v):
        if " " in v:
            raise ValueError(f"expected one word,\r\nnot {v!r}")
        return v


def test_a_message_never_breaks_the_line():
    assert _message({"note": "two words"}, _Noted) == "p.yaml: note: expected one word,\\r\\nnot 'two words'"


def test_a_value_too_long_to_echo_is_cut():
    message = _message({**BASE, "name": "x" * 500})
    assert message.startswith("p.yaml: name: String should match pattern") and message.endswith("… (502 chars)")
    assert len(message) < 200
