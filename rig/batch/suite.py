"""Suites: every profile × controller of a suite file, in this process or in worker processes, with a progress
bar, then a table, ``summary.json``, ``summary.md`` and optionally a JUnit XML file.

A suite file::

    schema_version: 1
    name: paper
    description: the paper's eight cases
    controllers: [baseline]        # the default set; --controllers overrides it
    profiles: [step.yaml, sine_025hz.yaml]   # paths relative to the suite file

Every run writes its own record; a run that fails or errors does not stop the suite, and Ctrl-C stops it after
writing the records of the runs under way and a summary of what finished.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from tabulate import tabulate
from tqdm import tqdm

from rig.batch.table3 import write_paper_report
from rig.controllers import controller_class
from rig.core.errors import InputError, ProfileError
from rig.core.yamlio import load_yaml_file, short_repr
from rig.profile.load import Profile, load_profile
from rig.profile.messages import validation_message
from rig.profile.overlays import PlantOverlay
from rig.record import files as records
from rig.run.interrupts import held
from rig.run.plan import RunRequest
from rig.run.supervisor import run

SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
TABLE_METRICS = ("s1rms_mm", "s1m_mm", "s1r_pct", "true_s1rms_mm", "convergence_s")


class SuiteSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    schema_version: int = Field(ge=1, le=1)
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    controllers: list[str] = Field(default_factory=lambda: ["baseline"], min_length=1)
    profiles: list[str] = Field(min_length=1)
    overrides: list[str] = Field(
        default_factory=list, description="--set overrides applied to every profile (before the CLI's own)"
    )


@dataclass(frozen=True)
class Suite:
    spec: SuiteSpec
    source: Path
    profiles: tuple[Profile, ...]
    overrides: tuple[str, ...] = ()  # the suite's own, then the command line's
    plant_overlay: PlantOverlay | None = None  # --plant-fit, applied to every profile before the overrides


def load_suite(path: str | Path, overrides: tuple[str, ...] = (), plant_overlay: PlantOverlay | None = None) -> Suite:
    """Load a suite file and validate every profile it lists; raises :class:`ProfileError` on the first problem."""
    path = Path(path)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = SuiteSpec(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, str(path), model=SuiteSpec)) from None
    except TypeError as e:
        raise ProfileError(f"{path}: (top level): field names must be strings ({e})") from None
    for i, c in enumerate(spec.controllers):
        try:
            controller_class(c)
        except InputError as e:
            raise ProfileError(f"{path}: controllers.{i}: {e}") from None
    overrides = tuple(spec.overrides) + tuple(overrides)
    profiles = []
    for i, rel in enumerate(spec.profiles):
        p = (path.parent / rel) if not Path(rel).is_absolute() else Path(rel)
        if not p.is_file():
            raise ProfileError(f"{path}: profiles.{i}: no such profile file {short_repr(rel)} (looked for {p})")
        profiles.append(load_profile(p, overrides, plant_overlay=plant_overlay))
    names = [p.name for p in profiles]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ProfileError(
            f"{path}: profiles: two profiles share the name {short_repr(sorted(dup)[0])}; names must be unique"
        )
    return Suite(spec, path, tuple(profiles), overrides, plant_overlay)


#: set in a worker process once SIGINT or SIGTERM reached it: it starts no further run
_STOPPING = False
#: whether a worker is inside a case (a signal then stops the run, whose record ends ABORTED) or idle
_IN_JOB = False


def _worker_init() -> None:
    """In each worker: SIGINT and SIGTERM stop the run under way (its record ends ABORTED) and any later one; an
    idle worker has nothing to save and simply exits."""

    def stop(signum, frame):
        global _STOPPING
        _STOPPING = True
        if not _IN_JOB:
            os._exit(128 + signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)


def _row(profile: str, controller: str, outcome: str, reason: str, out_dir: str, t0: float) -> dict[str, Any]:
    return {
        "profile": profile,
        "controller": controller,
        "outcome": outcome,
        "reason": reason,
        "metrics": {},
        "measurements": [],
        "loop": {},
        "out_dir": out_dir,
        "wall_s": time.perf_counter() - t0,
    }


def _job(
    profile_path: str,
    overrides: tuple[str, ...],
    controller: str,
    seed: Optional[int],
    out_dir: str,
    rerun: str = "save",
    overwrite: bool = False,
    plant_overlay: PlantOverlay | None = None,
) -> dict[str, Any]:
    """Run one case (in a worker or in-process) and return its summary row; never raises."""
    global _IN_JOB
    _IN_JOB = True
    try:
        return _case(profile_path, overrides, controller, seed, out_dir, rerun, overwrite, plant_overlay)
    finally:
        _IN_JOB = False


def _case(profile_path, overrides, controller, seed, out_dir, rerun, overwrite, plant_overlay=None) -> dict[str, Any]:
    global _STOPPING
    t0 = time.perf_counter()
    name = Path(profile_path).stem
    if _STOPPING:
        return _row(name, controller, "ABORTED", "interrupted before the run started", out_dir, t0)
    try:
        prof = load_profile(profile_path, overrides, plant_overlay=plant_overlay)
        res = run(
            RunRequest(prof, controller=controller, seed=seed, out_dir=Path(out_dir), rerun=rerun, overwrite=overwrite)
        )
    except KeyboardInterrupt:
        _STOPPING = True
        return _row(name, controller, "ABORTED", "interrupted before the run started", out_dir, t0)
    except Exception as e:  # noqa: BLE001 - one case must not stop the suite
        return _row(name, controller, "ERROR", f"{type(e).__name__}: {e}", out_dir, t0)
    if res.held_signals or res.outcome == "ABORTED":
        _STOPPING = True
    rec = res.record
    row = _row(prof.name, controller, res.outcome, res.reason, str(res.out_dir), t0)
    row.update(
        metrics=rec.get("metrics", {}),
        measurements=rec.get("measurements", []),
        loop=rec.get("loop", {}),
        held_signals=res.held_signals,
    )
    return row


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """In the suite's own process, SIGTERM means what Ctrl-C means: KeyboardInterrupt (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        raise KeyboardInterrupt

    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _run_in_workers(
    args: list[tuple],
    jobs: int,
    on_row: Callable[[dict], None],
    grace_s: float = 60.0,
    fn: Callable[..., dict] = _job,
) -> bool:
    """Run the cases (``fn(*a)`` for each ``a`` of ``args``; the suite's :func:`_job` unless another job wraps it)
    in ``jobs`` worker processes the suite owns; returns True if interrupted.

    On Ctrl-C or SIGTERM: queued cases are cancelled, the signal is passed on to every worker (its run ends ABORTED
    with a complete record), the workers are awaited for up to ``grace_s`` and then killed — none outlives the suite.
    """
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init)
    futures = [pool.submit(fn, *a) for a in args]
    interrupted = False
    try:
        with _stop_on_signals():
            for fut in cf.as_completed(futures):
                on_row(fut.result())
    except KeyboardInterrupt:
        interrupted = True
    except BrokenProcessPool as e:
        interrupted = True
        print(f"rig: suite: a worker process died ({e}); the runs it held end without a summary row", file=sys.stderr)
    if interrupted:
        with held():  # the shutdown below must not itself be cut short
            for f in futures:
                f.cancel()
            workers = mp.active_children()  # the pool's processes, started (or still starting) by this one
            for w in workers:
                with contextlib.suppress(ProcessLookupError, OSError):
                    os.kill(w.pid, signal.SIGTERM)
            done, _ = cf.wait([f for f in futures if not f.cancelled()], timeout=grace_s)
            for f in done:
                if not f.cancelled() and f.exception() is None:
                    on_row(f.result())
            for w in mp.active_children():  # whatever did not stop in time
                w.kill()
                w.join(5)
    pool.shutdown(wait=True, cancel_futures=True)
    return interrupted


def run_suite(
    suite: Suite,
    controllers: list[str],
    out_dir: Path,
    jobs: int = 1,
    seed: Optional[int] = None,
    progress: bool = True,
    rerun: str = "save",
    overwrite: bool = False,
) -> dict[str, Any]:
    """Run every profile × controller; write ``summary.json``, ``summary.md`` (and, for the paper's cases,
    ``table3.md`` and figures) into ``out_dir``. Ctrl-C or SIGTERM stops it with a summary of what finished."""
    global _STOPPING
    out_dir = Path(out_dir)
    overrides = suite.overrides
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = [(p, c) for p in suite.profiles for c in controllers]
    rows: list[dict] = []
    t0 = time.perf_counter()
    started = records.utc_now()
    bar = tqdm(
        total=len(cases),
        desc=f"suite {suite.spec.name}",
        unit="run",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
    )

    def on_row(row: dict) -> None:
        rows.append(row)
        bar.set_postfix_str(f"{row['profile']} × {row['controller']}: {row['outcome']}")
        bar.update(1)

    args = [
        (p.source, overrides, c, seed, str(out_dir / f"{p.name}_{c}"), rerun, overwrite, suite.plant_overlay)
        for p, c in cases
    ]
    _STOPPING = False
    try:
        if jobs <= 1:
            interrupted = False
            with _stop_on_signals():
                for a in args:
                    try:
                        row = _job(*a)
                    except KeyboardInterrupt:  # between two runs
                        interrupted = True
                        break
                    on_row(row)
                    if _STOPPING:
                        interrupted = True
                        break
        else:
            interrupted = _run_in_workers(args, jobs, on_row)
    finally:
        bar.close()
    order = {(p.name, c): i for i, (p, c) in enumerate(cases)}
    rows.sort(key=lambda r: order.get((r["profile"], r["controller"]), len(order)))
    summary = {
        "suite": suite.spec.name,
        "source": str(suite.source),
        "controllers": controllers,
        "seed": seed,
        "overrides": list(overrides),
        "started_utc": started,
        "wall_s": time.perf_counter() - t0,
        "interrupted": interrupted,
        "cases_planned": len(cases),
        "counts": {k: sum(1 for r in rows if r["outcome"] == k) for k in ("PASS", "FAIL", "ERROR", "ABORTED")},
        "runs": rows,
    }
    summary["report"] = [str(p.name) for p in write_paper_report(summary, out_dir)]
    records.write_json(out_dir / SUMMARY_JSON, summary)
    records.write_text(out_dir / SUMMARY_MD, summary_markdown(summary))
    return summary


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4f}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def table_rows(summary: dict) -> tuple[list[str], list[list[str]]]:
    head = ["profile", "controller", "outcome", *TABLE_METRICS, "speed ×"]
    body = []
    for r in summary["runs"]:
        m = r.get("metrics", {})
        body.append(
            [
                r["profile"],
                r["controller"],
                r["outcome"],
                *[_fmt(m.get(k)) for k in TABLE_METRICS],
                _fmt(r.get("loop", {}).get("speed_factor")),
            ]
        )
    return head, body


def summary_table(summary: dict) -> str:
    """The results as a plain-text table for the terminal."""
    head, body = table_rows(summary)
    return tabulate(body, headers=head, tablefmt="simple", disable_numparse=True)


def summary_markdown(summary: dict) -> str:
    head, body = table_rows(summary)
    c = summary["counts"]
    lines = [
        f"# Suite `{summary['suite']}`",
        "",
        f"{len(summary['runs'])} of {summary['cases_planned']} runs: {c['PASS']} PASS, {c['FAIL']} FAIL, "
        f"{c['ERROR']} ERROR, {c['ABORTED']} ABORTED"
        + (" — interrupted" if summary["interrupted"] else "")
        + f"; {summary['wall_s']:.1f} s wall.",
        "",
        "Metrics over the profile's window (docs/experiments.md#metrics): s1 from the measured position; `true_` "
        "from the "
        "simulated true position.",
        "",
        tabulate(body, headers=head, tablefmt="github", disable_numparse=True),
        "",
    ]
    bad = [r for r in summary["runs"] if r["outcome"] != "PASS"]
    if bad:
        lines += ["## Not passed", ""]
        lines += [f"- `{r['profile']}` × `{r['controller']}`: **{r['outcome']}** — {r['reason']}" for r in bad]
        lines.append("")
    return "\n".join(lines)


def write_junit(summary: dict, path: Path) -> None:
    """JUnit XML: one testcase per run (classname = profile, name = controller)."""
    runs = summary["runs"]
    c = summary["counts"]
    suite = ET.Element(
        "testsuite",
        name=f"rig.{summary['suite']}",
        tests=str(len(runs)),
        failures=str(c["FAIL"]),
        errors=str(c["ERROR"] + c["ABORTED"]),
        time=f"{summary['wall_s']:.3f}",
    )
    for r in runs:
        case = ET.SubElement(
            suite, "testcase", classname=r["profile"], name=r["controller"], time=f"{r.get('wall_s', 0.0):.3f}"
        )
        if r["outcome"] == "FAIL":
            ET.SubElement(case, "failure", message=r["reason"]).text = r["reason"]
        elif r["outcome"] in ("ERROR", "ABORTED"):
            ET.SubElement(case, "error", message=f"{r['outcome']}: {r['reason']}").text = r["reason"]
        ET.SubElement(case, "system-out").text = f"record: {r['out_dir']}"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(suite).write(path, encoding="utf-8", xml_declaration=True)


def suite_exit_status(summary: dict) -> int:
    c = summary["counts"]
    if c["ERROR"] or c["ABORTED"] or summary["interrupted"]:
        return 3
    if c["FAIL"]:
        return 1
    return 0
