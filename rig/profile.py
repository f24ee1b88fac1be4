"""Test profiles: the one boundary where untrusted YAML and ``--set`` overrides become immutable, validated objects.

A profile names a reference trajectory, the plant preset and overrides, sensor disturbances, the controller and
its gain overrides, the metric window, pass/fail criteria and safety limits. Nothing in the 1 kHz path reads YAML
or pydantic: the supervisor turns a :class:`Profile` into arrays before the loop starts.

Every problem is raised as one :class:`~rig.errors.ProfileError` line:
``FILE: FIELD.PATH: what was expected, got VALUE``.
"""

from __future__ import annotations

import copy
import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from rig.controllers import controller_class
from rig.controllers.base import Controller, ControllerParams
from rig.drivers.plant_params import PlantParams, preset_names, preset_overrides
from rig.errors import InputError, ProfileError
from rig.metrics import METRIC_NAMES
from rig.yamlio import load_yaml_file, load_yaml_text, short_repr

SCHEMA_VERSION = 1


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class SinusoidRef(_Strict):
    """x1r = offset + A·sin(2πf·t + phase); the paper's cases use phase −π/2: x1r(0) = −A (docs/experiments.md)."""

    kind: Literal["sinusoid"]
    amplitude_m: float = Field(0.09, gt=0.0, le=1.0)
    frequency_hz: float = Field(ge=1e-4, le=20.0)
    phase_rad: float = Field(-math.pi / 2, ge=-2 * math.pi, le=2 * math.pi)
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)


class SmoothedStepRef(_Strict):
    """Back-and-forth ±A, septic (7th-order) transitions whose first three derivatives vanish (docs/experiments.md)."""

    kind: Literal["smoothed_step"]
    amplitude_m: float = Field(0.09, gt=0.0, le=1.0)
    period_s: float = Field(8.0, gt=0.0, le=3600.0)
    rise_start_s: float = Field(1.0, ge=0.0)
    fall_start_s: float = Field(5.0, ge=0.0)
    transition_s: float = Field(1.0, gt=0.0)
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)

    @model_validator(mode="after")
    def _ordered(self) -> SmoothedStepRef:
        if self.rise_start_s + self.transition_s > self.fall_start_s:
            raise ValueError("rise_start_s + transition_s must be <= fall_start_s")
        if self.fall_start_s + self.transition_s > self.period_s:
            raise ValueError("fall_start_s + transition_s must be <= period_s")
        return self


Reference = Annotated[Union[SinusoidRef, SmoothedStepRef], Field(discriminator="kind")]


class _Window(_Strict):
    start_s: float = Field(ge=0.0)
    end_s: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _ordered(self):
        if self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be > start_s ({self.start_s})")
        return self


class SensorStep(_Window):
    """A constant offset added to the sensor output for start_s <= t < end_s (paper case IV-a)."""

    kind: Literal["sensor_step"]
    signal: Literal["position"] = "position"
    magnitude_m: float = Field(ge=-0.2, le=0.2)


class SensorSine(_Window):
    """amplitude·sin(2πf·(t − start_s) + phase) added to the sensor output for start_s <= t < end_s (case IV-b)."""

    kind: Literal["sensor_sine"]
    signal: Literal["position"] = "position"
    amplitude_m: float = Field(ge=0.0, le=0.2)
    frequency_hz: float = Field(gt=0.0, le=200.0)
    phase_rad: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi)


Disturbance = Annotated[Union[SensorStep, SensorSine], Field(discriminator="kind")]


class PlantSection(_Strict):
    preset: str = "faithful"
    payload_kg: float = Field(0.0, ge=0.0, le=1000.0)
    params: dict[str, Any] = Field(default_factory=dict)

    @field_validator("preset")
    @classmethod
    def _known_preset(cls, v: str) -> str:
        names = preset_names()
        if v not in names:
            raise ValueError(f"unknown plant preset {short_repr(v)}; valid presets: {', '.join(names)}")
        return v


class ControllerSection(_Strict):
    name: str = "baseline"
    params: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="gain overrides keyed by controller name"
    )
    warm_start: Optional[str] = Field(
        None, min_length=1, description="run directory whose controller_state.json starts θ̂ and the weights"
    )


class MetricsSection(_Strict):
    window_s: float = Field(12.0, gt=0.0, description="the paper's metric window: the last 12 s")
    convergence_window_s: Optional[float] = Field(
        None,
        gt=0.0,
        description="rolling RMS window of convergence_s; default max(2 s, one reference period): "
        "a shorter window measures the error's phase dependence, not convergence",
    )


class Limits(_Strict):
    min: Optional[float] = None
    max: Optional[float] = None

    @model_validator(mode="after")
    def _some(self):
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min ({self.min}) must be <= max ({self.max})")
        return self


class SafetySection(_Strict):
    """Interlocks checked every tick; any trip ends the run in the safe state with outcome ERROR."""

    x_limit_m: float = Field(
        0.101,
        gt=0.0,
        le=2.5,
        description="soft limit on the measured position, ±. The default is the stroke end + 1 mm, a position the "
        "cylinder cannot reach (a sensor fault): the paper's ±90 mm references come within 10 mm of "
        "the cushions, and a biased controller legitimately touches them",
    )
    p_min_pa: float = Field(2.0e4, ge=0.0)
    p_max_pa: float = Field(6.9e5, gt=0.0)
    max_missed_ticks: int = Field(100, ge=0, description="loop overrun budget (--realtime)")
    max_late_s: float = Field(0.01, gt=0.0, description="a single tick later than this trips")

    @model_validator(mode="after")
    def _ordered(self):
        if self.p_min_pa >= self.p_max_pa:
            raise ValueError("p_min_pa must be < p_max_pa")
        return self


class ProfileSpec(_Strict):
    schema_version: Literal[1]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    duration_s: float = Field(gt=0.0, le=86400.0)
    period_s: float = Field(0.001, ge=1e-4, le=0.01)
    seed: int = Field(1, ge=0, lt=2**63)
    reference: Reference
    plant: PlantSection = Field(default_factory=PlantSection)
    disturbances: list[Disturbance] = Field(default_factory=list)
    controller: ControllerSection = Field(default_factory=ControllerSection)
    metrics: MetricsSection = Field(default_factory=MetricsSection)
    criteria: dict[str, Limits] = Field(default_factory=dict)
    safety: SafetySection = Field(default_factory=SafetySection)
    backend: dict[str, Any] = Field(
        default_factory=dict,
        description="backend name and options (interface, channel, bitrate, ...); a "
        "station file or the command line overrides them",
    )

    @field_validator("criteria")
    @classmethod
    def _known_metrics(cls, v: dict) -> dict:
        for key in v:
            if key not in METRIC_NAMES:
                raise ValueError(f"unknown metric {short_repr(key)}; valid metrics: {', '.join(METRIC_NAMES)}")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> ProfileSpec:
        cw = self.metrics.convergence_window_s
        if cw is not None and cw > self.duration_s:
            raise ValueError(f"metrics.convergence_window_s: must be <= duration_s ({self.duration_s:g}), got {cw:g}")
        if self.metrics.window_s > self.duration_s:
            raise ValueError(
                f"metrics.window_s: must be <= duration_s ({self.duration_s:g}), got {self.metrics.window_s:g}"
            )
        ticks = self.duration_s / self.period_s
        if abs(ticks - round(ticks)) > 1e-6:
            raise ValueError(
                f"duration_s: must be a whole number of period_s ({self.period_s:g}), got {self.duration_s:g}"
            )
        return self


_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_\-]+$")
_TAGGED_NAMES = ("sinusoid", "smoothed_step", "sensor_step", "sensor_sine")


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


def _fmt_error(err: dict, model: Optional[type[BaseModel]] = None) -> str:
    loc = _fmt_loc(err.get("loc", ()))
    typ = err.get("type", "")
    msg = err.get("msg", "invalid")
    if typ == "extra_forbidden":
        valid = _valid_fields(model, err.get("loc", ())[:-1]) if model else None
        hint = f"; valid fields: {', '.join(valid)}" if valid else ""
        return f"{loc}: unknown field{hint}"
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    got = err.get("input", None)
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
    "sensor_step": SensorStep,
    "sensor_sine": SensorSine,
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
        first = f"{prefix}.{first}" if not first.startswith("(top level)") else f"{prefix}: {first.split(': ', 1)[1]}"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{source}: {first}{more}".replace("\r", "\\r").replace("\n", "\\n")


# --------------------------------------------------------------------------------------------------------------
# --set overrides


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``a.b.c=value`` into its path and a YAML-parsed value; raises ProfileError on bad syntax."""
    if "=" not in text:
        raise ProfileError(f"--set {short_repr(text)}: expected KEY.PATH=VALUE")
    key, value = text.split("=", 1)
    path = key.strip().split(".")
    if not key.strip() or any(not p for p in path):
        raise ProfileError(f"--set {short_repr(text)}: expected KEY.PATH=VALUE with a non-empty dotted key")
    if len(key) > 200:
        raise ProfileError(f"--set {short_repr(key)}: a key path of {len(key)} characters is not a profile field")
    parsed = load_yaml_text(value, f"--set {key}") if value.strip() else None
    return path, parsed


def overrides_for_other_controllers(overrides: list[str] | tuple[str, ...], names: set[str]) -> list[str]:
    """The ``--set controller.params.X...`` overrides whose X is none of ``names`` (the run's controller): a single
    run would silently ignore them."""
    out = []
    for text in overrides:
        key = text.split("=", 1)[0].strip().split(".")
        if len(key) >= 3 and key[:2] == ["controller", "params"] and key[2] not in names:
            out.append(text)
    return out


def apply_overrides(data: Any, overrides: list[str]) -> Any:
    """Return a copy of ``data`` with each ``--set`` override applied (lists indexed by number)."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        set_path(data, path, value)
    return data


def set_path(data: Any, path: list[str], value: Any) -> None:
    """Set ``value`` at the dotted ``path`` inside ``data`` in place, as ``--set`` does (lists by index; missing
    mappings are created); raises ProfileError naming the path when it cannot be followed."""
    node = data
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        where = ".".join(path[: depth + 1])
        if isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if part not in node or node[part] is None:
                    if path[depth + 1].isdigit():
                        raise ProfileError(
                            f"--set {where}.{path[depth + 1]}: no such list item ({where} is not in the profile)"
                        )
                    node[part] = {}
                node = node[part]
        elif isinstance(node, list):
            if not part.isdigit():
                raise ProfileError(f"--set {where}: expected a list index, got {short_repr(part)}")
            idx = int(part)
            if idx >= len(node):
                raise ProfileError(f"--set {where}: index {idx} out of range (the list has {len(node)} items)")
            if last:
                node[idx] = value
            else:
                node = node[idx]
        else:
            raise ProfileError(f"--set {where}: cannot set a field inside a {type(node).__name__}")


class OverridesFile(_Strict):
    """An overrides file (``--set-file``): the ``--set`` overrides of a suite's ``overrides:``, kept apart from
    the profiles (``rig tune`` writes its best gains as one)."""

    schema_version: Literal[1] = 1
    description: str = ""
    overrides: list[str] = Field(min_length=1)


def load_overrides_file(path: str | Path) -> tuple[str, ...]:
    """The overrides of an overrides file, each checked for KEY.PATH=VALUE syntax; raises :class:`ProfileError`
    with one line naming the file and the item."""
    path = Path(path)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping with an overrides: list, got {type(data).__name__}")
    try:
        spec = OverridesFile(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, str(path), model=OverridesFile)) from None
    except TypeError as e:
        raise ProfileError(f"{path}: (top level): field names must be strings ({e})") from None
    for i, text in enumerate(spec.overrides):
        try:
            parse_override(text)
        except ProfileError as e:
            raise ProfileError(f"{path}: overrides.{i}: {e}") from None
    return tuple(spec.overrides)


# --------------------------------------------------------------------------------------------------------------
# loading


@dataclass(frozen=True)
class Profile:
    """A validated profile: the spec, where it came from, and the resolved plant and controller parameters."""

    spec: ProfileSpec
    source: str
    sha256: str
    overrides: tuple[str, ...]
    plant: PlantParams
    controller_params: dict[str, ControllerParams] = field(default_factory=dict)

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


def profile_from_data(data: Any, source: str, sha256: str = "", overrides: tuple[str, ...] = ()) -> Profile:
    """Validate already-parsed profile data; raises :class:`ProfileError` with one line on any problem."""
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = ProfileSpec(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, source, model=ProfileSpec)) from None
    except TypeError as e:  # keys that are not strings
        raise ProfileError(f"{source}: (top level): field names must be strings ({e})") from None
    plant = _resolve_plant(spec, source)
    ctl = _resolve_controllers(spec, source)
    return Profile(
        spec=spec, source=source, sha256=sha256, overrides=tuple(overrides), plant=plant, controller_params=ctl
    )


def load_profile_text(text: str, source: str, overrides: list[str] | tuple[str, ...] = ()) -> Profile:
    """Parse and validate profile YAML text; raises :class:`ProfileError`."""
    data = load_yaml_text(text, source)
    data = apply_overrides(data, list(overrides)) if overrides else data
    sha = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()
    return profile_from_data(data, source, sha, tuple(overrides))


def load_profile(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Profile:
    """Load and validate a profile file with optional ``--set`` overrides; raises :class:`ProfileError`."""
    path = Path(path)
    data = load_yaml_file(path)
    if overrides:
        data = apply_overrides(data, list(overrides))
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    return profile_from_data(data, str(path), sha, tuple(overrides))
