"""Plant overlays: a calibrated plant (``rig identify``'s ``plant_fit.yaml``) or a station's own plant, whose
``plant.params`` replace a profile's own (``--set`` still wins).
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from rig.core.errors import ProfileError
from rig.plant.params import PlantParams
from rig.profile.messages import validation_message
from rig.profile.specfile import read_spec

#: top-level keys of a plant overlay file: the overlay, and the provenance rig identify writes beside it (ignored)
OVERLAY_KEYS = ("plant", "identified")
#: PlantParams fields an overlay may not set: the payload is the test case's (plant.payload_kg of the profile)
_NOT_IN_OVERLAY = ("payload_kg",)


@dataclass(frozen=True)
class PlantOverlay:
    """``plant.params`` values that replace a profile's own (the command line's ``--set`` still wins)."""

    source: str
    sha256: str
    params: dict[str, Any]

    def describe(self) -> dict[str, Any]:
        return {"source": self.source, "sha256": self.sha256, "params": dict(self.params)}


def plant_overlay_from_data(data: Any, source: str, sha256: str = "", where: str = "plant") -> PlantOverlay:
    """Validate a ``plant: {params: {...}}`` section; raises :class:`ProfileError` naming ``source`` and the field.

    Each value is checked against its PlantParams field on its own (bounds, type); the merged plant is validated
    again with the profile it is applied to."""
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: {where}: expected a mapping with params:, got {type(data).__name__}")
    unknown = sorted(set(data) - {"params"})
    if unknown:
        raise ProfileError(f"{source}: {where}.{unknown[0]}: unknown field; valid fields: params")
    params = data.get("params") or {}
    if not isinstance(params, dict):
        raise ProfileError(f"{source}: {where}.params: expected a mapping of plant fields, got {params!r}")
    for key in params:
        if key in _NOT_IN_OVERLAY:
            raise ProfileError(f"{source}: {where}.params.{key}: not in an overlay (the profile's plant.payload_kg)")
    try:
        PlantParams(**params)
    except ValidationError as e:
        raise ProfileError(validation_message(e, source, prefix=f"{where}.params", model=PlantParams)) from None
    except TypeError as e:
        raise ProfileError(f"{source}: {where}.params: field names must be strings ({e})") from None
    return PlantOverlay(source, sha256, dict(params))


def load_plant_overlay(path: str | Path) -> PlantOverlay:
    """A plant overlay file (``plant_fit.yaml``: top-level ``plant:``); raises :class:`ProfileError`."""
    path = Path(path)
    if not path.is_file():
        raise ProfileError(f"{path}: no such plant overlay file")
    data = read_spec(path)
    if "plant" not in data:
        raise ProfileError(f"{path}: expected a plant overlay with a top-level plant: section (rig identify's output)")
    unknown = sorted(set(data) - set(OVERLAY_KEYS))
    if unknown:
        raise ProfileError(f"{path}: {unknown[0]}: unknown top-level field; valid: {', '.join(OVERLAY_KEYS)}")
    return plant_overlay_from_data(data["plant"], str(path), hashlib.sha256(path.read_bytes()).hexdigest())


def merge_overlays(*overlays: PlantOverlay | None) -> PlantOverlay | None:
    """Later overlays win; None if none is given."""
    given = [o for o in overlays if o is not None]
    if not given:
        return None
    if len(given) == 1:
        return given[0]
    params: dict[str, Any] = {}
    for o in given:
        params.update(o.params)
    return PlantOverlay(" + ".join(o.source for o in given), ",".join(o.sha256 for o in given), params)


def apply_plant_overlay(data: Any, overlay: PlantOverlay | None) -> Any:
    """Profile data with the overlay's params merged over its ``plant.params`` (a copy)."""
    if overlay is None or not isinstance(data, dict):
        return data
    data = copy.deepcopy(data)
    plant = data.get("plant")
    if plant is None:
        plant = data["plant"] = {}
    if not isinstance(plant, dict):
        return data  # the profile's own validation reports it
    params = plant.get("params") or {}
    if isinstance(params, dict):
        plant["params"] = {**params, **overlay.params}
    return data
