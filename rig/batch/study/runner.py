"""Planning and running a study on the suite's worker processes."""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rig.batch import suite as suite_mod
from rig.batch.study.ranking import analyse
from rig.batch.study.report import readings_markdown
from rig.batch.study.signature import _study_job
from rig.batch.study.spec import READINGS_MD, STUDY_JSON, Study, _yaml, general_overrides, reading_overrides
from rig.batch.suite import _run_in_workers, _stop_on_signals
from rig.core.errors import InputError
from rig.record import files as records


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


def plan(study: Study, sections: tuple[str, ...] = ALL_SECTIONS) -> list[Task]:  # noqa: C901 - issue 17: to split
    spec = study.spec
    tasks: list[Task] = []
    if "readings" in sections:
        for r in spec.readings:
            for prof in study.cases:
                over = tuple(reading_overrides(study, r, prof))
                for c in spec.controllers:
                    for s in spec.seeds:
                        tasks.append(Task("readings", r.name, prof.name, c, s, prof.source, over))
    if "variants" in sections and spec.variants:
        v = spec.variants
        for item in v.items:
            over = tuple(f"controller.params.{v.controller}.{k}={_yaml(val)}" for k, val in item.set.items())
            for prof in study.cases:
                for s in spec.seeds:
                    tasks.append(Task("variants", item.name, prof.name, v.controller, s, prof.source, over))
        for prof in study.cases:
            for c in v.compare:
                for s in spec.seeds:
                    tasks.append(Task("variants", "compare", prof.name, c, s, prof.source, ()))
        for case in v.extra_cases:
            src = study.source.parent / case.profile
            base = general_overrides([v.controller], case, src)
            for item in v.items:
                over = base + tuple(f"controller.params.{v.controller}.{k}={_yaml(x)}" for k, x in item.set.items())
                for s in v.extra_seeds:
                    tasks.append(Task("variants_extra", item.name, case.name, v.controller, s, str(src), over))
    if "generalisation" in sections and spec.generalisation:
        g = spec.generalisation
        for case in g.cases:
            src = study.source.parent / case.profile
            over = general_overrides(g.controllers, case, src)
            for c in g.controllers:
                for s in g.seeds:
                    tasks.append(Task("generalisation", case.name, case.name, c, s, str(src), over))
    if "warm_start" in sections and spec.warm_start:
        w = spec.warm_start
        by_name = {p.name: p for p in study.cases}
        for name in w.cases:
            prof = by_name[name]
            for c in w.controllers:
                for s in w.seeds:
                    train = Task("warm_start", "warm_start", name, c, s + w.train_seed_offset, prof.source, (), "train")
                    cold = Task("warm_start", "warm_start", name, c, s, prof.source, (), "cold")
                    warm = Task("warm_start", "warm_start", name, c, s, prof.source, (), "warm", train.key)
                    tasks += [train, cold, warm]
    return tasks


def run_study(
    study: Study,
    out_dir: Path,
    jobs: int = 2,
    sections: tuple[str, ...] = ALL_SECTIONS,
    keep_signals: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the study's tasks (``jobs`` worker processes) and write ``study.json`` and ``readings.md``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks = plan(study, sections)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    interrupted = False
    bar = tqdm(total=len(tasks), desc=f"study {study.spec.name}", unit="run", file=sys.stderr, disable=not progress)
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
    suite_mod._STOPPING = False
    try:
        for wave in waves:
            if interrupted or not wave:
                continue
            if jobs <= 1:
                with _stop_on_signals():
                    for t in wave:
                        try:
                            add(_study_job(*args_of(t)))
                        except KeyboardInterrupt:  # between two runs
                            interrupted = True
                            break
                        if suite_mod._STOPPING:
                            interrupted = True
                            break
            else:
                # the suite's own worker path: owned workers, Ctrl-C/SIGTERM end every run under way with its record
                interrupted = _run_in_workers([args_of(t) for t in wave], jobs, add, fn=_study_job)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    result = {
        "study": study.spec.name,
        "source": str(study.source),
        "seeds": study.spec.seeds,
        "controllers": study.spec.controllers,
        "rule": study.spec.rule,
        "jobs": jobs,
        "runs_planned": len(tasks),
        "runs": rows,
        "wall_s": wall,
        "run_wall_sum_s": float(sum(r.get("wall_s", 0.0) for r in rows)),
        "run_wall_median_s": float(np.median([r.get("wall_s", 0.0) for r in rows])) if rows else 0.0,
        "interrupted": interrupted,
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
    import json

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
