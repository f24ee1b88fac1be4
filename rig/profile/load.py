"""Loading a profile: YAML and ``--set`` overrides become one immutable, validated :class:`Profile`.

Every problem is raised as one :class:`~rig.core.errors.ProfileError` line: ``FILE: FIELD.PATH: what was expected,
got VALUE``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from rig.controllers import controller_class
from rig.controllers.base import Controller, ControllerParams
from rig.core.errors import InputError, ProfileError
from rig.core.yamlio import load_yaml_text, short_repr
from rig.plant.params import PlantParams, preset_overrides
from rig.profile.messages import validation_message
from rig.profile.models import ChirpRef, ProfileSpec, SinusoidRef, SmoothedStepRef
from rig.profile.overlays import PlantOverlay, apply_plant_overlay
from rig.profile.overrides import apply_overrides
from rig.profile.specfile import read_spec, validate_spec
from rig.profile.trajectories import CHUNK


@dataclass(frozen=True)
class Profile:
    """A validated profile: the spec, where it came from, and the resolved plant and controller parameters."""

    spec: ProfileSpec
    source: str
    sha256: str
    overrides: tuple[str, ...]
    plant: PlantParams
    controller_params: dict[str, ControllerParams] = field(default_factory=dict)
    plant_overlay: PlantOverlay | None = None  # --plant-fit / a station's plant: applied before the overrides

    @property
    def name(self) -> str:
        return self.spec.name

    def params_for(self, controller: str, cls: type[Controller] | None = None) -> ControllerParams:
        """The validated gains of ``controller``: the profile's ``controller.params.<name>``, looked up under the
        name given and under the class's own ``name``, or the controller's defaults."""
        cls = cls or controller_class(controller)
        for key in (controller, cls.name):
            if key in self.controller_params:
                return self.controller_params[key]
        return cls.Params()


def _resolve_plant(spec: ProfileSpec, source: str) -> PlantParams:
    merged = dict(preset_overrides(spec.plant.preset))
    merged["payload_kg"] = spec.plant.payload_kg
    for key, value in spec.plant.params.items():
        if key == "payload_kg":
            raise ProfileError(f"{source}: plant.params.payload_kg: set plant.payload_kg instead")
        merged[key] = value
    try:
        plant = PlantParams(**merged)
    except ValidationError as e:
        raise ProfileError(validation_message(e, source, prefix="plant.params", model=PlantParams)) from None
    n_sub = spec.period_s / plant.h_sim_s
    if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
        raise ProfileError(
            f"{source}: plant.params.h_sim_s: must divide period_s ({spec.period_s}) into a "
            f"whole number of steps, got {plant.h_sim_s}"
        )
    return plant


def _resolve_controllers(spec: ProfileSpec, source: str) -> dict[str, ControllerParams]:
    try:
        main = controller_class(spec.controller.name)
    except InputError as e:
        raise ProfileError(f"{source}: controller.name: {e}") from None
    out: dict[str, ControllerParams] = {}
    for cname, params in spec.controller.params.items():
        if cname == main.name:
            cls = main
        else:
            try:
                cls = controller_class(cname)
            except InputError as e:
                raise ProfileError(f"{source}: controller.params.{cname}: {e}") from None
        if not isinstance(params, dict):
            raise ProfileError(
                f"{source}: controller.params.{cname}: expected a mapping of gains, got {short_repr(params)}"
            )
        try:
            out[cname] = cls.Params(**params)
        except ValidationError as e:
            raise ProfileError(
                validation_message(e, source, prefix=f"controller.params.{cname}", model=cls.Params)
            ) from None
    return out


def _check_stroke(spec: ProfileSpec, plant: PlantParams, source: str) -> None:
    """Refuse a reference that leaves the cylinder's stroke (±stroke_m/2) anywhere in the run."""
    ref = spec.reference
    half = plant.stroke_m / 2
    if isinstance(ref, (SinusoidRef, SmoothedStepRef, ChirpRef)):
        lo, hi = ref.offset_m - ref.amplitude_m, ref.offset_m + ref.amplitude_m
        where = ""
    else:  # sampled on the run's ticks (a spline may overshoot its samples; S-curves and sums of sines peak anywhere)
        n = int(round(spec.duration_s / spec.period_s)) + 1
        t = np.arange(n) * spec.period_s
        x = np.concatenate([ref.sample(t[i : i + CHUNK])[:, 0] for i in range(0, n, CHUNK)])
        i = int(np.argmax(np.abs(x)))
        lo = hi = float(x[i])
        where = f" at t = {t[i]:g} s"
    if lo < -half - 1e-12 or hi > half + 1e-12:
        worst = lo if -lo > hi else hi
        raise ProfileError(
            f"{source}: reference: reaches x = {worst * 1e3:.1f} mm{where}, outside the stroke ±{half * 1e3:.0f} mm "
            "(plant.params.stroke_m)"
        )


def profile_from_data(
    data: Any,
    source: str,
    sha256: str = "",
    overrides: tuple[str, ...] = (),
    base_dir: Path | None = None,
    plant_overlay: PlantOverlay | None = None,
) -> Profile:
    """Validate already-parsed profile data; raises :class:`ProfileError` with one line on any problem.

    ``base_dir`` is where a relative path in the profile (a table reference's file) is looked for; default the
    current directory."""
    spec = validate_spec(ProfileSpec, data, source, context={"base_dir": base_dir})
    plant = _resolve_plant(spec, source)
    _check_stroke(spec, plant, source)
    ctl = _resolve_controllers(spec, source)
    return Profile(
        spec=spec,
        source=source,
        sha256=sha256,
        overrides=tuple(overrides),
        plant=plant,
        controller_params=ctl,
        plant_overlay=plant_overlay,
    )


def load_profile_text(
    text: str,
    source: str,
    overrides: list[str] | tuple[str, ...] = (),
    plant_overlay: PlantOverlay | None = None,
) -> Profile:
    """Parse and validate profile YAML text; raises :class:`ProfileError`."""
    data = apply_plant_overlay(load_yaml_text(text, source), plant_overlay)
    data = apply_overrides(data, list(overrides)) if overrides else data
    sha = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()
    return profile_from_data(data, source, sha, tuple(overrides), plant_overlay=plant_overlay)


def load_profile(
    path: str | Path, overrides: list[str] | tuple[str, ...] = (), plant_overlay: PlantOverlay | None = None
) -> Profile:
    """Load and validate a profile file; a plant overlay (``--plant-fit``) replaces plant params of the file, then
    the ``--set`` overrides apply; raises :class:`ProfileError`."""
    path = Path(path)
    data = apply_plant_overlay(read_spec(path), plant_overlay)
    if overrides:
        data = apply_overrides(data, list(overrides))
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    return profile_from_data(data, str(path), sha, tuple(overrides), base_dir=path.parent, plant_overlay=plant_overlay)
