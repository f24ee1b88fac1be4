"""A campaign file's schema (pydantic, strict): sweeps, samplers, distributions, factors."""

from __future__ import annotations

import math
from typing import Any, Literal, Optional

import numpy as np
from pydantic import Field, field_validator, model_validator

from rig.core.metrics import TRACKING_METRICS
from rig.profile.specfile import SpecModel
from rig.record.schema import FINISHED

PARQUET = "campaign.parquet"
ROWS_LOG = "rows.jsonl"
PLAN_JSON = "campaign.json"
RUNS_DIR = "runs"
KEEP = ("metrics", "signals", "all")
#: outcomes that count as done when resuming (ERROR too, unless --retry-errors)
DONE = FINISHED
#: the record's metrics as campaign.parquet's columns (TRACKING_METRICS has the ``true_`` ones already)
METRIC_COLUMNS = (*TRACKING_METRICS, "du_rms_v", "convergence_window_s")


class RangeAxis(SpecModel):
    """``{start, stop, num}`` (evenly spaced, both ends included; ``log: true`` spaces them geometrically) or
    ``{start, stop, step}`` (start, start + step, … up to stop inclusive); or ``{values: [...]}``."""

    values: Optional[list[Any]] = Field(None, min_length=1)
    start: Optional[float] = None
    stop: Optional[float] = None
    num: Optional[int] = Field(None, ge=1, le=100000)
    step: Optional[float] = None
    log: bool = False
    integer: bool = Field(False, description="round each value to an integer")
    scales: Optional[list[str]] = Field(None, min_length=1, description="profile paths this factor multiplies")

    @model_validator(mode="before")
    @classmethod
    def _list_is_values(cls, data: Any) -> Any:
        return {"values": data} if isinstance(data, list) else data

    @model_validator(mode="after")
    def _one_form(self) -> RangeAxis:
        ranged = self.start is not None or self.stop is not None
        if self.values is not None and (ranged or self.num is not None or self.step is not None):
            raise ValueError("give either values or start/stop with num or step, not both")
        if self.values is None:
            if self.start is None or self.stop is None:
                raise ValueError("give values, or start and stop with num or step")
            if (self.num is None) == (self.step is None):
                raise ValueError("give exactly one of num and step")
            if self.step is not None:
                if self.log:
                    raise ValueError("log spacing takes num, not step")
                if self.step == 0 or (self.stop - self.start) / self.step < 0:
                    raise ValueError(f"step {self.step:g} does not lead from {self.start:g} to {self.stop:g}")
                if abs(self.stop - self.start) / abs(self.step) > 100000:
                    raise ValueError("more than 100000 values")
            if self.log and (self.start <= 0 or self.stop <= 0):
                raise ValueError("log spacing needs start and stop > 0")
        return self

    def expand(self) -> list[Any]:
        if self.values is not None:
            vals: list[Any] = list(self.values)
        elif self.num is not None:
            assert self.start is not None and self.stop is not None
            arr = (
                np.geomspace(self.start, self.stop, self.num)
                if self.log
                else np.linspace(self.start, self.stop, self.num)
            )
            vals = [float(v) for v in arr]
        else:
            assert self.start is not None and self.stop is not None and self.step is not None
            n = int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1
            vals = [float(self.start + i * self.step) for i in range(n)]
        return [int(round(v)) for v in vals] if self.integer else vals


Axis = RangeAxis  # a list is its values


class NormalDist(SpecModel):
    mean: float
    sd: float = Field(gt=0.0)
    min: Optional[float] = None
    max: Optional[float] = None
    bounds: Literal["truncate", "clip"] = Field(
        "truncate",
        description="truncate: the normal restricted to [min, max] (inverse CDF, nothing piles up on a bound); "
        "clip: values beyond a bound are set to it",
    )

    @model_validator(mode="after")
    def _ordered(self) -> NormalDist:
        if self.min is not None and self.max is not None and self.min >= self.max:
            raise ValueError(f"min ({self.min:g}) must be < max ({self.max:g})")
        return self


class Variable(SpecModel):
    """One sampled variable: exactly one distribution."""

    uniform: Optional[tuple[float, float]] = None
    loguniform: Optional[tuple[float, float]] = None
    normal: Optional[NormalDist] = None
    choice: Optional[list[Any]] = Field(None, min_length=1)
    weights: Optional[list[float]] = Field(None, min_length=1, description="choice probabilities (normalised)")
    integer: bool = Field(False, description="round each value to an integer")
    scales: Optional[list[str]] = Field(None, min_length=1, description="profile paths this factor multiplies")

    @model_validator(mode="after")
    def _one(self) -> Variable:
        given = [k for k in ("uniform", "loguniform", "normal", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one distribution: uniform: [lo, hi], loguniform: [lo, hi], "
                "normal: {mean, sd, min, max} or choice: [...]" + (f" (got {', '.join(given)})" if given else "")
            )
        for k in ("uniform", "loguniform"):
            lohi = getattr(self, k)
            if lohi is not None and not lohi[0] < lohi[1]:
                raise ValueError(f"{k}: expected [lo, hi] with lo < hi, got {list(lohi)}")
        if self.loguniform is not None and self.loguniform[0] <= 0:
            raise ValueError("loguniform: lo must be > 0")
        if self.weights is not None:
            if self.choice is None or len(self.weights) != len(self.choice):
                raise ValueError("weights: one weight per choice")
            if any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
                raise ValueError("weights: must be >= 0 with a positive sum")
        return self

    def from_unit(self, u: np.ndarray) -> list[Any]:
        """Map points of the unit interval to this distribution (inverse CDF)."""
        u = np.clip(u, 0.0, np.nextafter(1.0, 0.0))
        if self.uniform is not None:
            lo, hi = self.uniform
            out = lo + u * (hi - lo)
        elif self.loguniform is not None:
            lo, hi = self.loguniform
            out = np.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
        elif self.normal is not None:
            from scipy import stats

            nd = self.normal
            lo = -np.inf if nd.min is None else (nd.min - nd.mean) / nd.sd
            hi = np.inf if nd.max is None else (nd.max - nd.mean) / nd.sd
            if nd.bounds == "truncate":
                out = stats.truncnorm.ppf(u, lo, hi, loc=nd.mean, scale=nd.sd)
            else:
                out = np.clip(stats.norm.ppf(u, loc=nd.mean, scale=nd.sd), nd.min, nd.max)
        else:
            assert self.choice is not None
            w = np.asarray(self.weights if self.weights is not None else [1.0] * len(self.choice), dtype=float)
            cdf = np.cumsum(w) / np.sum(w)
            idx = np.minimum(np.searchsorted(cdf, u, side="right"), len(self.choice) - 1)
            return [self.choice[int(i)] for i in idx]
        return [int(round(float(v))) for v in out] if self.integer else [float(v) for v in out]


class SamplerSpec(SpecModel):
    n: int = Field(ge=1, le=1_000_000, description="number of points")
    seed: int = Field(0, ge=0, description="seed of the sampler (not of the runs)")
    scramble: bool = Field(True, description="sobol: Owen scrambling")
    params: dict[str, Variable] = Field(min_length=1)


class SweepSpec(SpecModel):
    grid: Optional[dict[str, Axis]] = Field(None, min_length=1)
    zip: Optional[dict[str, Axis]] = Field(None, min_length=1)
    random: Optional[SamplerSpec] = None
    lhs: Optional[SamplerSpec] = None
    sobol: Optional[SamplerSpec] = None

    @model_validator(mode="after")
    def _one_sampler(self) -> SweepSpec:
        samplers = [k for k in ("random", "lhs", "sobol") if getattr(self, k) is not None]
        if len(samplers) > 1:
            raise ValueError(f"give at most one of random, lhs and sobol (got {', '.join(samplers)})")
        return self


class CampaignSpec(SpecModel):
    schema_version: Literal[1]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    profiles: list[str] = Field(min_length=1)
    controllers: Optional[list[str]] = Field(None, min_length=1, description="default: each profile's controller")
    seeds: Optional[list[int]] = Field(None, min_length=1, description="default: each profile's seed")
    overrides: list[str] = Field(default_factory=list, description="--set overrides applied to every run")
    keep: Literal["metrics", "signals", "all"] = "metrics"
    sweep: Optional[SweepSpec] = None

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: Optional[list[int]]) -> Optional[list[int]]:
        if v is not None:
            for s in v:
                if s < 0:
                    raise ValueError(f"seeds must be >= 0, got {s}")
            if len(set(v)) != len(v):
                raise ValueError("seeds repeat")
        return v
