"""Campaigns: every point of a sweep × controller × seed, run on Dask, collected as one table (``campaign.parquet``).

A campaign file::

    schema_version: 1
    name: smoke
    profiles: [../paper/sine_025hz.yaml]     # paths relative to the campaign file (or absolute)
    controllers: [arc, arnnc]                # default: each profile's own controller
    seeds: [1, 2]                            # default: each profile's own seed
    overrides: [duration_s=4]                # --set overrides for every run, as a suite's
    keep: metrics                            # metrics (default) | signals | all
    sweep:
      grid:   {plant.params.fc_ext_n: [30, 50], controller.params.arc.k2: {start: 100, stop: 1000, num: 4, log: true}}
      zip:    {plant.payload_kg: [0, 3], safety.x_limit_m: [0.101, 0.11]}      # move together
      random: {n: 200, seed: 0, params: {plant.params.ps_pa: {uniform: [5e5, 7e5]}}}   # or lhs / sobol

The points are the product of the blocks (the grid's axes, the zip's rows, the sampler's n points). A variable is
a profile path in the ``--set`` syntax, or a named factor with ``scales: [PATH, ...]`` that multiplies each path's
value in the resolved profile (friction ±50 %: one factor on the four friction levels).

Everything is resolved and validated before a run starts (:func:`load_campaign`): an invalid point stops the
campaign with its values named. The run key is a hash of the resolved profile (its validated, canonical JSON, the
resolved plant and controller parameters), the controller and the seed; :func:`run_campaign` skips keys already in
the output directory (``--resume``). Runs go to Dask (:func:`open_client`: an embedded ``LocalCluster`` on
127.0.0.1, or an existing scheduler); :func:`run_point` runs one point on a worker, never raises and returns one
flat row.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import logging
import math
import os
import shutil
import socket
import sys
import tempfile
import time
import uuid
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from tqdm import tqdm

from rig import records
from rig.campaign_report import write_figures, write_summary
from rig.controllers import controller_class
from rig.errors import Aborted, InputError, ProfileError, RigError
from rig.metrics import TRACKING_METRICS
from rig.profile import Profile, apply_overrides, profile_from_data, set_path, validation_message
from rig.signals import interruptible
from rig.supervisor import RunRequest, plan_run, run
from rig.yamlio import load_yaml_file

PARQUET = "campaign.parquet"
JOURNAL = "rows.jsonl"
PLAN_JSON = "campaign.json"
RUNS_DIR = "runs"
KEEP = ("metrics", "signals", "all")
#: outcomes that count as done when resuming (ERROR too, unless --retry-errors)
DONE = ("PASS", "FAIL")
METRIC_COLUMNS = (
    *TRACKING_METRICS,
    *(f"true_{m}" for m in TRACKING_METRICS),
    "du_rms_v",
    "convergence_window_s",
)
_PATH = r"^[A-Za-z0-9_\-]+(\.[A-Za-z0-9_\-]+)*$"
_FACTOR = r"^[A-Za-z_][A-Za-z0-9_]*$"


# ---------------------------------------------------------------------------------------------------------------
# schema


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RangeAxis(_Strict):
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


class NormalDist(_Strict):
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


class Variable(_Strict):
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


class SamplerSpec(_Strict):
    n: int = Field(ge=1, le=1_000_000, description="number of points")
    seed: int = Field(0, ge=0, description="seed of the sampler (not of the runs)")
    scramble: bool = Field(True, description="sobol: Owen scrambling")
    params: dict[str, Variable] = Field(min_length=1)


class SweepSpec(_Strict):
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


class CampaignSpec(_Strict):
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


# ---------------------------------------------------------------------------------------------------------------
# expansion


@dataclass(frozen=True)
class Var:
    """One swept quantity: a profile path, or a factor (``scales``) on the paths' resolved values."""

    name: str
    where: str  # its place in the file, for messages: sweep.grid.plant.params.fc_ext_n
    scales: tuple[str, ...] = ()


def _check_name(name: str, where: str, factor: bool) -> None:
    import re

    if factor:
        if not re.match(_FACTOR, name):
            raise ValueError(f"{where}: a factor (with scales) needs a plain name such as friction_factor")
    elif not re.match(_PATH, name):
        raise ValueError(f"{where}: expected a profile path such as plant.params.fc_ext_n")


def expand_sweep(sweep: Optional[SweepSpec]) -> tuple[list[Var], list[dict[str, Any]]]:
    """The swept variables and the points (one dict per point: variable name -> value), in plan order."""
    if sweep is None:
        return [], [{}]
    blocks: list[list[dict[str, Any]]] = []
    variables: list[Var] = []
    for kind in ("grid", "zip"):
        axes = getattr(sweep, kind)
        if not axes:
            continue
        names, columns = [], []
        for name, ax in axes.items():
            where = f"sweep.{kind}.{name}"
            scales = tuple(ax.scales or ())
            _check_name(name, where, bool(scales))
            vals = ax.expand()
            if not vals:
                raise ValueError(f"{where}: no values")
            variables.append(Var(name, where, scales))
            names.append(name)
            columns.append(vals)
        if kind == "grid":
            blocks.append([dict(zip(names, combo, strict=True)) for combo in itertools.product(*columns)])
        else:
            lengths = {len(c) for c in columns}
            if len(lengths) > 1:
                detail = ", ".join(f"{n}: {len(c)}" for n, c in zip(names, columns, strict=True))
                raise ValueError(f"sweep.zip: every list must have the same length ({detail})")
            blocks.append([dict(zip(names, row, strict=True)) for row in zip(*columns, strict=True)])
    for kind in ("random", "lhs", "sobol"):
        spec: Optional[SamplerSpec] = getattr(sweep, kind)
        if spec is None:
            continue
        names = list(spec.params)
        d = len(names)
        if kind == "random":
            u = np.random.default_rng(spec.seed).random((spec.n, d))
        else:
            from scipy.stats import qmc

            if kind == "lhs":
                u = qmc.LatinHypercube(d=d, rng=np.random.default_rng(spec.seed)).random(spec.n)
            else:
                sampler = qmc.Sobol(d=d, scramble=spec.scramble, rng=np.random.default_rng(spec.seed))
                with warnings.catch_warnings():  # balance needs 2^m points; said in the docs, not per run
                    warnings.simplefilter("ignore", UserWarning)
                    u = sampler.random(spec.n)
        cols = {}
        for j, name in enumerate(names):
            var = spec.params[name]
            where = f"sweep.{kind}.params.{name}"
            _check_name(name, where, bool(var.scales))
            variables.append(Var(name, where, tuple(var.scales or ())))
            cols[name] = var.from_unit(u[:, j])
        blocks.append([{n: cols[n][i] for n in names} for i in range(spec.n)])
    seen: set[str] = set()
    for v in variables:
        if v.name in seen:
            raise ValueError(f"{v.where}: {v.name} is swept twice")
        seen.add(v.name)
    for v in variables:
        for p in v.scales:
            if p in seen:
                raise ValueError(f"{v.where}: scales {p}, which is also swept on its own")
            seen.add(p)
    points = [dict(itertools.chain.from_iterable(b.items() for b in combo)) for combo in itertools.product(*blocks)]
    return variables, points


def base_value(profile: Profile, path: str) -> Any:
    """The value at ``path`` in a resolved profile: the plant's and controllers' parameters as resolved (preset and
    defaults included), anything else as validated. Raises KeyError when the path leads nowhere."""
    parts = path.split(".")
    if parts[:2] == ["plant", "params"] and len(parts) == 3:
        return getattr(profile.plant, parts[2])
    if parts[:2] == ["controller", "params"] and len(parts) == 4:
        return getattr(profile.params_for(parts[2]), parts[3])
    node: Any = profile.spec.model_dump(mode="python")
    for p in parts:
        if isinstance(node, list) and p.isdigit() and int(p) < len(node):
            node = node[int(p)]
        elif isinstance(node, dict) and p in node:
            node = node[p]
        else:
            raise KeyError(path)
    return node


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v


def fmt_value(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)


def run_key(profile: Profile, controller: str, seed: int) -> str:
    """The run's identity: sha256 of the canonical JSON of the validated profile, the resolved plant and controller
    parameters, the controller's name and the seed (16 hex digits)."""
    ctl_cls = controller_class(controller)
    canon = {
        "profile": profile.spec.model_dump(mode="json"),
        "plant": profile.plant.model_dump(mode="json"),
        "controller": controller,
        "params": profile.params_for(controller, ctl_cls).model_dump(mode="json"),
        "seed": int(seed),
    }
    text = json.dumps(canon, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class Campaign:
    """A validated campaign: its spec, the swept columns and one task per run (plan order)."""

    spec: CampaignSpec
    source: Path
    overrides: tuple[str, ...]
    variables: list[Var]
    columns: list[str]  # swept columns, in order: each variable, then the paths its factor scales
    tasks: list[dict[str, Any]]
    n_points: int
    duplicates: int = 0
    notes: list[str] = field(default_factory=list)
    grid_columns: list[str] = field(default_factory=list)  # the grid's axes (lines and heat maps over them)


def resolve_point(
    base_data: dict[str, Any], source: str, sha256: str, overrides: tuple[str, ...], settings: dict[str, Any]
) -> tuple[Profile, dict[str, Any], tuple[str, ...]]:
    """A base profile's data (overrides applied) with a point's settings (path -> value), validated; returns the
    profile, its data and the overrides as ``--set`` text for the record. Raises :class:`ProfileError`."""
    pdata = json.loads(json.dumps(base_data)) if settings else base_data
    for p, value in settings.items():
        set_path(pdata, p.split("."), value)
    point_overrides = tuple(overrides) + tuple(f"{p}={fmt_value(x)}" for p, x in settings.items())
    return profile_from_data(pdata, source, sha256, point_overrides), pdata, point_overrides


def make_task(
    prof: Profile,
    pdata: dict[str, Any],
    overrides: tuple[str, ...],
    controller: str,
    seed: int,
    keep: str = "metrics",
    point: int = 0,
    columns: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:
    """One run for :func:`run_point`: plain data a worker can validate again (its key is :func:`run_key`)."""
    return {
        "key": run_key(prof, controller, seed),
        "index": 0,
        "point": point,
        "profile": prof.name,
        "controller": controller,
        "seed": int(seed),
        "columns": dict(columns or {}),
        "data": pdata,
        "source": prof.source,
        "sha256": prof.sha256,
        "overrides": list(overrides),
        "keep": keep,
    }


def load_base(path: Path, overrides: tuple[str, ...]) -> tuple[dict[str, Any], Profile, str]:
    """A profile file's data with ``overrides`` applied, the validated profile and the file's sha256."""
    raw = load_yaml_file(path)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    data = apply_overrides(raw, list(overrides)) if overrides else raw
    return data, profile_from_data(data, str(path), sha, overrides), sha


def _resolve_path(path: Path, rel: str) -> Path:
    return Path(rel) if Path(rel).is_absolute() else path.parent / rel


def load_campaign(
    path: str | Path,
    overrides: tuple[str, ...] = (),
    keep: Optional[str] = None,
    max_invalid_listed: int = 3,
) -> Campaign:
    """Load a campaign file, expand its sweep and validate every run; raises :class:`ProfileError` (one line) for a
    bad file or an invalid point, naming the point's values. ``overrides`` (the command line's) come after the
    file's own."""
    path = Path(path)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = CampaignSpec(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, str(path), model=CampaignSpec)) from None
    except TypeError as e:
        raise ProfileError(f"{path}: (top level): field names must be strings ({e})") from None
    try:
        variables, points = expand_sweep(spec.sweep)
    except ValueError as e:
        raise ProfileError(f"{path}: {e}") from None
    for i, c in enumerate(spec.controllers or ()):
        try:
            controller_class(c)
        except InputError as e:
            raise ProfileError(f"{path}: controllers.{i}: {e}") from None
    all_overrides = tuple(spec.overrides) + tuple(overrides)
    keep = keep or spec.keep
    columns: list[str] = []
    for v in variables:
        columns.append(v.name)
        columns += [p for p in v.scales if p not in columns]
    tasks: list[dict[str, Any]] = []
    keys: set[str] = set()
    invalid: list[str] = []
    n_invalid = 0
    duplicates = 0
    names: dict[str, str] = {}
    checked_plans: set[tuple[str, str]] = set()
    for pi, rel in enumerate(spec.profiles):
        ppath = _resolve_path(path, rel)
        if not ppath.is_file():
            raise ProfileError(f"{path}: profiles.{pi}: no such profile file {rel!r} (looked for {ppath})")
        base_data, base, sha = load_base(ppath, all_overrides)
        if base.name in names and names[base.name] != str(ppath):
            raise ProfileError(f"{path}: profiles.{pi}: two profiles share the name {base.name!r}")
        names[base.name] = str(ppath)
        for point_i, point in enumerate(points):
            settings: dict[str, Any] = {}
            cols: dict[str, Any] = {}
            try:
                for v in variables:
                    value = _plain(point[v.name])
                    cols[v.name] = value
                    if not v.scales:
                        settings[v.name] = value
                        continue
                    for p in v.scales:
                        try:
                            b = base_value(base, p)
                        except (KeyError, AttributeError):
                            raise ProfileError(f"{v.where}.scales: {p} is not a field of profile {base.name}") from None
                        if isinstance(b, bool) or not isinstance(b, (int, float)):
                            raise ProfileError(
                                f"{v.where}.scales: {p} is {b!r} in profile {base.name}; a factor scales numbers"
                            )
                        settings[p] = cols[p] = float(b) * float(value)
                prof, pdata, point_overrides = resolve_point(base_data, str(ppath), sha, all_overrides, settings)
                ctls = list(spec.controllers or [prof.spec.controller.name])
                seeds = list(spec.seeds or [prof.spec.seed])
                for c in ctls:
                    plan_key = (json.dumps(pdata, sort_keys=True, default=str), c)
                    if plan_key not in checked_plans:  # what only a run's plan checks: backend options, warm start
                        plan_run(RunRequest(prof, controller=c, seed=seeds[0], out_dir=Path("/nonexistent/rig-plan")))
                        checked_plans.add(plan_key)
                    for s in seeds:
                        task = make_task(prof, pdata, point_overrides, c, s, keep, point=point_i, columns=cols)
                        if task["key"] in keys:
                            duplicates += 1
                            continue
                        keys.add(task["key"])
                        task["index"] = len(tasks)
                        tasks.append(task)
            except InputError as e:
                n_invalid += 1
                if len(invalid) < max_invalid_listed:
                    values = ", ".join(f"{k}={fmt_value(x)}" for k, x in cols.items() or point.items())
                    invalid.append(f"point {point_i} ({values or 'no swept values'}) of {base.name}: {e}")
    if invalid:
        more = f"; and {n_invalid - len(invalid)} more invalid points" if n_invalid > len(invalid) else ""
        raise ProfileError(
            f"{path}: {n_invalid} of {len(points) * len(spec.profiles)} points invalid, nothing was run: "
            + "; ".join(invalid)
            + more
        )
    notes = []
    if duplicates:
        notes.append(f"{duplicates} runs repeat an earlier one (same resolved profile, controller and seed): run once")
    if spec.sweep and spec.sweep.sobol and (spec.sweep.sobol.n & (spec.sweep.sobol.n - 1)):
        notes.append(f"sobol: n = {spec.sweep.sobol.n} is not a power of 2; the sequence is balanced only at 2^m")
    grid = list(spec.sweep.grid) if spec.sweep and spec.sweep.grid else []
    return Campaign(spec, path, all_overrides, variables, columns, tasks, len(points), duplicates, notes, grid)


# ---------------------------------------------------------------------------------------------------------------
# on the worker

_WORKER_RUNS = 0
_WARM: dict[str, Any] = {}


_DISPATCHERS: tuple[int, list[Any]] = (-1, [])


def _dispatchers() -> list[Any]:
    """The numba dispatchers of the rig's modules and of plugin modules (outside the standard library and
    site-packages), found again only when a module was imported since (the scan takes milliseconds)."""
    global _DISPATCHERS
    if _DISPATCHERS[0] == len(sys.modules):
        return _DISPATCHERS[1]
    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:  # numba missing: nothing compiles
        return []
    import sysconfig

    skip = tuple(p for p in {sysconfig.get_paths().get(k) for k in ("stdlib", "platstdlib", "purelib", "platlib")} if p)
    seen: dict[int, Any] = {}
    for name, mod in list(sys.modules.items()):
        if mod is None:
            continue
        if not name.startswith("rig"):
            f = getattr(mod, "__file__", None)
            if not f or f.startswith(skip) or "site-packages" in f:
                continue
        for v in list(vars(mod).values()):
            if isinstance(v, CPUDispatcher):
                seen[id(v)] = v
    _DISPATCHERS = (len(sys.modules), list(seen.values()))
    return _DISPATCHERS[1]


def jit_counts() -> tuple[int, int]:
    """(kernels loaded from the numba cache, kernels compiled) in this process so far."""
    hits = misses = 0
    for d in _dispatchers():
        hits += sum(d.stats.cache_hits.values())
        misses += sum(d.stats.cache_misses.values())
    return hits, misses


def warm_up(controllers: list[str], backends: list[str]) -> dict[str, Any]:
    """Load (or compile, on a cold cache) the kernels of these controllers and backends in this process, once;
    returns what it took. Runs on every worker as it starts (:class:`WarmUp`), so no run pays for it."""
    from rig.drivers import backend_class

    t0 = time.perf_counter()
    h0, m0 = jit_counts()
    errors = []
    for c in controllers:
        try:
            controller_class(c).warm_up()
        except Exception as e:  # noqa: BLE001 - a run of it will report the same as an ERROR row
            errors.append(f"{c}: {type(e).__name__}: {e}")
    for b in backends:
        try:
            backend_class(b).warm_up()
        except Exception as e:  # noqa: BLE001
            errors.append(f"{b}: {type(e).__name__}: {e}")
    h1, m1 = jit_counts()
    import rig

    _WARM.update(
        {
            "warm_up_s": time.perf_counter() - t0,
            "loaded": h1 - h0,
            "compiled": m1 - m0,
            "errors": errors,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "rig": getattr(rig, "__version__", "?"),
        }
    )
    return dict(_WARM)


def warm_report() -> dict[str, Any]:
    """What :func:`warm_up` did in this worker (empty if it has not run)."""
    return dict(_WARM)


try:
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover - distributed is a dependency
    _WorkerPlugin = object  # type: ignore[assignment,misc]


class WarmUp(_WorkerPlugin):  # type: ignore[misc,valid-type]
    """A Dask worker plugin: :func:`warm_up` on every worker when it starts or joins, before its first run."""

    name = "rig-warm-up"

    def __init__(self, controllers: list[str], backends: list[str]) -> None:
        self.controllers = list(controllers)
        self.backends = list(backends)

    def setup(self, worker: Any) -> None:
        warm_up(self.controllers, self.backends)


class IgnoreInterrupt(_WorkerPlugin):  # type: ignore[misc,valid-type]
    """The embedded cluster's workers ignore SIGINT: Ctrl-C at the terminal reaches the whole process group, and the
    campaign (not each worker) decides what stops; it cancels the queue and closes the cluster itself."""

    name = "rig-ignore-sigint"

    def setup(self, worker: Any) -> None:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def _row_base(task: dict[str, Any]) -> dict[str, Any]:
    row = {k: task[k] for k in ("key", "point", "profile")}
    row.update(task.get("columns", {}))
    row.update({"controller": task["controller"], "seed": task["seed"]})
    return row


def run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Run one point of a campaign (on a Dask worker or in-process) and return its flat row; never raises.

    The row: key, point, profile, the swept values, controller, seed, outcome and reason, every metric of the
    record, ticks, missed ticks, speed factor, wall time (s), the worker, its nth run, and the kernels compiled
    during the run (0 when the numba cache is warm and :func:`warm_up` ran). Anything that raises becomes an ERROR
    row with its reason; ``keep`` metrics runs in a temporary directory removed afterwards.
    """
    global _WORKER_RUNS
    _WORKER_RUNS += 1
    t0 = time.perf_counter()
    row = _row_base(task)
    row.update({"outcome": "ERROR", "reason": "", "worker": _worker_name(), "worker_seq": _WORKER_RUNS})
    tmp: Optional[str] = None
    try:
        _, m0 = jit_counts()
        keep = task.get("keep", "metrics")
        prof = profile_from_data(task["data"], task["source"], task.get("sha256", ""), tuple(task["overrides"]))
        if keep == "metrics":
            tmp = tempfile.mkdtemp(prefix="rig-campaign-")
            out = Path(tmp) / "run"
        else:
            out = Path(task["run_dir"])
        res = run(
            RunRequest(
                prof,
                controller=task["controller"],
                seed=task["seed"],
                out_dir=out,
                rerun="save" if keep == "all" else "off",
                announce=lambda m: None,
            )
        )
        rec = res.record
        row["outcome"], row["reason"] = res.outcome, res.reason
        for k, v in (rec.get("metrics") or {}).items():
            row[k] = v if isinstance(v, (int, float)) or v is None else None
        lp = rec.get("loop") or {}
        row["ticks"] = lp.get("ticks")
        row["missed_ticks"] = lp.get("missed")
        row["speed_factor"] = lp.get("speed_factor")
        row["jit_compiles"] = jit_counts()[1] - m0
        if keep != "metrics":
            row["run_dir"] = str(out)
    except KeyboardInterrupt:
        row["outcome"], row["reason"] = "ABORTED", "interrupted"
    except Exception as e:  # noqa: BLE001 - one point must not stop the campaign
        row["outcome"], row["reason"] = "ERROR", f"{type(e).__name__}: {e}"
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    row["wall_s"] = time.perf_counter() - t0
    row["finished_utc"] = records.utc_now()
    return row


# ---------------------------------------------------------------------------------------------------------------
# the cluster


@dataclass
class ClusterInfo:
    kind: str  # "local" or "scheduler"
    address: str
    dashboard: Optional[str]
    workers: int


@contextlib.contextmanager
def open_client(
    workers: Optional[int] = None,
    scheduler: Optional[str] = None,
    scheduler_file: Optional[Path] = None,
    connect_timeout_s: float = 10.0,
    wait_workers_s: float = 10.0,
) -> Iterator[tuple[Any, ClusterInfo]]:
    """A Dask client: an embedded LocalCluster (processes, one thread each, ``workers`` of them, default one per
    core; scheduler, workers and dashboard on 127.0.0.1) or the scheduler at ``scheduler`` / in
    ``scheduler_file``. Raises :class:`InputError` when the scheduler cannot be reached or has no worker."""
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler or scheduler_file:
        what = f"--scheduler {scheduler}" if scheduler else f"--scheduler-file {scheduler_file}"
        if scheduler_file is not None and not Path(scheduler_file).is_file():
            raise InputError(f"{what}: no such file")
        try:
            client = Client(
                address=scheduler,
                scheduler_file=str(scheduler_file) if scheduler_file else None,
                timeout=f"{connect_timeout_s}s",
                set_as_default=False,
            )
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"{what}: cannot connect to a Dask scheduler: {e}") from None
        try:
            client.wait_for_workers(1, timeout=wait_workers_s)
        except (TimeoutError, OSError):
            client.close()
            raise InputError(f"{what}: the scheduler has no worker after {wait_workers_s:g} s") from None
        info = ClusterInfo("scheduler", str(client.scheduler.address), client.dashboard_link, 0)
    else:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
        )
        client = Client(cluster, set_as_default=False)
        info = ClusterInfo("local", str(cluster.scheduler_address), client.dashboard_link, n)
    try:
        info.workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        yield client, info
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=10)
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close(timeout=10)


def prepare_workers(
    client: Any, controllers: list[str], backends: list[str], local: bool = False
) -> list[dict[str, Any]]:
    """Register :class:`WarmUp` (every worker, now and as it joins; and :class:`IgnoreInterrupt` on the embedded
    cluster's) and return each worker's report."""
    try:
        if local:
            client.register_plugin(IgnoreInterrupt(), name=IgnoreInterrupt.name)
        client.register_plugin(WarmUp(controllers, backends), name=WarmUp.name)
        reports = client.run(warm_report)
    except Exception as e:  # noqa: BLE001 - e.g. a worker without the rig installed
        raise RigError(f"the Dask workers cannot run the rig: {type(e).__name__}: {e}") from None
    return [{"worker": w, **r} for w, r in sorted(reports.items())]


def describe_workers(reports: list[dict[str, Any]]) -> str:
    compiled = sum(r.get("compiled", 0) for r in reports)
    loaded = max((r.get("loaded", 0) for r in reports), default=0)
    slowest = max((r.get("warm_up_s", 0.0) for r in reports), default=0.0)
    errs = [e for r in reports for e in r.get("errors", [])]
    if compiled:
        how = f"{compiled} kernel compilations (cold numba cache; it is warm from now on)"
    else:
        how = f"kernels from the numba cache, none compiled ({loaded} loaded)"
    return f"{len(reports)} workers warmed up in ≤ {slowest:.2f} s: {how}" + (
        f"; warm-up errors: {'; '.join(errs)}" if errs else ""
    )


# ---------------------------------------------------------------------------------------------------------------
# rows on disk


def read_rows(out_dir: Path) -> dict[str, dict[str, Any]]:
    """The rows already in ``out_dir`` by run key: the journal (``rows.jsonl``, one row per finished run), and the
    Parquet table for rows the journal lacks. A torn last journal line (a killed process) is ignored."""
    out: dict[str, dict[str, Any]] = {}
    pq_path = out_dir / PARQUET
    if pq_path.is_file():
        for r in pq.read_table(pq_path).to_pylist():
            out[r["key"]] = r
    jpath = out_dir / JOURNAL
    if jpath.is_file():
        with open(jpath, encoding="utf-8") as f:
            for line in f:
                try:
                    r = json.loads(line)
                except ValueError:
                    continue
                if isinstance(r, dict) and "key" in r:
                    out[r["key"]] = r
    return out


_INT_COLUMNS = ("point", "seed", "ticks", "missed_ticks", "worker_seq", "jit_compiles")
_STR_COLUMNS = ("key", "profile", "controller", "outcome", "reason", "worker", "run_dir", "finished_utc")


def column_order(swept: list[str], rows: list[dict[str, Any]]) -> list[str]:
    head = ["key", "point", "profile", *swept, "controller", "seed", "outcome", "reason", *METRIC_COLUMNS]
    tail = ["ticks", "missed_ticks", "speed_factor", "wall_s", "worker", "worker_seq", "jit_compiles"]
    extra = []
    for r in rows:
        for k in r:
            if k not in head and k not in tail and k not in extra and k not in ("run_dir", "finished_utc"):
                extra.append(k)
    return head + extra + tail + ["run_dir", "finished_utc"]


def rows_table(swept: list[str], rows: list[dict[str, Any]]) -> pa.Table:
    """The rows as an Arrow table with a fixed column order and types (metrics float64 even when all null)."""
    cols = column_order(swept, rows)
    arrays = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        if c in _INT_COLUMNS:
            typ: Optional[pa.DataType] = pa.int64()
        elif c in _STR_COLUMNS:
            typ = pa.string()
        elif c in METRIC_COLUMNS or c in ("speed_factor", "wall_s"):
            typ = pa.float64()
            vals = [None if v is None else float(v) for v in vals]
        else:
            typ = None
        try:
            arrays[c] = pa.array(vals, type=typ)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[c] = pa.array([None if v is None else str(v) for v in vals], type=pa.string())
    return pa.table(arrays)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


class Journal:
    """``rows.jsonl``: each finished row appended and flushed at once, so a killed campaign loses none."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.f = open(path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def add(self, row: dict[str, Any]) -> None:
        self.f.write(json.dumps(row, default=_json_default) + "\n")
        self.f.flush()

    def close(self) -> None:
        self.f.close()


# ---------------------------------------------------------------------------------------------------------------
# the campaign


def default_out_dir(name: str) -> Path:
    return Path("logs") / f"{records.utc_stamp()}_campaign_{name}"


def check_campaign_dir(out_dir: Path, resume: bool) -> None:
    """A new campaign needs an empty or new directory; --resume needs one that holds a campaign."""
    if resume:
        if not out_dir.is_dir():
            raise InputError(f"--resume {out_dir}: no such directory")
        if not ((out_dir / PLAN_JSON).is_file() or (out_dir / PARQUET).is_file() or (out_dir / JOURNAL).is_file()):
            raise InputError(f"--resume {out_dir}: holds no campaign ({PLAN_JSON}, {PARQUET} or {JOURNAL})")
        return
    if out_dir.exists():
        if not out_dir.is_dir():
            raise InputError(f"--out {out_dir}: exists and is not a directory")
        if (out_dir / PLAN_JSON).exists() or (out_dir / JOURNAL).exists():
            raise InputError(f"--out {out_dir}: holds a campaign already; continue it with --resume {out_dir}")
        if any(out_dir.iterdir()):
            raise InputError(f"--out {out_dir}: exists and is not empty; choose a new directory")


def campaign_backends(campaign: Campaign) -> list[str]:
    names = {str((t["data"].get("backend") or {}).get("name") or "sim") for t in campaign.tasks}
    return sorted(names)


def campaign_controllers(campaign: Campaign) -> list[str]:
    return sorted({t["controller"] for t in campaign.tasks})


def run_campaign(
    campaign: Campaign,
    out_dir: Path,
    workers: Optional[int] = None,
    scheduler: Optional[str] = None,
    scheduler_file: Optional[Path] = None,
    connect_timeout_s: float = 10.0,
    resume: bool = False,
    retry_errors: bool = False,
    progress: bool = True,
    figures: bool = True,
    announce: Callable[[str], None] = lambda m: print(f"rig: {m}", file=sys.stderr, flush=True),
    checkpoint_s: float = 30.0,
) -> dict[str, Any]:
    """Run every task not yet done in ``out_dir`` on Dask; write ``campaign.parquet``, ``summary.md``,
    ``summary.json`` and the figures; return the summary. Ctrl-C (or SIGTERM) cancels what is queued and keeps
    what finished (the summary says ``interrupted``)."""
    out_dir = Path(out_dir)
    check_campaign_dir(out_dir, resume)
    out_dir.mkdir(parents=True, exist_ok=True)
    earlier = read_rows(out_dir) if resume else {}
    plan_keys = {t["key"] for t in campaign.tasks}
    done_outcomes = DONE if retry_errors else (*DONE, "ERROR")
    finished = {k: r for k, r in earlier.items() if k in plan_keys and r.get("outcome") in done_outcomes}
    stale = sum(1 for k in earlier if k not in plan_keys)
    todo = [t for t in campaign.tasks if t["key"] not in finished]
    if campaign.spec.keep != "metrics" or any(t["keep"] != "metrics" for t in todo):
        for t in todo:
            t["run_dir"] = str((out_dir / RUNS_DIR / t["key"]).resolve())
    started = records.utc_now()
    if not resume:
        shutil.copyfile(campaign.source, out_dir / "campaign.yaml")
    plan_meta = {
        "campaign": campaign.spec.name,
        "source": str(campaign.source),
        "overrides": list(campaign.overrides),
        "swept_columns": campaign.columns,
        "runs_planned": len(campaign.tasks),
        "points": campaign.n_points,
        "profiles": list(campaign.spec.profiles),
        "keep": todo[0]["keep"] if todo else campaign.spec.keep,
        "started_utc": started,
    }
    records.write_json(out_dir / PLAN_JSON, plan_meta)
    for n in campaign.notes:
        announce(n)
    if resume:
        announce(
            f"resuming {out_dir}: {len(finished)} of {len(campaign.tasks)} runs done, {len(todo)} to run"
            + (f"; {stale} earlier rows are not in this plan and are left out of {PARQUET}" if stale else "")
        )
    rows: dict[str, dict[str, Any]] = dict(finished)
    interrupted = False
    t0 = time.perf_counter()
    cluster_info: Optional[ClusterInfo] = None
    worker_reports: list[dict[str, Any]] = []
    run_wall_s = 0.0
    if todo:
        journal = Journal(out_dir / JOURNAL)
        try:
            with interruptible():
                with open_client(workers, scheduler, scheduler_file, connect_timeout_s, connect_timeout_s) as (
                    client,
                    info,
                ):
                    cluster_info = info
                    where = "LocalCluster" if info.kind == "local" else "scheduler"
                    announce(f"Dask {where} {info.address}, {info.workers} workers; dashboard {info.dashboard}")
                    worker_reports = prepare_workers(
                        client, campaign_controllers(campaign), campaign_backends(campaign), info.kind == "local"
                    )
                    announce(describe_workers(worker_reports))
                    interrupted, run_wall_s = _execute(
                        client, campaign, todo, rows, journal, progress, checkpoint_s, out_dir, announce
                    )
        except (KeyboardInterrupt, Aborted):
            interrupted = True
        finally:
            journal.close()
    wall_s = time.perf_counter() - t0
    index = {t["key"]: t["index"] for t in campaign.tasks}
    ordered = sorted(rows.values(), key=lambda r: index.get(r["key"], 1 << 60))
    records.write_table(out_dir / PARQUET, rows_table(campaign.columns, ordered))
    summary = {
        "campaign": campaign.spec.name,
        "source": str(campaign.source),
        "out_dir": str(out_dir),
        "started_utc": started,
        "wall_s": wall_s,
        "run_wall_s": run_wall_s,
        "interrupted": interrupted,
        "runs_planned": len(campaign.tasks),
        "runs_done_before": len(finished),
        "runs_this_time": len(rows) - len(finished),
        "swept_columns": campaign.columns,
        "cluster": None if cluster_info is None else cluster_info.__dict__,
        "workers": worker_reports,
        "counts": {k: sum(1 for r in ordered if r.get("outcome") == k) for k in ("PASS", "FAIL", "ERROR", "ABORTED")},
    }
    summary.update(write_summary(ordered, summary, out_dir))
    if figures:
        try:
            # one figure per swept variable (a factor, not each path it scales)
            primary = [v.name for v in campaign.variables]
            summary["figures"] = write_figures(ordered, primary, campaign.grid_columns, out_dir)
        except Exception as e:  # noqa: BLE001 - the table is written; a figure must not lose it
            announce(f"figures: {type(e).__name__}: {e}")
            summary["figures"] = []
    records.write_json(out_dir / "summary.json", summary)
    return summary


def _execute(
    client: Any,
    campaign: Campaign,
    todo: list[dict[str, Any]],
    rows: dict[str, dict[str, Any]],
    journal: Journal,
    progress: bool,
    checkpoint_s: float,
    out_dir: Path,
    announce: Callable[[str], None],
) -> tuple[bool, float]:
    """Submit every task, collect rows as they finish; returns (interrupted, wall time of the runs)."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    by_key = {}
    t_run = time.perf_counter()
    futures = client.map(run_point, todo, key=[f"rig-run-{t['key']}-{token}" for t in todo], pure=False, retries=0)
    for f, t in zip(futures, todo, strict=True):
        by_key[f.key] = t
    counts = {"PASS": 0, "FAIL": 0, "ERROR": 0, "ABORTED": 0}
    bar = tqdm(
        total=len(todo),
        desc=f"campaign {campaign.spec.name}",
        unit="run",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
        smoothing=0.1,
    )
    last_checkpoint = time.monotonic()
    pending = set(futures)
    try:
        for fut, result in as_completed(futures, loop=client.loop, with_results=True, raise_errors=False):
            pending.discard(fut)
            task = by_key[fut.key]
            if isinstance(result, dict):
                row = result
            else:  # the worker died or the task could not run: an ERROR row with the reason
                row = _row_base(task)
                row.update({"outcome": "ERROR", "reason": f"{type(result).__name__}: {result}", "worker": None})
                row["finished_utc"] = records.utc_now()
            rows[row["key"]] = row
            journal.add(row)
            counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
            bar.set_postfix_str(" ".join(f"{k} {v}" for k, v in counts.items() if v), refresh=False)
            bar.update(1)
            if time.monotonic() - last_checkpoint > checkpoint_s:
                index = {t["key"]: t["index"] for t in campaign.tasks}
                ordered = sorted(rows.values(), key=lambda r: index.get(r["key"], 1 << 60))
                records.write_table(out_dir / PARQUET, rows_table(campaign.columns, ordered))
                last_checkpoint = time.monotonic()
        return False, time.perf_counter() - t_run
    except (KeyboardInterrupt, Aborted):
        bar.close()
        announce(f"interrupted: cancelling {len(pending)} queued or running runs; the {len(rows)} finished are kept")
        with contextlib.suppress(Exception):
            client.cancel(list(pending), force=True)
        return True, time.perf_counter() - t_run
    finally:
        bar.close()


def campaign_exit_status(summary: dict[str, Any]) -> int:
    c = summary["counts"]
    if summary["interrupted"] or c["ERROR"] or c["ABORTED"]:
        return 3
    if c["FAIL"]:
        return 1
    return 0
