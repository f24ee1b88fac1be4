"""A tune file: its schema (the space, the objective, the sampler, validation), loading, and each trial's runs."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
from pydantic import ConfigDict, Field, model_validator

from rig.batch.campaign.sweep import load_base, make_task, resolve_point
from rig.controllers import controller_class
from rig.core.errors import ProfileError
from rig.core.formats import set_text
from rig.core.metrics import METRIC_NAMES
from rig.profile.load import Profile
from rig.profile.specfile import SpecModel, check_controllers, file_in_spec, load_spec
from rig.record.schema import ran_to_end

BEST_FILE = "best.yaml"
STUDY_DB = "study.db"
#: every run of every trial, one row a line (a campaign's rows)
RUNS_LOG = "runs.jsonl"
AGGREGATES = ("mean_log", "mean", "median", "max", "p95")


class ParamSpec(SpecModel):
    """``{low, high}`` (``log: true`` for a log scale, ``step`` for a grid, ``int: true`` for integers) or
    ``{choice: [...]}``."""

    low: Optional[float] = None
    high: Optional[float] = None
    log: bool = False
    step: Optional[float] = Field(None, gt=0)
    int_: bool = Field(False, alias="int")
    choice: Optional[list[Any]] = Field(None, min_length=1)

    model_config = ConfigDict(populate_by_name=True)  # `int` and `validate` in the file

    @model_validator(mode="after")
    def _form(self) -> ParamSpec:
        if self.choice is not None:
            if self.low is not None or self.high is not None:
                raise ValueError("give either choice or low/high, not both")
            return self
        if self.low is None or self.high is None:
            raise ValueError("give low and high (or choice)")
        if not self.low < self.high:
            raise ValueError(f"low ({self.low:g}) must be < high ({self.high:g})")
        if self.log and self.low <= 0:
            raise ValueError("log: low must be > 0")
        if self.log and self.step is not None:
            raise ValueError("log and step do not go together")
        return self

    def distribution(self):
        import optuna.distributions as d

        if self.choice is not None:
            return d.CategoricalDistribution(self.choice)
        assert self.low is not None and self.high is not None
        if self.int_:
            return d.IntDistribution(int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return d.FloatDistribution(self.low, self.high, log=self.log, step=self.step)


class Objective(SpecModel):
    metric: str = "s1rms_mm"
    aggregate: Literal["mean_log", "mean", "median", "max", "p95"] = Field(
        "mean_log", description="over profiles × seeds; mean_log weighs every case by its relative change"
    )
    error_penalty: float = Field(
        1000.0, gt=0.0, description="the metric's value for a run that ends ERROR or ABORTED or has no metric"
    )

    @model_validator(mode="after")
    def _known(self) -> Objective:
        if self.metric not in METRIC_NAMES:
            raise ValueError(f"metric: unknown metric {self.metric!r}; valid metrics: {', '.join(METRIC_NAMES)}")
        return self


class SamplerSpec(SpecModel):
    name: Literal["tpe", "random"] = "tpe"
    seed: int = Field(0, ge=0)
    n_startup_trials: int = Field(10, ge=0, description="tpe: random trials before the model takes over")


class ValidateSpec(SpecModel):
    seeds: list[int] = Field(min_length=1)


class TuneSpec(SpecModel):
    schema_version: Literal[1]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    profiles: list[str] = Field(min_length=1)
    controllers: list[str] = Field(min_length=1)
    seeds: list[int] = Field(default_factory=lambda: [1], min_length=1)
    overrides: list[str] = Field(default_factory=list)
    space: dict[str, ParamSpec] = Field(min_length=1)
    objective: Objective = Field(default_factory=Objective)
    trials: int = Field(100, ge=1, le=100000, description="trials per controller")
    batch: Optional[int] = Field(None, ge=1, le=1000, description="trials in flight; default 2 per worker")
    sampler: SamplerSpec = Field(default_factory=SamplerSpec)
    validate_: Optional[ValidateSpec] = Field(None, alias="validate")

    model_config = ConfigDict(populate_by_name=True)  # `int` and `validate` in the file


_SPACE_PATH = re.compile(r"^controller\.params\.([A-Za-z0-9_\-{}]+)\.([A-Za-z0-9_]+)$")


@dataclass
class Tune:
    spec: TuneSpec
    source: Path
    overrides: tuple[str, ...]
    bases: list[tuple[dict[str, Any], Profile, str]]  # (data, profile, sha256) per profile
    spaces: dict[str, dict[str, ParamSpec]]  # controller -> path -> spec
    notes: list[str] = field(default_factory=list)


def load_tune(path: str | Path, overrides: tuple[str, ...] = ()) -> Tune:
    """Load and validate a tune file: the space, the profiles with the overrides, and one trial's runs of each
    controller (its base gains) and each space bound; raises :class:`ProfileError` with one line."""
    path = Path(path)
    spec, _ = load_spec(path, TuneSpec)
    classes = check_controllers(path, "controllers", spec.controllers)
    spaces = _spaces(path, spec, {c: cls.name for c, cls in zip(spec.controllers, classes, strict=True)})
    all_overrides = tuple(spec.overrides) + tuple(overrides)
    bases = [load_base(file_in_spec(path, f"profiles.{i}", rel), all_overrides) for i, rel in enumerate(spec.profiles)]
    _check_bounds(path, spaces, bases, all_overrides)
    return Tune(spec, path, all_overrides, bases, spaces, [])


def _spaces(path: Path, spec: TuneSpec, class_names: dict[str, str]) -> dict[str, dict[str, ParamSpec]]:
    """Per tuned controller, its space: path -> parameter, under the controller class's own name (a plugin's
    module path has dots); ``{controller}`` stands for each. Raises :class:`ProfileError` for a path that is not
    a controller gain or names no tuned controller."""
    spaces: dict[str, dict[str, ParamSpec]] = {c: {} for c in spec.controllers}
    for key, ps in spec.space.items():
        m = _SPACE_PATH.match(key)
        if not m:
            raise ProfileError(
                f"{path}: space.{key}: only controller gains are tuned (controller.params.NAME.FIELD, NAME may be "
                "{controller}); plant and profile fields stay as the profiles say"
            )
        who = m.group(1)
        targets = [c for c in spec.controllers if who in ("{controller}", c, class_names[c])]
        if not targets:
            raise ProfileError(f"{path}: space.{key}: {who} is not one of the controllers tuned ({spec.controllers})")
        for c in targets:
            spaces[c][f"controller.params.{class_names[c]}.{m.group(2)}"] = ps
    return spaces


def _check_bounds(
    path: Path,
    spaces: dict[str, dict[str, ParamSpec]],
    bases: list[tuple[dict[str, Any], Profile, str]],
    overrides: tuple[str, ...],
) -> None:
    """Every bound (or choice) of every parameter gives a valid profile: a trial is never invalid input."""
    for sp in spaces.values():
        for key, ps in sp.items():
            for v in ps.choice if ps.choice is not None else [ps.low, ps.high]:
                v = int(v) if ps.int_ and v is not None else v
                for data, prof, sha in bases:
                    try:
                        resolve_point(data, prof.source, sha, overrides, {key: v})
                    except ProfileError as e:
                        raise ProfileError(f"{path}: space.{key}: the value {v!r} is invalid: {e}") from None


def base_params(tune: Tune, controller: str) -> dict[str, Any]:
    """The base gains (the first profile's values with the overrides), by space path; outside the space's range
    they are left out (the first trial then samples them)."""
    out = {}
    prof = tune.bases[0][1]
    params = prof.params_for(controller, controller_class(controller))
    for key, ps in tune.spaces[controller].items():
        v = getattr(params, key.rsplit(".", 1)[1])
        if ps.choice is not None:
            if v in ps.choice:
                out[key] = v
        elif ps.low is not None and ps.high is not None and ps.low <= v <= ps.high:
            out[key] = int(v) if ps.int_ else float(v)
    return out


def aggregate(values: list[float], how: str) -> float:
    a = np.asarray(values, dtype=float)
    if how == "mean_log":
        return float(np.mean(np.log(np.maximum(a, 1e-12))))
    if how == "mean":
        return float(np.mean(a))
    if how == "median":
        return float(np.median(a))
    if how == "max":
        return float(np.max(a))
    return float(np.percentile(a, 95))


def run_value(row: dict[str, Any], objective: Objective) -> float:
    """The metric of one run for the objective; ERROR, ABORTED, an interlock trip or a missing metric is the
    penalty."""
    v = row.get(objective.metric)
    if not ran_to_end(row.get("outcome", ""), row.get("ended_by")):
        return objective.error_penalty
    if not isinstance(v, (int, float)) or not math.isfinite(v):
        return objective.error_penalty
    return float(v)


def trial_tasks(tune: Tune, controller: str, params: dict[str, Any], seeds: list[int]) -> list[dict[str, Any]]:
    tasks = []
    for data, prof, sha in tune.bases:
        p, pdata, ovr = resolve_point(data, prof.source, sha, tune.overrides, params)
        for s in seeds:
            tasks.append(make_task(p, pdata, ovr, controller, s, columns=params))
    return tasks


def best_overrides(tune: Tune, controller: str, params: dict[str, Any]) -> list[str]:
    """The tuned controller's fixed overrides from the tune file, then its best gains."""
    names = {controller, controller_class(controller).name}
    prefix = tuple(f"controller.params.{n}." for n in names)
    fixed = [o for o in tune.overrides if o.startswith(prefix) and o.split("=", 1)[0] not in params]
    return fixed + [f"{k}={set_text(v)}" for k, v in params.items()]
