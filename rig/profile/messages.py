"""Validation errors as one line a user can act on: ``FILE: FIELD.PATH: what was expected, got VALUE``."""

from __future__ import annotations

import re
from typing import Any, Optional

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from rig.core.suggest import close_matches
from rig.core.yamlio import short_repr
from rig.profile.models import (
    LOAD_DISTURBANCES,
    REFERENCE_KINDS,
    SENSOR_DISTURBANCES,
    ChirpRef,
    ForceSine,
    ForceStep,
    MultisineRef,
    SensorSine,
    SensorStep,
    SinusoidRef,
    SmoothedStepRef,
    Spring,
    TableRef,
    TrapezoidRef,
)

_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_\-]+$")
_TAGGED_NAMES = REFERENCE_KINDS + SENSOR_DISTURBANCES + LOAD_DISTURBANCES


def _fmt_loc(loc: tuple) -> str:
    parts = []
    for item in loc:
        if isinstance(item, int):
            parts.append(str(item))
        elif item in _TAGGED_NAMES:
            continue  # pydantic adds the union tag to the path; the user never wrote it
        else:
            parts.append(str(item))
    return ".".join(parts) or "(top level)"


def _fmt_error(err: ErrorDetails, model: Optional[type[BaseModel]] = None) -> str:
    loc = _fmt_loc(err.get("loc", ()))
    typ = err.get("type", "")
    msg = err.get("msg", "invalid")
    if typ == "extra_forbidden":
        valid = _valid_fields(model, err.get("loc", ())[:-1]) if model else None
        hint = f"; valid fields: {', '.join(valid)}" if valid else ""
        written = err.get("loc", ("",))[-1]
        guess = close_matches(str(written), valid) if valid else []
        meant = f" (did you mean {' or '.join(repr(g) for g in guess)}?)" if guess else ""
        return f"{loc}: unknown field{meant}{hint}"
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    got = err.get("input", None)
    if typ == "invalid_key":  # the location ends with the key itself
        return f"{_fmt_loc(err.get('loc', ())[:-1])}: field names must be strings, got {short_repr(got)}"
    if typ in ("missing",):
        return f"{loc}: required field missing"
    if typ == "value_error":
        return msg if loc == "(top level)" else f"{loc}: {msg}"
    if typ.startswith("union_tag") or typ == "literal_error":
        return f"{loc}: {msg}, got {short_repr(got)}" if not isinstance(got, dict) else f"{loc}: {msg}"
    if isinstance(got, (dict, list)):
        return f"{loc}: {msg}"
    return f"{loc}: {msg}, got {short_repr(got)}"


_TAGGED = {
    "sinusoid": SinusoidRef,
    "smoothed_step": SmoothedStepRef,
    "chirp": ChirpRef,
    "multisine": MultisineRef,
    "trapezoid": TrapezoidRef,
    "table": TableRef,
    "sensor_step": SensorStep,
    "sensor_sine": SensorSine,
    "force_step": ForceStep,
    "force_sine": ForceSine,
    "spring": Spring,
}


def _valid_fields(model: type[BaseModel], loc: tuple) -> Optional[list[str]]:
    """Field names valid at ``loc`` inside ``model``, for the error message; None where it cannot tell."""
    current: Any = model
    for item in loc:
        if isinstance(item, int):
            continue
        if item in _TAGGED:
            current = _TAGGED[item]
            continue
        fields = getattr(current, "model_fields", {})
        if item not in fields:
            return None
        current = _first_model(fields[item].annotation)
    fields = getattr(current, "model_fields", None)
    return sorted(fields) if fields else None


def _first_model(ann: Any) -> Any:
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in getattr(ann, "__args__", ()):
        m = _first_model(a)
        if m is not None:
            return m
    return None


def validation_message(
    e: ValidationError, source: str, prefix: str = "", model: Optional[type[BaseModel]] = None
) -> str:
    """One line for the first error of ``e``, with the count of the others."""
    errors = e.errors(include_url=False)
    first = _fmt_error(errors[0], model)
    if prefix:
        if _fmt_loc(errors[0].get("loc", ())) != "(top level)":
            first = f"{prefix}.{first}"
        else:  # an error of the section as a whole (between its fields): the section, then the words
            first = f"{prefix}: {first.split(': ', 1)[1] if first.startswith('(top level)') else first}"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{source}: {first}{more}".replace("\r", "\\r").replace("\n", "\\n")
