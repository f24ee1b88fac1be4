"""A campaign's sweep expanded into points, each resolved and validated before anything runs."""

from __future__ import annotations

import hashlib
import itertools
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np
from pydantic import ValidationError

from rig.batch.campaign.spec import _FACTOR, _PATH, CampaignSpec, SamplerSpec, SweepSpec
from rig.controllers import controller_class
from rig.core.errors import InputError, ProfileError
from rig.core.yamlio import load_yaml_file
from rig.profile.load import Profile, profile_from_data
from rig.profile.messages import validation_message
from rig.profile.overrides import apply_overrides, set_path
from rig.run.plan import RunRequest, plan_run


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


def expand_sweep(sweep: Optional[SweepSpec]) -> tuple[list[Var], list[dict[str, Any]]]:  # noqa: C901 - issue 17: to split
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


def load_campaign(  # noqa: C901 - issue 17: to split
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
