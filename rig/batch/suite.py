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

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Optional

from pydantic import Field
from tabulate import tabulate

from rig.batch.jobs import suite_job
from rig.batch.pool import run_jobs
from rig.batch.progress import progress_bar
from rig.batch.table3 import write_paper_report
from rig.core.errors import InputError, ProfileError
from rig.core.formats import count_of, fmt_number, runs_line
from rig.core.naming import safe_name
from rig.core.selection import keyword_matcher, run_names
from rig.core.uut import uut_of, uut_words
from rig.core.yamlio import short_repr
from rig.profile.load import Profile, load_profile
from rig.profile.models import StrictModel
from rig.profile.overlays import PlantOverlay
from rig.profile.specfile import check_controllers, file_in_spec, load_spec
from rig.record import files as records
from rig.record.junit import JUnitCase, junit_document, uut_properties, write_junit_file
from rig.record.schema import ENDED, Outcome, counts_exit_status, exit_status
from rig.run.interrupts import first_signal_since, held, signals_seen
from rig.run.plan import resolve_uut

#: what ``--maxfail`` counts, as pytest does: failures and errors
NOT_PASSED = (Outcome.FAIL, Outcome.ERROR)

SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
TABLE_METRICS = ("s1rms_mm", "s1m_mm", "s1r_pct", "true_s1rms_mm", "convergence_s")


class SuiteSpec(StrictModel):
    schema_version: Literal[1]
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
    spec, _ = load_spec(path, SuiteSpec)
    check_controllers(path, "controllers", spec.controllers)
    overrides = tuple(spec.overrides) + tuple(overrides)
    profiles = []
    for i, rel in enumerate(spec.profiles):
        p = file_in_spec(path, f"profiles.{i}", rel)
        profiles.append(load_profile(p, overrides, plant_overlay=plant_overlay))
    names = [p.name for p in profiles]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ProfileError(
            f"{path}: profiles: two profiles share the name {short_repr(sorted(dup)[0])}; names must be unique"
        )
    return Suite(spec, path, tuple(profiles), overrides, plant_overlay)


def case_args(
    suite: Suite, profile: Profile, controller: str, out_dir: Path, seed: Optional[int], rerun: str, overwrite: bool,
    run_options: Optional[dict[str, Any]] = None,
) -> tuple:  # fmt: skip
    """The arguments of :func:`~rig.batch.jobs.suite_job` for one case, whose run goes to ``out_dir/PROFILE_CTL``."""
    run_dir = out_dir / f"{profile.name}_{safe_name(controller)}"
    return (profile.source, suite.overrides, controller, seed, str(run_dir), rerun, overwrite, suite.plant_overlay,
            run_options)  # fmt: skip


def run_suite(
    suite: Suite,
    controllers: list[str],
    out_dir: Path,
    jobs: int = 1,
    seed: Optional[int] = None,
    progress: bool = True,
    rerun: str = "save",
    overwrite: bool = False,
    junit: Optional[Path] = None,
    run_options: Optional[dict[str, Any]] = None,
    select: Optional[str] = None,
    maxfail: Optional[int] = None,
    junit_properties: bool = False,
) -> dict[str, Any]:
    """Run every profile × controller; write ``summary.json``, ``summary.md`` and the ``junit`` file, then (for the
    paper's cases) ``table3.md`` and figures into ``out_dir``. Ctrl-C or SIGTERM stops it with a summary of what
    finished. A report stage that fails (a figure) is listed in ``report_errors``; it never costs the summaries.
    ``run_options``: where every run goes (a station, CAN options, real time: :func:`~rig.batch.jobs.execute`).
    ``select``: a ``-k`` expression (:mod:`rig.core.selection`), the runs it leaves out are deselected (not planned);
    ``maxfail``: no run starts after that many runs did not pass (FAIL or ERROR); those are listed as not run.
    Raises InputError for an expression that does not parse or selects nothing, before anything is written."""
    out_dir = Path(out_dir)
    cases, deselected = selected_cases(suite, controllers, select, maxfail)
    mark = signals_seen()
    # from the moment the suite's directory exists until its summaries are written a signal is noted (and acted on
    # at the next run's start, or after the runs): it cannot cost the summaries
    with held() as late:
        out_dir.mkdir(parents=True, exist_ok=True)
        rows: list[dict] = []
        t0 = time.perf_counter()
        started = records.utc_now()
        bar = progress_bar(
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

        args = [case_args(suite, p, c, out_dir, seed, rerun, overwrite, run_options) for p, c in cases]

        def failed_enough() -> bool:
            return maxfail is not None and sum(r["outcome"] in NOT_PASSED for r in rows) >= maxfail

        try:
            interrupted = run_jobs(suite_job, args, jobs, on_row, should_stop=failed_enough if maxfail else None)
        finally:
            bar.close()
        by = first_signal_since(mark) if interrupted else None  # None: a worker died
        summary = _summary(suite, controllers, seed, started, t0, cases, rows, interrupted, by, run_options)
        stopped = not interrupted and failed_enough() and len(rows) < len(cases)
        summary["selection"] = {"k": select, "deselected": len(deselected), "deselected_runs": deselected}
        summary["selection"]["maxfail"] = maxfail
        summary["selection"]["stopped_at_maxfail"] = stopped
        # before any figure: a figure that fails must not cost them
        _write_summaries(summary, out_dir, junit, junit_properties)
    if late and summary["interrupted_by"] is None:  # it came after every run had ended: the suite stops here
        summary["interrupted_by"] = first_signal_since(mark)
        _write_summaries(summary, out_dir, None)
    if summary["interrupted_by"] is not None and not interrupted:
        return summary  # stopped after its runs: no report
    # a signal while the report is drawn is noted too: the report is finished, and the summary then says the suite
    # was stopped after its runs (it raised half-way through a figure, the exit said 130 and the summary nothing)
    with held() as during_report:
        report, errors = write_paper_report(summary, out_dir)
    if during_report and summary["interrupted_by"] is None:
        summary["interrupted_by"] = first_signal_since(mark)
    if report or errors or during_report:
        summary["report"] = [str(p.name) for p in report]
        if errors:
            summary["report_errors"] = errors
        _write_summaries(summary, out_dir, junit, junit_properties)  # the JUnit again: now with its figures
    return summary


def selected_cases(
    suite: Suite, controllers: list[str], select: Optional[str] = None, maxfail: Optional[int] = None
) -> tuple[list[tuple[Profile, str]], list[list[str]]]:
    """The (profile, controller) runs ``-k select`` selects, in plan order, and the [profile, controller] it
    deselects; raises InputError for an expression that does not parse or selects nothing, and a ``maxfail`` < 1."""
    cases = [(p, c) for p in suite.profiles for c in controllers]
    deselected: list[list[str]] = []
    if select is not None:
        matches = keyword_matcher(select)
        deselected = [[p.name, c] for p, c in cases if not matches(run_names(p.name, c))]
        cases = [(p, c) for p, c in cases if matches(run_names(p.name, c))]
        if not cases:
            shown = ", ".join(f"{p}[{c}]" for p, c in deselected[:4]) + (", …" if len(deselected) > 4 else "")
            raise InputError(f"-k {select!r}: selects none of the suite's {len(deselected)} runs ({shown})")
    if maxfail is not None and maxfail < 1:
        raise InputError(f"--maxfail: must be >= 1, got {maxfail}")
    return cases, deselected


def _summary(
    suite: Suite,
    controllers: list[str],
    seed: Optional[int],
    started: str,
    t0: float,
    cases: list,
    rows: list[dict],
    interrupted: bool,
    interrupted_by: Optional[str],
    run_options: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:
    """The suite's summary of ``rows`` (sorted into the order of ``cases``)."""
    order = {(p.name, c): i for i, (p, c) in enumerate(cases)}
    rows.sort(key=lambda r: order.get((r["profile"], r["controller"]), len(order)))
    return {
        "suite": suite.spec.name,
        "source": str(suite.source),
        "controllers": controllers,
        "seed": seed,
        "overrides": list(suite.overrides),
        **_where(run_options),
        "uut": _uut(run_options),
        "started_utc": started,
        "wall_s": time.perf_counter() - t0,
        "interrupted": interrupted,
        "interrupted_by": interrupted_by,  # the signal that stopped the runs, or the suite after them
        "cases_planned": len(cases),
        "planned": [[p.name, c] for p, c in cases],
        # the metric windows in force (after the overrides): table3.md says which, never the paper's 12 s by rote
        "metric_windows_s": sorted({float(p.spec.metrics.window_s) for p, _ in cases}),
        "counts": {k: sum(1 for r in rows if r["outcome"] == k) for k in ENDED},
        "runs": rows,
        "report": [],
    }


def _write_summaries(summary: dict, out_dir: Path, junit: Optional[Path], junit_properties: bool = False) -> None:
    records.write_json(out_dir / SUMMARY_JSON, summary)
    records.write_text(out_dir / SUMMARY_MD, summary_markdown(summary))
    if junit is not None:
        write_junit(summary, junit, case_properties=junit_properties)


def _where(run_options: Optional[dict[str, Any]]) -> dict[str, Any]:
    """The summary's word on where the runs went: the station file and real time, when a command line chose them."""
    if not run_options:
        return {}
    st = run_options.get("station")
    return {"station": None if st is None else st.path, "realtime": bool(run_options.get("realtime"))}


def _uut(run_options: Optional[dict[str, Any]]) -> dict[str, Any]:
    """The suite's ``uut``: the DUT, operator and station every run of it was for (as each run's record has it)."""
    ro = run_options or {}
    return resolve_uut(ro.get("dut"), ro.get("operator"), ro.get("station"))


def table_rows(summary: dict) -> tuple[list[str], list[list[str]]]:
    """The table's head and rows: a run per row, its metrics, and its speed — or, when a run of the suite ran in
    real time, each run's worst tick (µs late), its ticks later than a period and its missed ticks."""
    realtime = any(r.get("loop", {}).get("late_over_period") is not None for r in summary["runs"])
    timing = ["worst late µs", "late > period", "missed"] if realtime else ["speed ×"]
    head = ["profile", "controller", "outcome", *TABLE_METRICS, *timing]
    body = []
    for r in summary["runs"]:
        m, lp = r.get("metrics", {}), r.get("loop", {})
        figures = [lp.get("late_max_us"), lp.get("late_over_period"), lp.get("missed")] if realtime else [
            lp.get("speed_factor")
        ]  # fmt: skip
        body.append(
            [r["profile"], r["controller"], r["outcome"], *[fmt_number(m.get(k)) for k in TABLE_METRICS],
             *[fmt_number(v) for v in figures]]
        )  # fmt: skip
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
        runs_line(len(summary["runs"]), summary["cases_planned"], c, of=" of ")
        + (" — interrupted" if summary["interrupted"] else "")
        + f"; {summary['wall_s']:.1f} s wall.",
        *_uut_lines(summary),
        *_selection_lines(summary),
        "",
        "Metrics over the profile's window (docs/experiments.md#metrics): s1 from the measured position; `true_` "
        "from the "
        "simulated true position.",
        "",
        tabulate(body, headers=head, tablefmt="github", disable_numparse=True),
        "",
    ]
    bad = [r for r in summary["runs"] if r["outcome"] != Outcome.PASS]
    if bad:
        lines += ["## Not passed", ""]
        lines += [f"- `{r['profile']}` × `{r['controller']}`: **{r['outcome']}** — {r['reason']}" for r in bad]
        lines.append("")
    if summary.get("report_errors"):
        lines += ["## Report stages that failed", ""]
        lines += [f"- {e['stage']}: {e['error']}" for e in summary["report_errors"]]
        lines.append("")
    return "\n".join(lines)


def _uut_lines(summary: dict) -> list[str]:
    """The unit under test, the operator and the station (nothing for a summary written before they were kept)."""
    uut = uut_of(summary)
    return [] if uut is None else ["", f"Unit under test: {uut_words(uut)}."]


def _selection_lines(summary: dict) -> list[str]:
    """What ``-k`` left out and where ``--maxfail`` stopped the suite (nothing when neither was given)."""
    sel = summary.get("selection") or {}
    lines = []
    if sel.get("k") is not None:
        lines.append(f"Selected with `-k {sel['k']}`: {count_of(sel['deselected'], 'run')} deselected.")
    if sel.get("stopped_at_maxfail"):
        done = {(r["profile"], r["controller"]) for r in summary["runs"]}
        left = [f"`{p}` × `{c}`" for p, c in summary["planned"] if (p, c) not in done]
        lines.append(f"Stopped at `--maxfail {sel['maxfail']}`; not run: {', '.join(left)}.")
    return ["", *lines] if lines else []


def write_junit(summary: dict, path: Path, case_properties: bool = False) -> None:
    """JUnit XML (:mod:`rig.record.junit`): one testcase per planned run, classname ``rig.SUITE.PROFILE``, name the
    controller; FAIL a failure, ERROR an error, a run an interrupt stopped or never started skipped; properties
    of the suite (seed, controllers, overrides, versions, commit, dut, operator, station) and of each run (outcome,
    record, seed, dut, operator, station, metrics)."""
    runs = {(r["profile"], r["controller"]): r for r in summary["runs"]}
    planned = [tuple(pc) for pc in summary.get("planned", [])] or list(runs)
    cases = []
    for profile, controller in planned:
        case = JUnitCase(f"rig.{summary['suite']}.{profile}", controller)
        r = runs.get((profile, controller))
        if r is None:
            sel = summary.get("selection") or {}
            case.skipped = (
                f"not run: --maxfail {sel['maxfail']} reached before this run started"
                if sel.get("stopped_at_maxfail")
                else "not run: the suite was interrupted before this run started"
            )
            cases.append(case)
            continue
        case.time_s = r.get("wall_s", 0.0)
        # the run's own seed: the suite's --seed when given, else its profile's (the suite's is None then)
        case.properties = {"outcome": r["outcome"], "record": r["out_dir"], "seed": r.get("seed", summary["seed"])}
        case.properties |= uut_properties(summary)
        case.properties |= {f"metric.{k}": v for k, v in sorted((r.get("metrics") or {}).items())}
        # the case's figures, as CI servers attach them (GitLab and Jenkins' attachments plugin: one line each)
        own = {f"fig_{profile}_{kind}.png" for kind in ("error", "tracking", "command")}
        figures = [f for f in summary.get("report", []) if f in own]
        suite_dir = Path(r["out_dir"]).parent
        case.system_out = "\n".join([f"record: {r['out_dir']}", *(f"[[ATTACHMENT|{suite_dir / f}]]" for f in figures)])
        if r["outcome"] == Outcome.FAIL:
            case.failure = r["reason"]
        elif r["outcome"] == Outcome.ERROR:
            case.error = r["reason"]
        elif r["outcome"] == Outcome.ABORTED:
            case.skipped = f"interrupted: {r['reason']}"
        cases.append(case)
    props = {"suite.source": summary["source"], "seed": summary["seed"]}
    props |= {"controllers": ",".join(summary["controllers"]), "overrides": " ".join(summary["overrides"])}
    props["interrupted"] = summary["interrupted"]
    props["interrupted_by"] = summary.get("interrupted_by")
    props |= uut_properties(summary)
    doc = junit_document(
        f"rig.{summary['suite']}", cases, time_s=summary["wall_s"], started_utc=summary.get("started_utc"),
        properties=props, case_properties=case_properties,
    )  # fmt: skip
    write_junit_file(path, doc)


def suite_exit_status(summary: dict) -> int:
    """The suite's exit status: the one table's rule for many runs (:func:`rig.record.schema.counts_exit_status`)."""
    status = counts_exit_status(summary["counts"], summary["interrupted"], summary.get("interrupted_by"))
    return max(status, exit_status(Outcome.ERROR)) if summary.get("report_errors") else status
