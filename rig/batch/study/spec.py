"""A study file (``profiles/paper/study.yaml``): its schema, loading, and each reading as ``--set`` overrides
on a clean base (docs/readings.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from rig.batch.suite import load_suite
from rig.batch.table3 import PAPER_CONTROLLERS
from rig.controllers import controller_class
from rig.core.errors import InputError, ProfileError
from rig.core.yamlio import load_yaml_file
from rig.profile.load import Profile, load_profile
from rig.profile.messages import validation_message

STUDY_JSON = "study.json"
READINGS_MD = "readings.md"
ON_STOP_M = 0.5e-3  # within this of a stroke end the piston sits on its cushion
RULE_KEYS = ("no_error", "ordering", "within_2x", "arnnc_at_or_below_paper", "sum_log_ratio")
RULE_TEXT = {
    "no_error": "fewest runs ending ERROR",
    "ordering": "most cases × seeds with ARNNC < ARC < DRC",
    "within_2x": "most runs within 2× of the paper's s1rms",
    "arnnc_at_or_below_paper": "most cases × seeds with ARNNC at or below the paper",
    "sum_log_ratio": "smallest sum over runs of |log(sim/paper)| (closest to the paper overall)",
}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ReadingSpec(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    label: str = Field("", description="the readings.md entry it belongs to (A7, A24, ...)")
    description: str = ""
    literal: bool = Field(
        True, description="whether the reading follows the paper's literal text (false: a departure, say why)"
    )
    why: str = Field("", description="for a departure from the literal text: why one would read it so")
    shipped: bool = Field(False, description="apply nothing: the profiles as shipped")
    set: dict[str, Any] = Field(
        default_factory=dict,
        description="controller parameters set for every controller of the study; a value '$plant.payload_kg' "
        "is the case's declared payload",
    )
    set_for: dict[str, dict[str, Any]] = Field(default_factory=dict, description="parameters for one controller")

    @model_validator(mode="after")
    def _shipped_alone(self):
        if self.shipped and (self.set or self.set_for):
            raise ValueError(f"reading {self.name}: shipped: true applies nothing; drop set/set_for")
        return self


class VariantSpec(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    description: str = ""
    set: dict[str, Any] = Field(default_factory=dict)


class GeneralCase(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    profile: str
    description: str = ""
    overrides: list[str] = Field(
        default_factory=list,
        description="--set overrides; in controller.params.{c}.FIELD=VALUE, {c} is every controller of the section "
        "that has FIELD, and a VALUE $plant.payload_kg is the case's payload",
    )


class VariantsSpec(_Strict):
    controller: str = "arnnc_plus"
    compare: list[str] = Field(default_factory=lambda: ["arc", "arnnc"])
    items: list[VariantSpec] = Field(default_factory=list)
    extra_cases: list[GeneralCase] = Field(
        default_factory=list, description="cases beyond the suite's (long runs, heavy loads) every variant also runs"
    )
    extra_seeds: list[int] = Field(default_factory=lambda: [1])


class GeneralisationSpec(_Strict):
    controllers: list[str] = Field(default_factory=lambda: ["arc", "arnnc", "arnnc_plus"])
    seeds: list[int] = Field(default_factory=lambda: [1])
    cases: list[GeneralCase] = Field(default_factory=list)


class WarmStartSpec(_Strict):
    """Warm start against cold: per case, controller and seed a training run (seed + ``train_seed_offset``) leaves
    its learned state; a cold run and a run warm-started from that state (both with the seed) are compared over the
    first reference period, over 0–10 s and over the final metric window."""

    controllers: list[str] = Field(default_factory=lambda: ["arnnc"], min_length=1)
    cases: list[str] = Field(min_length=1, description="names of the suite's profiles")
    seeds: list[int] = Field(default_factory=lambda: [1, 2, 3], min_length=1)
    train_seed_offset: int = Field(100, ge=1)
    goal_ratio: float = Field(5.0, gt=0.0, description="cold/warm first-period s1rms to reach on every seed")
    final_tolerance: float = Field(0.02, ge=0.0, description="warm's final-window s1rms may exceed cold's by this")


class StudySpec(_Strict):
    schema_version: int = Field(ge=1, le=1)
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    suite: str = Field(description="the suite file whose profiles are the cases (relative to the study file)")
    controllers: list[str] = Field(default_factory=lambda: list(PAPER_CONTROLLERS), min_length=1)
    seeds: list[int] = Field(default_factory=lambda: [1, 2, 3], min_length=1)
    rule: list[Literal["no_error", "ordering", "within_2x", "arnnc_at_or_below_paper", "sum_log_ratio"]] = Field(
        default_factory=lambda: ["no_error", "ordering", "within_2x", "arnnc_at_or_below_paper"],
        min_length=1,
        description="how the defaults are chosen: readings ranked by these keys in turn",
    )
    readings: list[ReadingSpec] = Field(min_length=1)
    variants: Optional[VariantsSpec] = None
    generalisation: Optional[GeneralisationSpec] = None
    warm_start: Optional[WarmStartSpec] = None

    @model_validator(mode="after")
    def _unique(self):
        names = [r.name for r in self.readings]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"readings: two readings share the name {sorted(dup)[0]!r}")
        if any(s < 0 for s in self.seeds):
            raise ValueError("seeds: must be >= 0")
        return self


@dataclass(frozen=True)
class Study:
    spec: StudySpec
    source: Path
    cases: tuple[Profile, ...]


def load_study(path: str | Path) -> Study:  # noqa: C901 - issue 17: to split
    """Load and check a study file: the suite, every controller and every parameter a reading sets (validated by
    the controller's own ``Params`` on every case). Raises :class:`ProfileError` with one line."""
    path = Path(path)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = StudySpec(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, str(path), model=StudySpec)) from None
    suite_path = path.parent / spec.suite
    if not suite_path.is_file():
        raise ProfileError(f"{path}: suite: no such suite file {spec.suite!r} (looked for {suite_path})")
    suite = load_suite(suite_path)
    ctls = list(spec.controllers)
    if spec.variants:
        ctls += [spec.variants.controller, *spec.variants.compare]
    if spec.generalisation:
        ctls += spec.generalisation.controllers
    if spec.warm_start:
        ctls += spec.warm_start.controllers
    for c in ctls:
        try:
            controller_class(c)
        except InputError as e:
            raise ProfileError(f"{path}: controllers: {e}") from None
    study = Study(spec, path, suite.profiles)
    if spec.warm_start:
        known = {p.name for p in study.cases}
        for c in spec.warm_start.cases:
            if c not in known:
                raise ProfileError(f"{path}: warm_start.cases: {c!r} is not a case of {spec.suite}")
    # every reading on every case must validate now, not in run 600
    for r in spec.readings:
        for prof in study.cases:
            try:
                load_profile(prof.source, reading_overrides(study, r, prof))
            except ProfileError as e:
                raise ProfileError(f"{path}: readings.{r.name}: {e}") from None
    if spec.variants:
        for v in spec.variants.items:
            over = [f"controller.params.{spec.variants.controller}.{k}={_yaml(val)}" for k, val in v.set.items()]
            try:
                load_profile(study.cases[0].source, over)
            except ProfileError as e:
                raise ProfileError(f"{path}: variants.{v.name}: {e}") from None
    if spec.generalisation:
        for g in spec.generalisation.cases:
            p = path.parent / g.profile
            if not p.is_file():
                raise ProfileError(f"{path}: generalisation.{g.name}: no such profile {g.profile!r}")
            try:
                general_overrides(spec.generalisation.controllers, g, p)
            except ProfileError as e:
                raise ProfileError(f"{path}: generalisation.{g.name}: {e}") from None
    return study


def _yaml(v: Any) -> str:
    """A value as the YAML text of a ``--set`` override."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml(x) for x in v) + "]"
    return str(v)


def _resolve(value: Any, prof: Profile) -> Any:
    if isinstance(value, str) and value.startswith("$"):
        if value == "$plant.payload_kg":
            return prof.spec.plant.payload_kg
        raise ProfileError(f"unknown reference {value!r}; only $plant.payload_kg (the payload the case declares)")
    return value


def general_overrides(controllers: list[str], case: GeneralCase, profile_path: Path) -> tuple[str, ...]:
    """A generalisation case's overrides with ``{c}`` expanded and ``$plant.payload_kg`` resolved; the result is
    validated by loading the profile with it (raises :class:`ProfileError`)."""
    plain = [o for o in case.overrides if "{c}" not in o and "=$" not in o]
    prof = load_profile(profile_path, plain)
    out = list(plain)
    for o in case.overrides:
        if "{c}" not in o and "=$" in o:
            key, _, value = o.partition("=")
            out.append(f"{key}={_yaml(_resolve(value.strip(), prof))}")
    for o in case.overrides:
        if "{c}" not in o:
            continue
        key, _, value = o.partition("=")
        field = key.rsplit(".", 1)[-1]
        for c in controllers:
            if field in controller_class(c).Params.model_fields:
                out.append(f"{key.replace('{c}', c)}={_yaml(_resolve(value.strip(), prof))}")
    load_profile(profile_path, out)
    return tuple(out)


def reading_overrides(study: Study, reading: ReadingSpec, prof: Profile) -> list[str]:
    """The ``--set`` overrides that apply ``reading`` to case ``prof``: every parameter any reading of the study
    touches reset to the controller's default, then the reading's own values."""
    if reading.shipped:
        return []
    touched: set[str] = set()
    for r in study.spec.readings:
        touched |= set(r.set)
        for d in r.set_for.values():
            touched |= set(d)
    out = []
    for c in study.spec.controllers:
        cls = controller_class(c)
        defaults = cls.Params().model_dump()
        own = {**reading.set, **reading.set_for.get(c, {})}
        for key in sorted(touched):
            if key in own:
                out.append(f"controller.params.{c}.{key}={_yaml(_resolve(own[key], prof))}")
            elif key in defaults:
                out.append(f"controller.params.{c}.{key}={_yaml(defaults[key])}")
    for c in reading.set_for:
        if c not in study.spec.controllers:
            raise ProfileError(f"readings.{reading.name}.set_for.{c}: not a controller of the study")
    return out
