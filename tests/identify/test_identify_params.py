"""What ``rig identify`` may fit (rig/identify/params.py): the fittable fields and the default group, each field's
bounds from its own validation (an exclusive bound moved inwards), and the ``--params`` list with each refusal
naming the field."""

from __future__ import annotations

import pytest

from rig.core.errors import InputError
from rig.identify.params import (
    DEFAULT_PARAMS,
    NOT_FITTABLE,
    TYPICAL_SCALE,
    field_bounds,
    fittable_params,
    parse_params,
    say_stderr,
)
from rig.plant.params import PlantParams


def test_the_fittable_fields_are_the_plants_physics_and_hold_the_default_group():
    ok = fittable_params()
    assert set(DEFAULT_PARAMS) <= set(ok) and not set(NOT_FITTABLE) & set(ok)
    assert set(TYPICAL_SCALE) <= set(ok)
    assert "x0_m" not in ok and "payload_kg" not in ok and "fc_ext_n" in ok
    assert all(PlantParams.model_fields[n].annotation is float for n in ok)


@pytest.mark.parametrize(
    "name, bounds",
    [
        ("u_null_v", (4.0, 6.0)),  # inclusive bounds as they are
        ("fc_ext_n", (0.0, 10_000.0)),
        ("overlap", (0.0, 0.5 - 0.5e-9)),  # < 0.5: moved in by 1e-9 of it
        ("r_lam", (0.95 + 0.95e-9, 1.0 - 1e-9)),
        ("bore_m", (0.063e-9, 0.5)),  # > 0: moved in by 1e-9 of the default (0.063 m)
    ],
)
def test_a_fields_bounds_are_its_validations_with_an_exclusive_bound_moved_inwards(name, bounds):
    assert field_bounds(name) == pytest.approx(bounds, rel=1e-12, abs=0)


def test_every_bound_is_a_value_the_plant_accepts():
    # rod_m < bore_m couples two fields: at bore_m's lower or rod_m's upper bound the other's default refuses it
    coupled = {("bore_m", 0), ("rod_m", 1)}
    for name in fittable_params():
        for i, v in enumerate(field_bounds(name)):
            if (name, i) not in coupled:
                assert getattr(PlantParams(**{name: v}), name) == v, (name, v)


def test_the_step_away_from_an_exclusive_bound_is_relative_to_it():
    lo, hi = field_bounds("r_lam", exclusive_step=1e-3)
    assert (lo, hi) == pytest.approx((0.95 * 1.001, 0.999), rel=1e-12)


@pytest.mark.parametrize("text", [None, "default", "  default "])
def test_no_params_or_default_is_the_default_group(text):
    assert parse_params(text) == list(DEFAULT_PARAMS)


def test_a_params_list_is_its_names_in_order():
    assert parse_params(" fc_ext_n, sigma2_ns_m ,u_null_v") == ["fc_ext_n", "sigma2_ns_m", "u_null_v"]


@pytest.mark.parametrize(
    "text, message",
    [
        ("payload_kg", "--params payload_kg: is not plant physics (sensor, integration or initial condition)"),
        ("fc_ext_n,x_noise_m", "--params x_noise_m: is not plant physics (sensor, integration or initial condition)"),
        ("fc_ext", "--params fc_ext: no such PlantParams field; fittable: bore_m, rod_m, "),
        ("fc_ext_n,fc_ext_n", "--params: a field is named twice"),
        (" , ", "--params: expected PlantParams fields (rig identify --list-params), comma-separated, got ' , '"),
    ],
)
def test_a_params_list_that_cannot_be_fitted_is_refused_naming_the_field(text, message):
    with pytest.raises(InputError) as e:
        parse_params(text)
    assert str(e.value).startswith(message)


def test_progress_is_one_prefixed_line_on_stderr(capsys):
    say_stderr("fitting 12 parameters")
    assert capsys.readouterr() == ("", "rig identify: fitting 12 parameters\n")
