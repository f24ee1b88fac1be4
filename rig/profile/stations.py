"""Station files: a bench's set-up kept apart from the test profiles, so one profile runs on every bench
(``rig run PROFILE --station profiles/stations/can0.yaml``).

A station file holds ``schema_version: 1`` (optional), ``name``, ``description``, a ``backend:`` mapping with the
keys a profile's ``backend:`` section takes (interface, channel, bitrate, emulator, ...) and/or a ``plant:`` overlay
(``plant: {params: {...}}``, as ``rig identify`` writes for this bench's cylinder). ``rig validate`` checks one like a
profile: the backend options by the backend they name (``can`` unless said otherwise) without opening
anything, the plant overlay field by field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np

from rig.core.errors import BackendUnavailableError, InputError
from rig.core.yamlio import short_repr
from rig.drivers import backend_class
from rig.drivers.base import RunSetup
from rig.plant.params import PlantParams
from rig.profile.models import StrictModel
from rig.profile.overlays import plant_overlay_from_data
from rig.profile.specfile import read_spec, validate_spec

DEFAULT_BACKEND = "can"


class StationSpec(StrictModel):
    """A station file's top level; the backend options are checked by the backend they name, the plant overlay
    field by field (:func:`check_station`)."""

    schema_version: Literal[1] = 1
    name: str = ""
    description: str = ""
    backend: Optional[dict[str, Any]] = None
    plant: Any = None


#: the top-level keys of a station file
STATION_KEYS = frozenset(StationSpec.model_fields)


def is_station(data: object) -> bool:
    """A station file's content: a ``backend:`` mapping or a ``plant:`` overlay, and nothing else a profile holds."""
    return isinstance(data, dict) and ("backend" in data or "plant" in data) and set(data) <= STATION_KEYS


def read_station(path: Path) -> dict[str, Any]:
    """A station file's data, its top level validated (:class:`StationSpec`, ``schema_version`` optional); raises
    :class:`~rig.core.errors.ProfileError` (an InputError) with one line naming the file."""
    data = read_spec(path)
    if not (isinstance(data.get("backend"), dict) or "plant" in data):
        raise InputError(f"{path}: expected a station file with a backend: mapping (and/or a plant: overlay)")
    spec = validate_spec(StationSpec, data, str(path), version_required=False)
    name = (spec.backend or {}).get("name", DEFAULT_BACKEND)
    if not isinstance(name, str):
        raise InputError(f"{path}: backend.name: expected a backend name, got {short_repr(name)}")
    try:
        backend_class(name)  # an unknown name was reported later, without the file it came from
    except InputError as e:
        raise InputError(f"{path}: backend.name: {e}") from None
    except BackendUnavailableError:
        pass  # a known backend this machine cannot load: the command that opens it says so
    return data


def load_station(path: Path) -> dict[str, Any]:
    """A station file's ``backend:`` options (with ``name`` if it names a backend; empty when it has none)."""
    return dict(read_station(path).get("backend") or {})


def check_station(path: Path) -> tuple[str, dict[str, Any]]:
    """Validate a station file: its backend options with the backend it names, its plant overlay field by field;
    returns (backend, options). Raises InputError naming the file."""
    data = read_station(path)
    if "plant" in data:
        plant_overlay_from_data(data["plant"], str(path))
    options = dict(data.get("backend") or {})
    name = str(options.pop("name", DEFAULT_BACKEND))
    if not data.get("backend"):
        return name, options
    cls = backend_class(name)
    setup = RunSetup(plant=PlantParams(), period_s=1e-3, n_ticks=1, seed=0, x0_m=0.0, dist_x_m=np.zeros(1),
                     options=options)  # fmt: skip
    try:
        cls.check_options(setup)
    except InputError as e:
        raise InputError(f"{path}: backend: {e}") from None
    return name, options
