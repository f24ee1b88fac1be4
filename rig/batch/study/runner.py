"""Planning and running a study on the suite's worker processes."""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rig.batch.jobs import suite_job
from rig.batch.pool import run_jobs
from rig.batch.progress import progress_bar
from rig.batch.study.ranking import analyse
from rig.batch.study.report import readings_markdown
from rig.batch.study.signature import signature
from rig.batch.study.spec import (
    READINGS_MD,
    STUDY_JSON,
    Study,
    case_path,
    general_overrides,
    reading_overrides,
    variant_overrides,
)
from rig.core.errors import InputError
from rig.core.writable import make_out_dir
from rig.record import files as records
from rig.run.interrupts import first_signal_since, signals_seen


@dataclass(frozen=True)
class Task:
    section: str  # readings | variants | generalisation
    group: str  # the reading, variant or generalisation case
    case: str
    controller: str
    seed: int
    profile_path: str
    overrides: tuple[str, ...]
    role: str = ""  # warm_start: train | cold | warm
    warm_from: str = ""  # the key of the task whose learned state a warm run starts from

    @property
    def key(self) -> str:
        role = f"_{self.role}" if self.role else ""
        return f"{self.section}/{self.group}/{self.case}_{self.controller}_s{self.seed}{role}"


ALL_SECTIONS = ("readings", "variants", "generalisation", "warm_start")


def plan(study: Study, sections: tuple[str, ...] = ALL_SECTIONS) -> list[Task]:
    """The study's runs, section by section in ``sections`` order of :data:`ALL_SECTIONS`: each reading on every
    case × controller × seed, each variant (and the shipped controllers it is compared with, and the extra cases),
    each generalisation case, and per warm-start case a training, a cold and a warm run."""
    tasks: list[Task] = []
    for section, make in (
        ("readings", _readings_tasks),
        ("variants", _variants_tasks),
        ("generalisation", _generalisation_tasks),
        ("warm_start", _warm_start_tasks),
    ):
        if section in sections:
            tasks += make(study)
    if study.overrides:  # the command line's, beneath every run's own
        tasks = [replace(t, overrides=(*study.overrides, *t.overrides)) for t in tasks]
    return tasks


def _readings_tasks(study: Study) -> list[Task]:
    spec = study.spec
    return [
        Task("readings", r.name, prof.name, c, s, prof.source, tuple(reading_overrides(study, r, prof)))
        for r in spec.readings
        for prof in study.cases
        for c in spec.controllers
        for s in spec.seeds
    ]


def _variants_tasks(study: Study) -> list[Task]:
    v = study.spec.variants
    if v is None:
        return []
    tasks = [
        Task("variants", item.name, prof.name, v.controller, s, prof.source, variant_overrides(v, item))
        for item in v.items
        for prof in study.cases
        for s in study.spec.seeds
    ]
    tasks += [
        Task("variants", "compare", prof.name, c, s, prof.source, ())
        for prof in study.cases
        for c in v.compare
        for s in study.spec.seeds
    ]
    for case in v.extra_cases:
        src = case_path(study.source, case)
        base = general_overrides([v.controller], case, src)
        tasks += [
            Task("variants_extra", item.name, case.name, v.controller, s, str(src), base + variant_overrides(v, item))
            for item in v.items
            for s in v.extra_seeds
        ]
    return tasks


def _generalisation_tasks(study: Study) -> list[Task]:
    g = study.spec.generalisation
    if g is None:
        return []
    tasks = []
    for case in g.cases:
        src = case_path(study.source, case)
        over = general_overrides(g.controllers, case, src)
        tasks += [
            Task("generalisation", case.name, case.name, c, s, str(src), over) for c in g.controllers for s in g.seeds
        ]
    return tasks


def _warm_start_tasks(study: Study) -> list[Task]:
    w = study.spec.warm_start
    if w is None:
        return []
    by_name = {p.name: p for p in study.cases}
    tasks = []
    for name in w.cases:
        prof = by_name[name]
        for c in w.controllers:
            for s in w.seeds:
                train = Task("warm_start", "warm_start", name, c, s + w.train_seed_offset, prof.source, (), "train")
                cold = Task("warm_start", "warm_start", name, c, s, prof.source, (), "cold")
                warm = Task("warm_start", "warm_start", name, c, s, prof.source, (), "warm", train.key)
                tasks += [train, cold, warm]
    return tasks


def study_job(
    profile_path: str,
    overrides: tuple[str, ...],
    controller: str,
    seed: int,
    out_dir: str,
    keep_signals: bool,
) -> dict[str, Any]:
    """One run of a study (in a worker of :mod:`rig.batch.pool`): its suite row plus its signature; the signals are
    dropped unless kept. Never raises."""
    row = suite_job(profile_path, overrides, controller, seed, out_dir, rerun="off")
    od = Path(out_dir)
    rec_path = od / "record.json"
    sig: dict[str, Any] = {}
    if rec_path.exists():
        try:
            sig = signature(od, json.loads(rec_path.read_text()))
        except Exception as e:  # noqa: BLE001 - a signature is evidence, never a reason to lose the run
            sig = {"error": f"{type(e).__name__}: {e}"}
    row["signature"] = sig
    row["seed"] = seed
    row.pop("measurements", None)
    if not keep_signals:
        for name in ("signals.parquet", "timing.parquet"):
            with contextlib.suppress(OSError):
                (od / name).unlink()
    return row


def run_study(
    study: Study,
    out_dir: Path,
    jobs: int = 2,
    sections: tuple[str, ...] = ALL_SECTIONS,
    keep_signals: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the study's tasks (``jobs`` worker processes) and write ``study.json`` and ``readings.md``."""
    out_dir = make_out_dir(out_dir)  # bad input, before any run
    tasks = plan(study, sections)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    interrupted = False
    bar = progress_bar(
        total=len(tasks), desc=f"study {study.spec.name}", unit="run", file=sys.stderr, disable=not progress
    )
    runs_dir = out_dir / "runs"

    def args_of(t: Task) -> tuple:
        over = t.overrides
        if t.warm_from:
            over = (*over, f"controller.warm_start={runs_dir / t.warm_from}")
        return (t.profile_path, over, t.controller, t.seed, str(runs_dir / t.key), keep_signals)

    by_dir = {str(runs_dir / t.key): t for t in tasks}

    def add(row: dict[str, Any]) -> None:
        t = by_dir.get(row["out_dir"])
        if t is not None:
            row.update(section=t.section, group=t.group, case=t.case, role=t.role)
        rows.append(row)
        bar.update(1)

    # warm runs start from a training run's learned state: they go in a second wave
    waves = [[t for t in tasks if not t.warm_from], [t for t in tasks if t.warm_from]]
    mark = signals_seen()
    try:
        for wave in waves:
            if wave and not interrupted:
                # the suite's workers: Ctrl-C/SIGTERM end every run under way with its record
                interrupted = run_jobs(study_job, [args_of(t) for t in wave], jobs, add)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    result = {
        "study": study.spec.name,
        "source": str(study.source),
        "seeds": study.spec.seeds,
        "controllers": study.spec.controllers,
        "rule": study.spec.rule,
        "overrides": list(study.overrides),  # the command line's --set, beneath every run's own
        "jobs": jobs,
        "runs_planned": len(tasks),
        "runs": rows,
        "wall_s": wall,
        "run_wall_sum_s": float(sum(r.get("wall_s", 0.0) for r in rows)),
        "run_wall_median_s": float(np.median([r.get("wall_s", 0.0) for r in rows])) if rows else 0.0,
        "interrupted": interrupted,
        "interrupted_by": first_signal_since(mark) if interrupted else None,
        "started_utc": records.utc_now(),
        "host_cpus": os.cpu_count(),
    }
    result["analysis"] = analyse(study, rows)
    records.write_json(out_dir / STUDY_JSON, result)
    records.write_text(out_dir / READINGS_MD, readings_markdown(study, result))
    return result


def report_again(study: Study, out_dir: Path) -> dict[str, Any]:
    """Analyse an earlier study's ``study.json`` again (e.g. after editing the rule) and rewrite ``readings.md``;
    raises :class:`InputError` if there is none."""
    path = Path(out_dir) / STUDY_JSON
    if not path.is_file():
        raise InputError(f"--report {out_dir}: no {STUDY_JSON} there")
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"--report {path}: not a readable JSON file ({e})") from None
    result["analysis"] = analyse(study, result["runs"])
    result["rule"] = study.spec.rule
    records.write_json(path, result)
    records.write_text(Path(out_dir) / READINGS_MD, readings_markdown(study, result))
    return result
