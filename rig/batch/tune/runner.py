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
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any, Optional

import numpy as np
import pyarrow as pa

from rig.batch.campaign.cluster import open_client, prepare_workers
from rig.batch.campaign.rows import RowLog
from rig.batch.campaign.worker import run_point
from rig.batch.jobs import announce_stderr, task_row
from rig.batch.progress import progress_bar
from rig.batch.tune.report import summary_markdown, write_best
from rig.batch.tune.spec import RUNS_LOG, STUDY_DB, SamplerSpec, Tune, aggregate, base_params, run_value, trial_tasks
from rig.core.errors import Aborted, InputError
from rig.core.naming import safe_name
from rig.core.writable import check_batch_dir, make_out_dir
from rig.record import files as records
from rig.record.schema import Outcome, ran_to_end
from rig.record.units import unit_of
from rig.run.interrupts import first_signal_since, interruptible, signals_seen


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
    announce: Callable[[str], None] = announce_stderr,
    serial: bool = False,
    run_options: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:
    """Run one study per controller on Dask; write best.yaml, trials.parquet, the plots and the summaries.
    ``serial``: one plant outside the runs (a bench): one trial at a time, its runs one after another in this
    process, no cluster. ``run_options``: where every run goes (:func:`rig.batch.jobs.execute`). Raises
    :class:`InputError` for an output directory that does not fit or a cluster that cannot be reached."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out_dir = Path(out_dir)
    if not (resume and storage is not None):  # a study in an outside database resumes into any directory
        check_batch_dir(out_dir, "tune", (STUDY_DB,), resume=resume)
    shared = open_storage(storage) if storage is not None else None  # before anything is written
    make_out_dir(out_dir, "--resume" if resume else "--out")  # bad input, before any trial
    local_storage = storage is None
    storage_url = storage or f"sqlite:///{(out_dir / STUDY_DB).resolve()}"
    n_trials = trials or tune.spec.trials
    spec = tune.spec
    t0 = time.perf_counter()
    results: dict[str, Any] = {}
    interrupted = False
    log = RowLog(out_dir / RUNS_LOG)
    mark = signals_seen()
    try:
        with interruptible(stop_at_end=True):
            if serial:
                interrupted = _studies_here(tune, n_trials, shared or storage_url, local_storage, log, progress,
                                            announce, results, out_dir, run_options)  # fmt: skip
            else:
                interrupted = _studies_on_cluster(
                    tune, n_trials, shared or storage_url, local_storage, log, progress, announce, results, out_dir,
                    run_options, (workers, scheduler, scheduler_file, connect_timeout_s),
                )  # fmt: skip
    except (KeyboardInterrupt, Aborted):
        interrupted = True
    finally:
        log.close()
    summary = {
        "tune": spec.name,
        "source": str(tune.source),
        "storage": storage_url,
        "objective": spec.objective.model_dump(),
        "profiles": [p.name for _, p, _ in tune.bases],
        "seeds": list(spec.seeds),
        "trials_per_controller": n_trials,
        "interrupted": interrupted,
        "interrupted_by": first_signal_since(mark) if interrupted else None,
        "wall_s": time.perf_counter() - t0,
        "controllers": results,
    }
    if results:
        write_best(tune, results, out_dir, summary)
    records.write_json(out_dir / "tune_summary.json", summary)
    records.write_text(out_dir / "tune_summary.md", summary_markdown(summary))
    return summary


def open_storage(url: str) -> Any:
    """The Optuna storage at ``url`` (``--storage``), opened — its tables made — before anything is written; raises
    InputError (one line) for a URL no database driver takes, or a database that cannot be opened."""
    import optuna

    try:
        return optuna.storages.RDBStorage(url)
    except Exception as e:  # noqa: BLE001 - SQLAlchemy's and Optuna's many error types, ValueError for a bad URL
        why = " ".join(str(e).split()).split(" (Background on this error")[0]
        msg = f"--storage {url}: cannot open it as an Optuna database ({type(e).__name__}: {why})"
        raise InputError(msg[:400]) from None


def _studies_on_cluster(
    tune: Tune, n_trials: int, storage_url: Any, local_storage: bool, log: RowLog, progress: bool,
    announce: Callable[[str], None], results: dict[str, Any], out_dir: Path, run_options: Optional[dict[str, Any]],
    cluster: tuple,
) -> bool:  # fmt: skip
    """Every controller's study on Dask, then the validation; fills ``results``; returns True if interrupted."""
    spec = tune.spec
    interrupted = False
    workers, scheduler, scheduler_file, connect_timeout_s = cluster
    with open_client(workers, scheduler, scheduler_file, connect_timeout_s, connect_timeout_s) as (client, info):
        announce(f"Dask {info.kind} {info.address}, {info.workers} workers; dashboard {info.dashboard}")
        backends = campaign_backends_of(tune)
        prepare_workers(client, list(spec.controllers), backends, info.kind == "local")
        batch = spec.batch or max(2, 2 * info.workers)
        for ci, ctl in enumerate(spec.controllers):
            study = _open_study(tune, ctl, ci, storage_url, local_storage)
            interrupted = _optimise(client, study, tune, ctl, n_trials, batch, log, progress, announce, run_options)
            results[ctl] = _study_outputs(study, tune, ctl, out_dir)
            if interrupted:
                break
        if spec.validate_ and not interrupted:
            for ctl in results:
                results[ctl]["validation"] = _validate(
                    lambda tasks, label: _run_on(client, tasks, label), tune, ctl, results[ctl], log, run_options
                )
    return interrupted


def _studies_here(
    tune: Tune, n_trials: int, storage_url: Any, local_storage: bool, log: RowLog, progress: bool,
    announce: Callable[[str], None], results: dict[str, Any], out_dir: Path, run_options: Optional[dict[str, Any]],
) -> bool:  # fmt: skip
    """Every controller's study in this process, one trial and one run at a time (a bench), then the validation;
    fills ``results``; returns True if interrupted."""
    import optuna

    spec = tune.spec
    interrupted = False
    for ci, ctl in enumerate(spec.controllers):
        study = _open_study(tune, ctl, ci, storage_url, local_storage)
        dists = {k: ps.distribution() for k, ps in tune.spaces[ctl].items()}
        done = sum(1 for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE)
        remaining = max(0, n_trials - done)
        bar = progress_bar(total=remaining, desc=f"tune {ctl}", unit="trial", file=sys.stderr, disable=not progress,
                   dynamic_ncols=True)  # fmt: skip
        try:
            for _ in range(remaining):
                trial = study.ask(dists)
                rows = _run_here(
                    _tasks(tune, ctl, dict(trial.params), list(spec.seeds), run_options), log, trial.number
                )
                if any(r.get("outcome") == Outcome.ABORTED for r in rows):
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                    interrupted = True
                    break
                _tell(study, trial, rows, spec)
                bar.update(1)
        finally:
            bar.close()
        results[ctl] = _study_outputs(study, tune, ctl, out_dir)
        if interrupted:
            announce("interrupted: the finished trials are in the study")
            return True
    if spec.validate_:
        for ctl in results:
            results[ctl]["validation"] = _validate(
                lambda tasks, label: _run_here(tasks, None, None), tune, ctl, results[ctl], log, run_options
            )
    return False


def _tasks(
    tune: Tune, ctl: str, params: dict[str, Any], seeds: list[int], run_options: Optional[dict[str, Any]]
) -> list[dict[str, Any]]:
    """A trial's runs, each with where it goes."""
    tasks = trial_tasks(tune, ctl, params, seeds)
    if run_options:
        for t in tasks:
            t["run_options"] = run_options
    return tasks


def _run_here(tasks: list[dict[str, Any]], log: Optional[RowLog], trial: Optional[int]) -> list[dict[str, Any]]:
    """The runs one after another in this process; stops after one that ends ABORTED."""
    rows = []
    for t in tasks:
        row = run_point(t)
        if trial is not None:
            row["trial"] = trial
        if log is not None:
            log.add(row)
        rows.append(row)
        if row.get("outcome") == Outcome.ABORTED:
            break
    return rows


def _run_on(client: Any, tasks: list[dict[str, Any]], label: str) -> list[dict[str, Any]]:
    """The runs on the cluster, the rows as they come (a run a worker lost is left out)."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    futs = client.map(run_point, tasks, key=[f"rig-val-{label}-{t['key']}-{token}" for t in tasks], pure=False)
    return [r for _, r in as_completed(futs, loop=client.loop, with_results=True, raise_errors=False)
            if isinstance(r, dict)]  # fmt: skip


def _tell(study: Any, trial: Any, rows: list[dict[str, Any]], spec: Any) -> None:
    """A trial's value from its runs' rows: the objective's aggregate, with its errors and runs as attributes."""
    values = [run_value(r, spec.objective) for r in rows]
    value = aggregate(values, spec.objective.aggregate)
    errors = sum(1 for r in rows if not ran_to_end(r.get("outcome", ""), r.get("ended_by")))
    trial.set_user_attr("n_errors", errors)
    trial.set_user_attr("metric_mean", float(np.mean(values)))  # in the study's "unit"
    trial.set_user_attr("runs", {f"{r['profile']}/{r['seed']}": r.get(spec.objective.metric) for r in rows})
    study.tell(trial, value)


#: what each aggregate makes of the metric's values over profiles × seeds (the objective's unit follows from it)
_AGGREGATES = {
    "mean_log": "the mean of ln(value / 1 {unit})",
    "mean": "the mean ({unit})",
    "median": "the median ({unit})",
    "max": "the largest ({unit})",
    "p95": "the 95th percentile ({unit})",
}


def objective_name(objective: Any) -> str:
    """The study's metric name, as optuna-dashboard shows it: ``mean_log(s1rms_mm)``."""
    return f"{objective.aggregate}({objective.metric})"


def _describe_study(study: Any, tune: Tune, ctl: str) -> None:
    """The objective's name and the study's attributes (what the value means, its unit, the profiles, the
    controller, the tune file), so a dashboard shows "mean_log(s1rms_mm)" in ln(mm), not an unnamed −1.558."""
    import warnings

    obj = tune.spec.objective
    unit = unit_of(obj.metric) or "1"
    value_unit = f"ln({unit})" if obj.aggregate == "mean_log" else unit  # the unit of the study's values
    with warnings.catch_warnings():  # set_metric_names is "experimental" since optuna 3.2, and stable in use
        warnings.simplefilter("ignore")
        study.set_metric_names([objective_name(obj)])
    attrs = {
        "objective": f"{_AGGREGATES[obj.aggregate].format(unit=unit)} of {obj.metric} over profiles × seeds; "
        f"a run that ends ERROR or ABORTED, trips an interlock or has no {obj.metric} counts {obj.error_penalty:g} "
        f"{unit}; minimised",
        "metric": obj.metric,
        "metric_unit": unit,
        "unit": value_unit,
        "aggregate": obj.aggregate,
        "controller": ctl,
        "profiles": [prof.name for _, prof, _ in tune.bases],
        "seeds": list(tune.spec.seeds),
        "tune_file": str(tune.source),
        "overrides": list(tune.overrides),
    }
    for key, value in attrs.items():
        study.set_user_attr(key, value)


def _open_study(tune: Tune, ctl: str, index: int, storage_url: Any, local_storage: bool) -> Any:
    """The controller's study, created or loaded; a new one gets the base gains as its first trial. Trials a killed
    tune left RUNNING in a local storage are failed (and asked again)."""
    import optuna

    study = optuna.create_study(
        study_name=f"{tune.spec.name}-{ctl}",
        storage=storage_url,
        direction="minimize",
        sampler=_sampler(tune.spec.sampler, index),
        load_if_exists=True,
    )
    _describe_study(study, tune, ctl)
    if local_storage:
        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)
    base = base_params(tune, ctl)
    if not study.trials and base:
        study.enqueue_trial(base, user_attrs={"base": True})
    return study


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
    log: RowLog,
    progress: bool,
    announce: Callable[[str], None],
    run_options: Optional[dict[str, Any]] = None,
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
    bar = progress_bar(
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
        tasks = _tasks(tune, ctl, dict(trial.params), list(spec.seeds), run_options)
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
                lost = {"key": fut.key, "point": number, "profile": "?", "controller": ctl, "seed": -1}
                row = task_row(lost) | {"outcome": Outcome.ERROR, "reason": f"{type(result).__name__}: {result}"}
            else:
                row = result
            row["trial"] = number
            log.add(row)
            slot["rows"].append(row)
            slot["left"] -= 1
            if slot["left"]:
                continue
            _tell(study, slot["trial"], slot["rows"], spec)
            del flight[number]
            bar.update(1)
            with contextlib.suppress(ValueError):
                bar.set_postfix_str(f"best {objective_name(tune.spec.objective)} {study.best_value:.4g}", refresh=False)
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
    out: dict[str, Any] = {
        "study": study.study_name, "trials": len(study.trials), "trials_complete": len(complete), "figures": [],
    }  # fmt: skip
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
                    ax: Any = fn(study)  # optuna types an Axes; a figure of several panels is an array of them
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
    run_tasks: Callable[[list[dict[str, Any]], str], list[dict[str, Any]]], tune: Tune, ctl: str, res: dict[str, Any],
    log: RowLog, run_options: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:  # fmt: skip
    """The base gains and the best on the validation seeds (``run_tasks`` runs them: on the cluster or here): per
    profile the metric's mean, and overall."""
    assert tune.spec.validate_ is not None
    seeds = list(tune.spec.validate_.seeds)
    metric = tune.spec.objective.metric
    sets = {"base": {}, "best": res.get("best", {}).get("params", {})}
    out: dict[str, Any] = {"seeds": seeds}
    for label, params in sets.items():
        rows = run_tasks(_tasks(tune, ctl, dict(params), seeds, run_options), label)
        for r in rows:
            r["validation"] = label
            log.add(r)
        vals = [run_value(r, tune.spec.objective) for r in rows]
        per: dict[str, list[float]] = {}
        for r in rows:
            per.setdefault(r["profile"], []).append(run_value(r, tune.spec.objective))
        out[label] = {
            "mean": float(np.mean(vals)) if vals else None,
            "aggregate": aggregate(vals, tune.spec.objective.aggregate) if vals else None,
            "per_profile": {k: float(np.mean(v)) for k, v in per.items()},
            "errors": sum(1 for r in rows if not ran_to_end(r.get("outcome", ""), r.get("ended_by"))),
            "metric": metric,
        }
    b, t = out["base"]["mean"], out["best"]["mean"]
    out["change_pct"] = (t - b) / b * 100 if b else None
    return out
