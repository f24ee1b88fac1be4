"""A tune file: its schema (the space, the objective, the sampler, validation), loading, and each trial's runs."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from rig.batch.campaign.sweep import _resolve_path, load_base, make_task, resolve_point
from rig.controllers import controller_class
from rig.core.errors import InputError, ProfileError
from rig.core.metrics import METRIC_NAMES
from rig.core.yamlio import load_yaml_file
from rig.profile.load import Profile
from rig.profile.messages import validation_message
from rig.record import files as records

BEST_FILE = "best.yaml"
STUDY_DB = "study.db"
AGGREGATES = ("mean_log", "mean", "median", "max", "p95")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ParamSpec(_Strict):
    """``{low, high}`` (``log: true`` for a log scale, ``step`` for a grid, ``int: true`` for integers) or
    ``{choice: [...]}``."""

    low: Optional[float] = None
    high: Optional[float] = None
    log: bool = False
    step: Optional[float] = Field(None, gt=0)
    int_: bool = Field(False, alias="int")
    choice: Optional[list[Any]] = Field(None, min_length=1)

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, populate_by_name=True)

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


class Objective(_Strict):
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


class SamplerSpec(_Strict):
    name: Literal["tpe", "random"] = "tpe"
    seed: int = Field(0, ge=0)
    n_startup_trials: int = Field(10, ge=0, description="tpe: random trials before the model takes over")


class ValidateSpec(_Strict):
    seeds: list[int] = Field(min_length=1)


class TuneSpec(_Strict):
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

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, populate_by_name=True)


_SPACE_PATH = re.compile(r"^controller\.params\.([A-Za-z0-9_\-{}]+)\.([A-Za-z0-9_]+)$")


@dataclass
class Tune:
    spec: TuneSpec
    source: Path
    overrides: tuple[str, ...]
    bases: list[tuple[dict[str, Any], Profile, str]]  # (data, profile, sha256) per profile
    spaces: dict[str, dict[str, ParamSpec]]  # controller -> path -> spec
    notes: list[str] = field(default_factory=list)


def load_tune(path: str | Path, overrides: tuple[str, ...] = ()) -> Tune:  # noqa: C901 - issue 17: to split
    """Load and validate a tune file: the space, the profiles with the overrides, and one trial's runs of each
    controller (its base gains) and each space bound; raises :class:`ProfileError` with one line."""
    path = Path(path)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = TuneSpec(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, str(path), model=TuneSpec)) from None
    except TypeError as e:
        raise ProfileError(f"{path}: (top level): field names must be strings ({e})") from None
    ctl_names = {}
    for i, c in enumerate(spec.controllers):
        try:
            ctl_names[c] = controller_class(c).name
        except InputError as e:
            raise ProfileError(f"{path}: controllers.{i}: {e}") from None
    spaces: dict[str, dict[str, ParamSpec]] = {c: {} for c in spec.controllers}
    for key, ps in spec.space.items():
        m = _SPACE_PATH.match(key)
        if not m:
            raise ProfileError(
                f"{path}: space.{key}: only controller gains are tuned (controller.params.NAME.FIELD, NAME may be "
                "{controller}); plant and profile fields stay as the profiles say"
            )
        who = m.group(1)
        targets = (
            spec.controllers if who == "{controller}" else [c for c in spec.controllers if who in (c, ctl_names[c])]
        )
        if not targets:
            raise ProfileError(f"{path}: space.{key}: {who} is not one of the controllers tuned ({spec.controllers})")
        for c in targets:  # gains live under the controller class's own name (a plugin's module path has dots)
            spaces[c][f"controller.params.{ctl_names[c]}.{m.group(2)}"] = ps
    all_overrides = tuple(spec.overrides) + tuple(overrides)
    bases = []
    for i, rel in enumerate(spec.profiles):
        p = _resolve_path(path, rel)
        if not p.is_file():
            raise ProfileError(f"{path}: profiles.{i}: no such profile file {rel!r} (looked for {p})")
        bases.append(load_base(p, all_overrides))
    notes = []
    # every bound of every parameter must give a valid profile: a trial is never invalid input
    for sp in spaces.values():
        for key, ps in sp.items():
            values = ps.choice if ps.choice is not None else [ps.low, ps.high]
            for v in values:
                v = int(v) if ps.int_ and v is not None else v
                for data, prof, sha in bases:
                    try:
                        resolve_point(data, prof.source, sha, all_overrides, {key: v})
                    except ProfileError as e:
                        raise ProfileError(f"{path}: space.{key}: the value {v!r} is invalid: {e}") from None
    return Tune(spec, path, all_overrides, bases, spaces, notes)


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
    """The metric of one run for the objective; ERROR, ABORTED or a missing metric is the penalty."""
    v = row.get(objective.metric)
    if row.get("outcome") not in ("PASS", "FAIL") or not isinstance(v, (int, float)) or not math.isfinite(v):
        return objective.error_penalty
    return float(v)


def trial_tasks(tune: Tune, controller: str, params: dict[str, Any], seeds: list[int]) -> list[dict[str, Any]]:
    tasks = []
    for data, prof, sha in tune.bases:
        p, pdata, ovr = resolve_point(data, prof.source, sha, tune.overrides, params)
        for s in seeds:
            tasks.append(make_task(p, pdata, ovr, controller, s, columns=params))
    return tasks


def _fmt_yaml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        text = repr(v)
        if "e" in text and "." not in text.split("e")[0]:
            m, e = text.split("e")
            text = f"{m}.0e{e}"  # YAML 1.1 reads 1e-05 as text; 1.0e-05 is a float
        return text
    return str(v)


def best_overrides(tune: Tune, controller: str, params: dict[str, Any]) -> list[str]:
    """The tuned controller's fixed overrides from the tune file, then its best gains."""
    names = {controller, controller_class(controller).name}
    prefix = tuple(f"controller.params.{n}." for n in names)
    fixed = [o for o in tune.overrides if o.startswith(prefix) and o.split("=", 1)[0] not in params]
    return fixed + [f"{k}={_fmt_yaml_value(v)}" for k, v in params.items()]


def safe_name(name: str) -> str:
    """A controller name (a plugin's may be package.module:Class) as part of a file name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def default_out_dir(name: str) -> Path:
    return Path("logs") / f"{records.utc_stamp()}_tune_{name}"
