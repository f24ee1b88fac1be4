"""A campaign's sweep expanded into points, each resolved and validated before anything runs."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from rig.batch.campaign.spec import Axis, CampaignSpec, SamplerSpec, SweepSpec
from rig.controllers import controller_class
from rig.core.errors import InputError, ProfileError
from rig.core.formats import set_text
from rig.core.yamlio import short_repr
from rig.profile.load import Profile, profile_from_data
from rig.profile.overrides import apply_overrides, set_path
from rig.profile.specfile import check_controllers, file_in_spec, load_spec, read_spec
from rig.run.plan import RunRequest, available_memory_bytes, plan_run

#: a swept profile path (``plant.params.fc_ext_n``), and a factor's plain name (``friction_factor``)
PROFILE_PATH = re.compile(r"^[A-Za-z0-9_\-]+(\.[A-Za-z0-9_\-]+)*$")
FACTOR_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Var:
    """One swept quantity: a profile path, or a factor (``scales``) on the paths' resolved values."""

    name: str
    where: str  # its place in the file, for messages: sweep.grid.plant.params.fc_ext_n
    scales: tuple[str, ...] = ()


def _check_name(name: str, where: str, factor: bool) -> None:
    if factor:
        if not FACTOR_NAME.match(name):
            raise ValueError(f"{where}: a factor (with scales) needs a plain name such as friction_factor")
    elif not PROFILE_PATH.match(name):
        raise ValueError(f"{where}: expected a profile path such as plant.params.fc_ext_n")


#: what one planned run holds in memory while a campaign is planned (its task, its share of the point's validated
#: profile): tracemalloc on a 400-run grid (sine_025hz, 2 controllers × 2 seeds) kept 2.0 kB a run, 9.8 kB at the
#: peak; 16 kB leaves room for larger profiles
PLAN_BYTES_PER_RUN = 16 * 1024
#: the most runs planned when the available memory is unknown
MAX_RUNS_UNKNOWN_MEMORY = 1_000_000


def count_points(sweep: Optional[SweepSpec]) -> int:
    """The number of points :func:`expand_sweep` would build, counted without building them: the grid's axes
    multiplied, the zip's rows, the sampler's ``n``. Raises ValueError naming an axis with no values."""
    if sweep is None:
        return 1
    n = 1
    for kind in ("grid", "zip"):
        axes = getattr(sweep, kind) or {}
        lengths = []
        for name, ax in axes.items():
            k = len(ax.expand())  # one axis holds at most 100 000 values (the spec's bound)
            if not k:
                raise ValueError(f"sweep.{kind}.{name}: no values")
            lengths.append(k)
        if lengths:
            n *= math.prod(lengths) if kind == "grid" else min(lengths)
    for kind in ("random", "lhs", "sobol"):
        sampler: Optional[SamplerSpec] = getattr(sweep, kind)
        if sampler is not None:
            n *= sampler.n
    return n


def check_plan_size(path: Path, spec: CampaignSpec) -> None:
    """Refuse (ProfileError, one line with the count) a campaign whose plan would not fit in memory: the runs are
    counted before a single point is built, and each planned run holds :data:`PLAN_BYTES_PER_RUN`."""
    try:
        points = count_points(spec.sweep)
    except ValueError as e:
        raise ProfileError(f"{path}: {e}") from None
    n_ctl = len(spec.controllers) if spec.controllers else 1
    n_seeds = len(spec.seeds) if spec.seeds else 1
    runs = points * len(spec.profiles) * n_ctl * n_seeds
    avail = available_memory_bytes()
    need = runs * PLAN_BYTES_PER_RUN
    if avail is None:
        fits, budget = runs <= MAX_RUNS_UNKNOWN_MEMORY, f"at most {MAX_RUNS_UNKNOWN_MEMORY} runs are planned"
    else:
        fits, budget = need <= 0.5 * avail, f"planning them needs about {_bytes(need)}, {_bytes(avail)} is available"
    if not fits:
        raise ProfileError(
            f"{path}: sweep: {points} points × {len(spec.profiles)} profiles × {n_ctl} controllers × {n_seeds} seeds "
            f"= {runs} runs; {budget}: sweep fewer values or split the campaign"
        )


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def expand_sweep(sweep: Optional[SweepSpec]) -> tuple[list[Var], list[dict[str, Any]]]:
    """The swept variables and the points (one dict per point: variable name -> value), in plan order: the
    product of the grid's points, the zip's rows and the sampler's points. Raises ValueError naming the field."""
    if sweep is None:
        return [], [{}]
    blocks: list[list[dict[str, Any]]] = []
    variables: list[Var] = []
    for kind in ("grid", "zip"):
        axes = getattr(sweep, kind)
        if axes:
            blocks.append(_axes_block(kind, axes, variables))
    for kind in ("random", "lhs", "sobol"):
        sampler: Optional[SamplerSpec] = getattr(sweep, kind)
        if sampler is not None:
            blocks.append(_sampler_block(kind, sampler, variables))
    _check_swept_once(variables)
    return variables, [
        dict(itertools.chain.from_iterable(b.items() for b in combo)) for combo in itertools.product(*blocks)
    ]


def _axes_block(kind: str, axes: dict[str, Axis], variables: list[Var]) -> list[dict[str, Any]]:
    """The points of the grid (every combination) or of the zip (row by row); adds the axes to ``variables``."""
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
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*columns)]
    lengths = {len(c) for c in columns}
    if len(lengths) > 1:
        detail = ", ".join(f"{n}: {len(c)}" for n, c in zip(names, columns, strict=True))
        raise ValueError(f"sweep.zip: every list must have the same length ({detail})")
    return [dict(zip(names, row, strict=True)) for row in zip(*columns, strict=True)]


def _unit_points(kind: str, sampler: SamplerSpec, d: int) -> np.ndarray:
    """``sampler.n`` points of the unit cube of ``d`` dimensions: random, a Latin hypercube or Sobol', seeded."""
    rng = np.random.default_rng(sampler.seed)
    if kind == "random":
        return rng.random((sampler.n, d))
    from scipy.stats import qmc

    if kind == "lhs":
        return qmc.LatinHypercube(d=d, rng=rng).random(sampler.n)
    sobol = qmc.Sobol(d=d, scramble=sampler.scramble, rng=rng)
    with warnings.catch_warnings():  # balance needs 2^m points; said in the docs, not per run
        warnings.simplefilter("ignore", UserWarning)
        return sobol.random(sampler.n)


def _sampler_block(kind: str, sampler: SamplerSpec, variables: list[Var]) -> list[dict[str, Any]]:
    """The sampler's points, each variable through its distribution; adds the variables to ``variables``."""
    names = list(sampler.params)
    u = _unit_points(kind, sampler, len(names))
    cols = {}
    for j, name in enumerate(names):
        var = sampler.params[name]
        where = f"sweep.{kind}.params.{name}"
        _check_name(name, where, bool(var.scales))
        variables.append(Var(name, where, tuple(var.scales or ())))
        cols[name] = var.from_unit(u[:, j])
    return [{n: cols[n][i] for n in names} for i in range(sampler.n)]


def _check_swept_once(variables: list[Var]) -> None:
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
    return v.item() if isinstance(v, np.generic) else v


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
    point_overrides = tuple(overrides) + tuple(f"{p}={set_text(x)}" for p, x in settings.items())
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
        # the run's length, for the choice of where the batch runs (rig.batch.campaign.cluster.in_process_note)
        "ticks": int(round(prof.spec.duration_s / prof.spec.period_s)) + 1,
    }


def load_base(path: Path, overrides: tuple[str, ...]) -> tuple[dict[str, Any], Profile, str]:
    """A profile file's data with ``overrides`` applied, the validated profile and the file's sha256."""
    raw = read_spec(path)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    data = apply_overrides(raw, list(overrides)) if overrides else raw
    return data, profile_from_data(data, str(path), sha, overrides), sha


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
    spec, _ = load_spec(path, CampaignSpec)
    check_plan_size(path, spec)
    try:
        variables, points = expand_sweep(spec.sweep)
    except ValueError as e:
        raise ProfileError(f"{path}: {e}") from None
    check_controllers(path, "controllers", spec.controllers or ())
    all_overrides = tuple(spec.overrides) + tuple(overrides)
    plan = _Plan(spec, keep or spec.keep, variables, all_overrides)
    names: dict[str, str] = {}
    for pi, rel in enumerate(spec.profiles):
        ppath = file_in_spec(path, f"profiles.{pi}", rel)
        base = load_base(ppath, all_overrides)
        name = base[1].name
        if names.setdefault(name, str(ppath)) != str(ppath):
            raise ProfileError(f"{path}: profiles.{pi}: two profiles share the name {short_repr(name)}")
        for point_i, point in enumerate(points):
            plan.add_point(ppath, base, point_i, point)
    if plan.invalid:
        listed = plan.invalid[:max_invalid_listed]
        more = f"; and {len(plan.invalid) - len(listed)} more invalid points" if len(plan.invalid) > len(listed) else ""
        raise ProfileError(
            f"{path}: {len(plan.invalid)} of {len(points) * len(spec.profiles)} points invalid, nothing was run: "
            + "; ".join(listed)
            + more
        )
    grid = list(spec.sweep.grid) if spec.sweep and spec.sweep.grid else []
    return Campaign(
        spec, path, all_overrides, variables, _columns(variables), plan.tasks, len(points), plan.duplicates,
        _notes(spec, plan.duplicates), grid,
    )  # fmt: skip


def _columns(variables: list[Var]) -> list[str]:
    """The swept columns in order: each variable, then the paths its factor scales."""
    columns: list[str] = []
    for v in variables:
        columns.append(v.name)
        columns += [p for p in v.scales if p not in columns]
    return columns


def _notes(spec: CampaignSpec, duplicates: int) -> list[str]:
    notes = []
    if duplicates:
        notes.append(f"{duplicates} runs repeat an earlier one (same resolved profile, controller and seed): run once")
    if spec.sweep and spec.sweep.sobol and (spec.sweep.sobol.n & (spec.sweep.sobol.n - 1)):
        notes.append(f"sobol: n = {spec.sweep.sobol.n} is not a power of 2; the sequence is balanced only at 2^m")
    return notes


def point_settings(variables: list[Var], point: dict[str, Any], base: Profile, cols: dict[str, Any]) -> dict[str, Any]:
    """A point's settings (profile path -> value: a factor multiplies each path it scales, as the base profile
    resolves it), filling ``cols`` with its columns as it goes (each variable's value, each scaled path's); raises
    :class:`ProfileError` for a factor on a path that is not a number of the profile."""
    settings: dict[str, Any] = {}
    for v in variables:
        value = cols[v.name] = _plain(point[v.name])
        if not v.scales:
            settings[v.name] = value
        for p in v.scales:
            try:
                b = base_value(base, p)
            except (KeyError, AttributeError):
                raise ProfileError(f"{v.where}.scales: {p} is not a field of profile {base.name}") from None
            if isinstance(b, bool) or not isinstance(b, (int, float)):
                raise ProfileError(f"{v.where}.scales: {p} is {b!r} in profile {base.name}; a factor scales numbers")
            settings[p] = cols[p] = float(b) * float(value)
    return settings


class _Plan:
    """The tasks of a campaign as its points are added: each point resolved and validated (its plan checked once per
    profile data and controller), runs that repeat an earlier one counted and dropped, invalid points listed."""

    def __init__(self, spec: CampaignSpec, keep: str, variables: list[Var], overrides: tuple[str, ...]) -> None:
        self.spec, self.keep, self.variables, self.overrides = spec, keep, variables, overrides
        self.tasks: list[dict[str, Any]] = []
        self.keys: set[str] = set()
        self.invalid: list[str] = []
        self.duplicates = 0
        self.checked_plans: set[tuple[str, str]] = set()

    def add_point(self, ppath: Path, base: tuple[dict[str, Any], Profile, str], point_i: int, point: dict) -> None:
        base_data, base_prof, sha = base
        cols: dict[str, Any] = {}
        try:
            settings = point_settings(self.variables, point, base_prof, cols)
            prof, pdata, point_overrides = resolve_point(base_data, str(ppath), sha, self.overrides, settings)
            seeds = list(self.spec.seeds or [prof.spec.seed])
            for c in self.spec.controllers or [prof.spec.controller.name]:
                self._check_plan(prof, pdata, c, seeds[0])
                for s in seeds:
                    self._add(make_task(prof, pdata, point_overrides, c, s, self.keep, point=point_i, columns=cols))
        except InputError as e:
            values = ", ".join(f"{k}={set_text(x)}" for k, x in cols.items() or point.items())
            self.invalid.append(f"point {point_i} ({values or 'no swept values'}) of {base_prof.name}: {e}")

    def _check_plan(self, prof: Profile, pdata: dict[str, Any], controller: str, seed: int) -> None:
        """What only a run's plan checks (backend options, warm start), once per profile data and controller."""
        key = (json.dumps(pdata, sort_keys=True, default=str), controller)
        if key not in self.checked_plans:
            plan_run(RunRequest(prof, controller=controller, seed=seed, out_dir=Path("/nonexistent/rig-plan")))
            self.checked_plans.add(key)

    def _add(self, task: dict[str, Any]) -> None:
        if task["key"] in self.keys:
            self.duplicates += 1
            return
        self.keys.add(task["key"])
        task["index"] = len(self.tasks)
        self.tasks.append(task)
