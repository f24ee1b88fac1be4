"""Gain tuning with Optuna: trials evaluated on the campaign's Dask cluster in parallel, the study in SQLite.

A tune file::

    schema_version: 1
    name: tune_realistic
    profiles: [../paper/step.yaml, ../paper/sine_025hz.yaml]   # the objective's profiles (relative to the file)
    controllers: [arc, arnnc]         # one study each
    seeds: [1]                        # the objective's seeds
    overrides: [plant.preset=realistic, controller.params.arc.k2=200]
    space:                            # controller gains only; {controller} stands for each tuned controller
      controller.params.{controller}.k1_per_s: {low: 5, high: 100, log: true}
      controller.params.arnnc.lambda_q: {low: 5, high: 500, log: true}    # a path naming one controller: its study
      controller.params.{controller}.weight_projection: {choice: [element, norm]}
    objective: {metric: s1rms_mm, aggregate: mean_log, error_penalty: 1000}
    trials: 200                       # per controller
    batch: 4                          # trials in flight (default: 2 per worker)
    sampler: {name: tpe, seed: 0}
    validate: {seeds: [1, 2, 3]}      # afterwards: the base gains and the best, on these seeds

The first trial of a new study is the base gains (the profiles' values with the overrides): the hand-tuned set the
study has to beat. A trial's value is the aggregate of the metric over profiles × seeds; a run that does not finish
(ERROR, ABORTED, no metric) counts as ``error_penalty``. Output: ``best.yaml`` (an overrides file that
``rig run --set-file`` and ``rig suite --set-file`` accept), ``trials.parquet``, Optuna's optimisation history and
parameter importances (PNG), ``tune_summary.md`` and ``tune_summary.json``.
"""

from __future__ import annotations

import contextlib
import math
import re
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
import pyarrow as pa
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from tqdm import tqdm

from rig import records
from rig.campaign import (
    Journal,
    _resolve_path,
    _row_base,
    load_base,
    make_task,
    open_client,
    prepare_workers,
    resolve_point,
    run_point,
)
from rig.controllers import controller_class
from rig.errors import Aborted, InputError, ProfileError
from rig.metrics import METRIC_NAMES
from rig.profile import Profile, validation_message
from rig.signals import interruptible
from rig.yamlio import load_yaml_file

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


def load_tune(path: str | Path, overrides: tuple[str, ...] = ()) -> Tune:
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


def _sampler(spec: SamplerSpec, salt: int):
    import optuna

    seed = spec.seed + salt
    if spec.name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(
        seed=seed, n_startup_trials=spec.n_startup_trials, multivariate=True, constant_liar=True
    )


def run_tune(
    tune: Tune,
    out_dir: Path,
    workers: Optional[int] = None,
    scheduler: Optional[str] = None,
    scheduler_file: Optional[Path] = None,
    connect_timeout_s: float = 10.0,
    storage: Optional[str] = None,
    resume: bool = False,
    trials: Optional[int] = None,
    progress: bool = True,
    announce: Callable[[str], None] = lambda m: print(f"rig: {m}", file=sys.stderr, flush=True),
) -> dict[str, Any]:
    """Run one study per controller on Dask; write best.yaml, trials.parquet, the plots and the summaries."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out_dir = Path(out_dir)
    if resume:
        if not (out_dir / STUDY_DB).exists() and storage is None:
            raise InputError(f"--resume {out_dir}: holds no {STUDY_DB} (and no --storage given)")
    elif out_dir.exists() and any(out_dir.iterdir()):
        raise InputError(f"--out {out_dir}: exists and is not empty; continue a tune with --resume {out_dir}")
    out_dir.mkdir(parents=True, exist_ok=True)
    local_storage = storage is None
    storage_url = storage or f"sqlite:///{(out_dir / STUDY_DB).resolve()}"
    n_trials = trials or tune.spec.trials
    spec = tune.spec
    t0 = time.perf_counter()
    results: dict[str, Any] = {}
    interrupted = False
    journal = Journal(out_dir / "runs.jsonl")
    try:
        with interruptible():
            with open_client(workers, scheduler, scheduler_file, connect_timeout_s, connect_timeout_s) as (
                client,
                info,
            ):
                announce(f"Dask {info.kind} {info.address}, {info.workers} workers; dashboard {info.dashboard}")
                backends = campaign_backends_of(tune)
                prepare_workers(client, list(spec.controllers), backends, info.kind == "local")
                batch = spec.batch or max(2, 2 * info.workers)
                for ci, ctl in enumerate(spec.controllers):
                    study = optuna.create_study(
                        study_name=f"{spec.name}-{ctl}",
                        storage=storage_url,
                        direction="minimize",
                        sampler=_sampler(spec.sampler, ci),
                        load_if_exists=True,
                    )
                    if local_storage:  # trials a killed tune left RUNNING: failed, and asked again
                        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
                            study.tell(t.number, state=optuna.trial.TrialState.FAIL)
                    base = base_params(tune, ctl)
                    if not study.trials and base:
                        study.enqueue_trial(base, user_attrs={"base": True})
                    interrupted = _optimise(client, study, tune, ctl, n_trials, batch, journal, progress, announce)
                    results[ctl] = _study_outputs(study, tune, ctl, out_dir)
                    if interrupted:
                        break
                if spec.validate_ and not interrupted:
                    for ctl in results:
                        results[ctl]["validation"] = _validate(client, tune, ctl, results[ctl], journal, progress)
    except (KeyboardInterrupt, Aborted):
        interrupted = True
    finally:
        journal.close()
    summary = {
        "tune": spec.name,
        "source": str(tune.source),
        "storage": storage_url,
        "objective": spec.objective.model_dump(),
        "profiles": [p.name for _, p, _ in tune.bases],
        "seeds": list(spec.seeds),
        "trials_per_controller": n_trials,
        "interrupted": interrupted,
        "wall_s": time.perf_counter() - t0,
        "controllers": results,
    }
    if results:
        _write_best(tune, results, out_dir, summary)
    records.write_json(out_dir / "tune_summary.json", summary)
    records.write_text(out_dir / "tune_summary.md", summary_markdown(summary))
    return summary


def campaign_backends_of(tune: Tune) -> list[str]:
    names = {str((data.get("backend") or {}).get("name") or "sim") for data, _, _ in tune.bases}
    return sorted(names)


def _optimise(
    client: Any,
    study: Any,
    tune: Tune,
    ctl: str,
    n_trials: int,
    batch: int,
    journal: Journal,
    progress: bool,
    announce: Callable[[str], None],
) -> bool:
    """Ask/tell with ``batch`` trials in flight; returns True if interrupted."""
    import optuna
    from distributed import as_completed

    spec = tune.spec
    dists = {k: ps.distribution() for k, ps in tune.spaces[ctl].items()}
    done = sum(1 for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE)
    remaining = max(0, n_trials - done)
    if remaining == 0:
        announce(f"{ctl}: the study has {done} complete trials already")
        return False
    token = uuid.uuid4().hex[:8]
    bar = tqdm(
        total=remaining, desc=f"tune {ctl}", unit="trial", file=sys.stderr, disable=not progress, dynamic_ncols=True
    )
    flight: dict[int, dict[str, Any]] = {}
    by_key: dict[str, int] = {}
    ac = as_completed(loop=client.loop, with_results=True, raise_errors=False)
    asked = 0

    def ask() -> None:
        nonlocal asked
        trial = study.ask(dists)
        asked += 1
        tasks = trial_tasks(tune, ctl, dict(trial.params), list(spec.seeds))
        futs = client.map(
            run_point, tasks, key=[f"rig-tune-{trial.number}-{t['key']}-{token}" for t in tasks], pure=False
        )
        flight[trial.number] = {"trial": trial, "left": len(futs), "rows": [], "futures": futs, "t0": time.time()}
        for f in futs:
            by_key[f.key] = trial.number
            ac.add(f)

    for _ in range(min(batch, remaining)):
        ask()
    try:
        for fut, result in ac:
            number = by_key.pop(fut.key)
            slot = flight[number]
            if not isinstance(result, dict):
                task_row = {"key": fut.key, "point": number, "profile": "?", "controller": ctl, "seed": -1}
                row = _row_base(task_row) | {"outcome": "ERROR", "reason": f"{type(result).__name__}: {result}"}
            else:
                row = result
            row["trial"] = number
            journal.add(row)
            slot["rows"].append(row)
            slot["left"] -= 1
            if slot["left"]:
                continue
            trial = slot["trial"]
            values = [run_value(r, spec.objective) for r in slot["rows"]]
            value = aggregate(values, spec.objective.aggregate)
            errors = sum(1 for r in slot["rows"] if r.get("outcome") not in ("PASS", "FAIL"))
            trial.set_user_attr("n_errors", errors)
            trial.set_user_attr("metric_mean", float(np.mean(values)))
            trial.set_user_attr(
                "runs", {f"{r['profile']}/{r['seed']}": r.get(spec.objective.metric) for r in slot["rows"]}
            )
            study.tell(trial, value)
            del flight[number]
            bar.update(1)
            with contextlib.suppress(ValueError):
                bar.set_postfix_str(f"best {study.best_value:.4g}", refresh=False)
            if asked < remaining:
                ask()
        return False
    except (KeyboardInterrupt, Aborted):
        bar.close()
        announce(f"interrupted: cancelling {len(flight)} trials in flight; the finished ones are in the study")
        for slot in flight.values():
            with contextlib.suppress(Exception):
                client.cancel(slot["futures"], force=True)
            with contextlib.suppress(Exception):
                study.tell(slot["trial"], state=optuna.trial.TrialState.FAIL)
        return True
    finally:
        bar.close()


def _study_outputs(study: Any, tune: Tune, ctl: str, out_dir: Path) -> dict[str, Any]:
    """trials_<ctl>.parquet, the history and importance plots; the best and the base trial."""
    import optuna

    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    out: dict[str, Any] = {"study": study.study_name, "trials_complete": len(complete), "figures": []}
    rows = []
    for t in study.trials:
        r = {
            "trial": t.number,
            "state": t.state.name,
            "value": t.value,
            "base": bool(t.user_attrs.get("base", False)),
            "n_errors": t.user_attrs.get("n_errors"),
            "metric_mean": t.user_attrs.get("metric_mean"),
            "duration_s": t.duration.total_seconds() if t.duration else None,
        }
        r.update(t.params)
        rows.append(r)
    if rows:
        cols = list(dict.fromkeys(k for r in rows for k in r))
        table = pa.table({c: pa.array([r.get(c) for r in rows]) for c in cols})
        records.write_table(out_dir / f"trials_{safe_name(ctl)}.parquet", table)
    if not complete:
        return out
    best = study.best_trial
    out["best"] = {
        "trial": best.number,
        "value": best.value,
        "params": best.params,
        "metric_mean": best.user_attrs.get("metric_mean"),
        "n_errors": best.user_attrs.get("n_errors"),
    }
    base = next((t for t in complete if t.user_attrs.get("base")), None)
    if base is not None:
        out["base"] = {
            "trial": base.number,
            "value": base.value,
            "params": base.params,
            "metric_mean": base.user_attrs.get("metric_mean"),
        }
    out["figures"] = _plots(study, ctl, out_dir)
    return out


def _plots(study: Any, ctl: str, out_dir: Path) -> list[str]:
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna.visualization.matplotlib as ovm

    written = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # optuna marks its matplotlib backend experimental
        for name, fn in (("history", ovm.plot_optimization_history), ("importance", ovm.plot_param_importances)):
            try:
                with matplotlib.rc_context():  # optuna sets its own style globally; keep it to these figures
                    ax = fn(study)
                fig = ax.figure if hasattr(ax, "figure") else ax.flat[0].figure
                fig.set_size_inches(7.5, 4.5)
                fig.tight_layout()
                fname = f"{name}_{safe_name(ctl)}.png"
                fig.savefig(out_dir / fname, dpi=110)
                plt.close(fig)
                written.append(fname)
            except (ValueError, RuntimeError, ZeroDivisionError, IndexError):
                continue  # importances need two or more complete trials with varied parameters
    return written


def _validate(
    client: Any, tune: Tune, ctl: str, res: dict[str, Any], journal: Journal, progress: bool
) -> dict[str, Any]:
    """The base gains and the best on the validation seeds: per profile the metric's mean, and overall."""
    from distributed import as_completed

    assert tune.spec.validate_ is not None
    seeds = list(tune.spec.validate_.seeds)
    metric = tune.spec.objective.metric
    sets = {"base": {}, "best": res.get("best", {}).get("params", {})}
    out: dict[str, Any] = {"seeds": seeds}
    token = uuid.uuid4().hex[:8]
    for label, params in sets.items():
        tasks = trial_tasks(tune, ctl, dict(params), seeds)
        futs = client.map(run_point, tasks, key=[f"rig-val-{label}-{t['key']}-{token}" for t in tasks], pure=False)
        rows = []
        for _, r in as_completed(futs, loop=client.loop, with_results=True, raise_errors=False):
            if isinstance(r, dict):
                r["validation"] = label
                journal.add(r)
                rows.append(r)
        vals = [run_value(r, tune.spec.objective) for r in rows]
        per = {}
        for r in rows:
            per.setdefault(r["profile"], []).append(run_value(r, tune.spec.objective))
        out[label] = {
            "mean": float(np.mean(vals)) if vals else None,
            "aggregate": aggregate(vals, tune.spec.objective.aggregate) if vals else None,
            "per_profile": {k: float(np.mean(v)) for k, v in per.items()},
            "errors": sum(1 for r in rows if r.get("outcome") not in ("PASS", "FAIL")),
            "metric": metric,
        }
    b, t = out["base"]["mean"], out["best"]["mean"]
    out["change_pct"] = (t - b) / b * 100 if b else None
    return out


def _write_best(tune: Tune, results: dict[str, Any], out_dir: Path, summary: dict[str, Any]) -> None:
    lines = []
    desc = []
    for ctl, res in results.items():
        if "best" not in res:
            continue
        lines += best_overrides(tune, ctl, res["best"]["params"])
        desc.append(
            f"{ctl}: trial {res['best']['trial']} of {res['trials_complete']}, "
            f"{tune.spec.objective.aggregate} {tune.spec.objective.metric} = {res['best']['value']:.4g}"
        )
    if not lines:
        return
    prof = ", ".join(p.name for _, p, _ in tune.bases)
    other = [o for o in tune.overrides if not o.startswith("controller.params.")]
    text = [
        f"# Best gains of `rig tune {tune.source}` over {prof} (seeds {list(tune.spec.seeds)})"
        + (f", tuned with {' '.join(other)}" if other else ""),
        "# Use: rig run PROFILE --set-file best.yaml   or   rig suite SUITE --set-file best.yaml",
        "schema_version: 1",
        f"description: {_yaml_str('; '.join(desc))}",
        "overrides:",
        *[f"  - {_yaml_str(o)}" for o in lines],
        "",
    ]
    records.write_text(out_dir / BEST_FILE, "\n".join(text))
    summary["best_file"] = str(out_dir / BEST_FILE)


def _yaml_str(s: str) -> str:
    import json

    return json.dumps(s)  # a JSON string is a YAML string


def summary_markdown(summary: dict[str, Any]) -> str:
    obj = summary["objective"]
    lines = [
        f"# Tune `{summary['tune']}`",
        "",
        f"Objective: {obj['aggregate']} of {obj['metric']} over {len(summary['profiles'])} profiles × seeds "
        f"{summary['seeds']} (ERROR counts as {obj['error_penalty']:g}); {summary['trials_per_controller']} trials "
        f"per controller; {summary['wall_s']:.0f} s" + (" — interrupted" if summary["interrupted"] else "") + ".",
        f"Study storage: `{summary['storage']}`.",
        "",
    ]
    for ctl, res in summary["controllers"].items():
        lines += [f"## {ctl}", ""]
        if "best" not in res:
            lines += ["No complete trial.", ""]
            continue
        b = res.get("base")
        lines.append(
            f"Best: trial {res['best']['trial']} of {res['trials_complete']}, objective {res['best']['value']:.4g}"
            + (f" (base gains: {b['value']:.4g}, trial {b['trial']})" if b else "")
        )
        lines += ["", "| parameter | base | best |", "|---|---|---|"]
        for k, v in res["best"]["params"].items():
            bv = (b or {}).get("params", {}).get(k, "–")
            lines.append(f"| `{k}` | {_v(bv)} | {_v(v)} |")
        val = res.get("validation")
        if val:
            lines += [
                "",
                f"Validation, seeds {val['seeds']} — mean {val['base']['metric']} per profile:",
                "",
                "| profile | base | best | change |",
                "|---|---|---|---|",
            ]
            for p, bv in val["base"]["per_profile"].items():
                tv = val["best"]["per_profile"].get(p)
                ch = f"{(tv - bv) / bv * 100:+.1f} %" if tv is not None and bv else "–"
                lines.append(f"| {p} | {bv:.4f} | {_v(tv)} | {ch} |")
            lines.append(
                f"| **all** | **{val['base']['mean']:.4f}** | **{val['best']['mean']:.4f}** | "
                f"**{val['change_pct']:+.1f} %** |"
            )
        figs = res.get("figures", [])
        if figs:
            lines += ["", *[f"![{f}]({f})" for f in figs]]
        lines.append("")
    return "\n".join(lines)


def _v(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def tune_exit_status(summary: dict[str, Any]) -> int:
    if summary["interrupted"]:
        return 3
    if not summary["controllers"] or any("best" not in r for r in summary["controllers"].values()):
        return 3
    return 0
