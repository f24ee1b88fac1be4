"""A study file (``profiles/paper/study.yaml``): its schema, loading, and each reading as ``--set`` overrides
on a clean base (docs/readings.md).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Optional

from pydantic import Field, model_validator

from rig.batch.suite import load_suite
from rig.batch.table3 import PAPER_CONTROLLERS
from rig.controllers import controller_class
from rig.core.errors import ProfileError
from rig.core.formats import set_text
from rig.core.yamlio import path_in_file, short_repr
from rig.profile.load import Profile, load_profile
from rig.profile.specfile import SpecModel, check_controllers, file_in_spec, load_spec

STUDY_JSON = "study.json"
READINGS_MD = "readings.md"
ON_STOP_M = 0.5e-3  # within this of a stroke end the piston sits on its cushion
RULE_KEYS = ("no_error", "ordering", "within_2x", "arnnc_at_or_below_paper", "sum_log_ratio")
RuleKey = Literal["no_error", "ordering", "within_2x", "arnnc_at_or_below_paper", "sum_log_ratio"]
#: a study's rule when its file names none
DEFAULT_RULE: tuple[RuleKey, ...] = ("no_error", "ordering", "within_2x", "arnnc_at_or_below_paper")
RULE_TEXT = {
    "no_error": "fewest runs ending ERROR",
    "ordering": "most cases × seeds with ARNNC < ARC < DRC",
    "within_2x": "most runs within 2× of the paper's s1rms",
    "arnnc_at_or_below_paper": "most cases × seeds with ARNNC at or below the paper",
    "sum_log_ratio": "smallest sum over runs of |log(sim/paper)| (closest to the paper overall)",
}


class ReadingSpec(SpecModel):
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


class VariantSpec(SpecModel):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    description: str = ""
    set: dict[str, Any] = Field(default_factory=dict)


class GeneralCase(SpecModel):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    profile: str
    description: str = ""
    overrides: list[str] = Field(
        default_factory=list,
        description="--set overrides; in controller.params.{c}.FIELD=VALUE, {c} is every controller of the section "
        "that has FIELD, and a VALUE $plant.payload_kg is the case's payload",
    )


class VariantsSpec(SpecModel):
    controller: str = "arnnc_plus"
    compare: list[str] = Field(default_factory=lambda: ["arc", "arnnc"])
    items: list[VariantSpec] = Field(default_factory=list)
    extra_cases: list[GeneralCase] = Field(
        default_factory=list, description="cases beyond the suite's (long runs, heavy loads) every variant also runs"
    )
    extra_seeds: list[int] = Field(default_factory=lambda: [1])


class GeneralisationSpec(SpecModel):
    controllers: list[str] = Field(default_factory=lambda: ["arc", "arnnc", "arnnc_plus"])
    seeds: list[int] = Field(default_factory=lambda: [1])
    cases: list[GeneralCase] = Field(default_factory=list)


class WarmStartSpec(SpecModel):
    """Warm start against cold: per case, controller and seed a training run (seed + ``train_seed_offset``) leaves
    its learned state; a cold run and a run warm-started from that state (both with the seed) are compared over the
    first reference period, over 0–10 s and over the final metric window."""

    controllers: list[str] = Field(default_factory=lambda: ["arnnc"], min_length=1)
    cases: list[str] = Field(min_length=1, description="names of the suite's profiles")
    seeds: list[int] = Field(default_factory=lambda: [1, 2, 3], min_length=1)
    train_seed_offset: int = Field(100, ge=1)
    goal_ratio: float = Field(5.0, gt=0.0, description="cold/warm first-period s1rms to reach on every seed")
    final_tolerance: float = Field(0.02, ge=0.0, description="warm's final-window s1rms may exceed cold's by this")


class StudySpec(SpecModel):
    schema_version: Literal[1]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    suite: str = Field(description="the suite file whose profiles are the cases (relative to the study file)")
    controllers: list[str] = Field(default_factory=lambda: list(PAPER_CONTROLLERS), min_length=1)
    seeds: list[int] = Field(default_factory=lambda: [1, 2, 3], min_length=1)
    rule: list[RuleKey] = Field(
        default_factory=lambda: list(DEFAULT_RULE),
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
    #: the command line's ``--set`` overrides: every run's, beneath what its reading, variant or case sets
    overrides: tuple[str, ...] = ()


def load_study(path: str | Path, overrides: tuple[str, ...] = ()) -> Study:
    """Load and check a study file: the suite, every controller and every parameter a reading sets (validated by
    the controller's own ``Params`` on every case, with ``overrides`` beneath them). Raises :class:`ProfileError`
    with one line."""
    path = Path(path)
    spec, _ = load_spec(path, StudySpec)
    suite = load_suite(file_in_spec(path, "suite", spec.suite, "suite file"))
    _check_controllers(path, spec)
    overrides = tuple(overrides)
    if overrides:  # a bad --set names itself on the first case, before the study's own settings are checked
        load_profile(suite.profiles[0].source, overrides)
    study = Study(spec, path, suite.profiles, overrides)
    if spec.warm_start:
        known = {p.name for p in study.cases}
        for c in spec.warm_start.cases:
            if c not in known:
                raise ProfileError(f"{path}: warm_start.cases: {short_repr(c)} is not a case of {spec.suite}")
    # every reading on every case must validate now, not in run 600
    for r in spec.readings:
        for prof in study.cases:
            with _naming(path, f"readings.{r.name}"):
                load_profile(prof.source, [*overrides, *reading_overrides(study, r, prof)])
    if spec.variants:
        for v in spec.variants.items:
            with _naming(path, f"variants.{v.name}"):
                load_profile(study.cases[0].source, [*overrides, *variant_overrides(spec.variants, v)])
        for case in spec.variants.extra_cases:
            _check_case(path, f"variants.extra_cases.{case.name}", case, [spec.variants.controller], overrides)
    if spec.generalisation:
        for g in spec.generalisation.cases:
            _check_case(path, f"generalisation.{g.name}", g, spec.generalisation.controllers, overrides)
    return study


def _check_controllers(path: Path, spec: StudySpec) -> None:
    """Every controller any section names is registered."""
    check_controllers(path, "controllers", spec.controllers)
    if spec.variants:
        check_controllers(path, "variants.controller", [spec.variants.controller])
        check_controllers(path, "variants.compare", spec.variants.compare)
    if spec.generalisation:
        check_controllers(path, "generalisation.controllers", spec.generalisation.controllers)
    if spec.warm_start:
        check_controllers(path, "warm_start.controllers", spec.warm_start.controllers)


@contextlib.contextmanager
def _naming(path: Path, where: str) -> Iterator[None]:
    """A ProfileError inside names the study file and the entry it comes from."""
    try:
        yield
    except ProfileError as e:
        raise ProfileError(f"{path}: {where}: {e}") from None


def _check_case(
    path: Path, where: str, case: GeneralCase, controllers: list[str], overrides: tuple[str, ...] = ()
) -> None:
    """A case beyond the suite's: its profile file exists, its overrides validate on it (beneath the command line's
    ``overrides``, as the runs apply them)."""
    p = file_in_spec(path, where, case.profile)
    with _naming(path, where):
        own = general_overrides(controllers, case, p)
        if overrides:
            load_profile(p, [*overrides, *own])


def case_path(study_file: Path, case: GeneralCase) -> Path:
    """The profile file of a case beyond the suite's (relative to the study file)."""
    return path_in_file(Path(study_file).parent, case.profile)


def variant_overrides(variants: VariantsSpec, item: VariantSpec) -> tuple[str, ...]:
    """The ``--set`` overrides of one variant of the variants' controller."""
    return tuple(f"controller.params.{variants.controller}.{k}={set_text(v)}" for k, v in item.set.items())


def _resolve(value: Any, prof: Profile) -> Any:
    if isinstance(value, str) and value.startswith("$"):
        if value == "$plant.payload_kg":
            return prof.spec.plant.payload_kg
        raise ProfileError(f"unknown reference {value!r}; only $plant.payload_kg (the payload the case declares)")
    return value


def _override_text(text: str, prof: Profile) -> str:
    """An override's value as written (YAML text), a ``$plant.payload_kg`` replaced by the case's payload."""
    text = text.strip()
    return set_text(_resolve(text, prof)) if text.startswith("$") else text


def general_overrides(controllers: list[str], case: GeneralCase, profile_path: Path) -> tuple[str, ...]:
    """A generalisation case's overrides with ``{c}`` expanded and ``$plant.payload_kg`` resolved; the result is
    validated by loading the profile with it (raises :class:`ProfileError`)."""
    plain = [o for o in case.overrides if "{c}" not in o and "=$" not in o]
    prof = load_profile(profile_path, plain)
    out = list(plain)
    for o in case.overrides:
        if "{c}" not in o and "=$" in o:
            key, _, value = o.partition("=")
            out.append(f"{key}={_override_text(value, prof)}")
    for o in case.overrides:
        if "{c}" not in o:
            continue
        key, _, value = o.partition("=")
        field = key.rsplit(".", 1)[-1]
        for c in controllers:
            if field in controller_class(c).Params.model_fields:
                out.append(f"{key.replace('{c}', c)}={_override_text(value, prof)}")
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
                out.append(f"controller.params.{c}.{key}={set_text(_resolve(own[key], prof))}")
            elif key in defaults:
                out.append(f"controller.params.{c}.{key}={set_text(defaults[key])}")
    for c in reading.set_for:
        if c not in study.spec.controllers:
            raise ProfileError(f"readings.{reading.name}.set_for.{c}: not a controller of the study")
    return out
