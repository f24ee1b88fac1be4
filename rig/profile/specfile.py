"""The one loader of spec files — profiles, suites, campaigns, studies, tune files, station and overrides files.

Every file goes the same way: strict YAML (:mod:`rig.core.yamlio`: a missing, unreadable, non-regular, oversized or
malformed file is one line), a mapping at the top level, ``schema_version`` checked, then the file's pydantic
model; every problem is one :class:`~rig.core.errors.ProfileError` line, ``FILE: FIELD.PATH: what was expected,
got VALUE`` (:mod:`rig.profile.messages`). A path written inside a file is relative to the file's directory
(:func:`file_in_spec`). What a loader checks beyond its model (profiles that exist, controllers that are
registered, points that validate) stays with that loader.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from rig.controllers import controller_class
from rig.controllers.base import Controller
from rig.core.errors import InputError, ProfileError
from rig.core.yamlio import load_yaml_file, path_in_file, short_repr
from rig.profile.catalog import shipped
from rig.profile.messages import validation_message

#: the schema versions this rig reads (every spec file has had one so far)
SCHEMA_VERSIONS = (1,)

M = TypeVar("M", bound=BaseModel)


class SpecModel(BaseModel):
    """The base of the batch files' models (campaign, tune, study): unknown fields are errors, values frozen, no
    inf or nan; types coerce as pydantic's lax mode does (a profile's and a suite's models are strict)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def read_spec(path: str | Path) -> dict[str, Any]:
    """The top-level mapping of a spec file; raises :class:`ProfileError` for a file that is missing, a directory,
    not a regular file, unreadable, too large, not UTF-8 or not YAML, or whose top level is not a mapping."""
    return top_level_mapping(load_yaml_file(Path(path)), str(path))


def top_level_mapping(data: Any, source: str) -> dict[str, Any]:
    """``data`` if it is a mapping; raises :class:`ProfileError` naming ``source`` otherwise."""
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def check_schema_version(data: dict[str, Any], source: str, required: bool = True) -> None:
    """``schema_version`` one this rig reads (an int, not ``true`` or ``1.0``); absent is an error when
    ``required``. Raises :class:`ProfileError`."""
    if "schema_version" not in data:
        if required:
            raise ProfileError(f"{source}: schema_version: required field missing")
        return
    v = data["schema_version"]
    if type(v) is not int or v not in SCHEMA_VERSIONS:
        want = " or ".join(map(str, SCHEMA_VERSIONS))
        raise ProfileError(f"{source}: schema_version: expected {want}, got {short_repr(v)}")


def validate_spec(
    model: type[M], data: Any, source: str, context: dict[str, Any] | None = None, version_required: bool = True
) -> M:
    """Already-read spec data validated by ``model`` (top-level mapping, ``schema_version``, the model with
    ``context``); raises :class:`ProfileError` with one line naming ``source`` and the field."""
    data = top_level_mapping(data, source)
    check_schema_version(data, source, version_required)
    try:
        return model.model_validate(data, context=context)
    except ValidationError as e:
        raise ProfileError(validation_message(e, source, model=model)) from None


def load_spec(path: str | Path, model: type[M], version_required: bool = True) -> tuple[M, dict[str, Any]]:
    """Read and validate a spec file; returns the model and the file's data. Raises :class:`ProfileError`."""
    data = read_spec(path)
    return validate_spec(model, data, str(path), version_required=version_required), data


def file_in_spec(spec_file: str | Path, where: str, written: str, what: str = "profile file") -> Path:
    """The file a spec file names at ``where`` (``profiles.0``, ``suite``): relative to the spec file's directory,
    or absolute, else the shipped file of that name (``paper/sine_025hz``). Raises :class:`ProfileError` (``FILE:
    WHERE: no such WHAT 'x' (looked for PATH, …)``) when none is a regular file."""
    p = path_in_file(Path(spec_file).parent, written)
    if p.is_file():
        return p
    try:  # not beside the spec file: a shipped file of that name (paper/sine_025hz), as on the command line
        return shipped(str(written))
    except (FileNotFoundError, TypeError, ValueError):
        raise ProfileError(
            f"{spec_file}: {where}: no such {what} {short_repr(written)} (looked for {p}, and no shipped file of "
            "that name)"
        ) from None


def check_controllers(spec_file: str | Path, where: str, names: list[str] | tuple[str, ...]) -> list[type[Controller]]:
    """The controller classes ``names`` name (a spec file's list at ``where``); raises :class:`ProfileError`
    (``FILE: WHERE.I: ...``, with the registered names) for one that is not registered."""
    classes = []
    for i, name in enumerate(names):
        try:
            classes.append(controller_class(name))
        except InputError as e:
            raise ProfileError(f"{spec_file}: {where}.{i}: {e}") from None
    return classes
