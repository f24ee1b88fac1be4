"""``rig report DIR``: one self-contained ``report.html`` for a run, a suite or a campaign — a page a manager can
read and a CI can archive: the verdicts, Table 3 where it applies, the figures embedded as data URIs, the resolved
profile, the backend (station), the versions and the commit. No network resource: no script, font or stylesheet is
fetched, so the page renders the same offline, in a mail client or years later.

The Markdown the batch commands already write (``summary.md``, ``table3.md``) is rendered with Python-Markdown
rather than re-tabulated here, so the page and the files say the same thing.
"""

from __future__ import annotations

import base64
import html as htmllib
import json
import os
import re
from pathlib import Path
from typing import Any

import jinja2
import markdown
import yaml
from markupsafe import Markup

from rig.core.errors import InputError
from rig.core.formats import fmt_number
from rig.core.uut import UUT_KEYS, daq_words, uut_of, uut_words
from rig.record import files as records
from rig.record.read import RunDir, open_run
from rig.record.schema import Outcome
from rig.record.timing import timing_tail, timing_verdict_text
from rig.record.units import unit_of

REPORT_HTML = "report.html"

_CSS = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto; max-width: 72em;
       padding: 0 1.5em; color: #1b1f23; }
h1 { font-size: 1.6em; margin-bottom: .2em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: .6em 0 1.2em; } th, td { border: 1px solid #ccc; padding: .25em .6em; }
th { background: #f3f4f6; text-align: left; } td { font-variant-numeric: tabular-nums; }
.PASS { color: #116329; font-weight: 600; } .FAIL { color: #b35900; font-weight: 600; }
.ERROR, .ABORTED, .RUNNING { color: #b00020; font-weight: 600; }
.verdict { font-size: 1.3em; margin: .3em 0 1em; } .meta { color: #57606a; }
.damaged { color: #b00020; font-weight: 600; border-left: 4px solid #b00020; padding: .4em .8em; }
img { max-width: 100%; border: 1px solid #eee; margin: .4em 0; }
pre { background: #f6f8fa; padding: .8em; overflow-x: auto; font-size: 12px; }
footer { margin-top: 3em; color: #57606a; font-size: 12px; }
"""


#: the links a rendered summary may keep: the web, mail, an anchor or a path (no ``javascript:`` or ``data:``)
_SAFE_URL = re.compile(r"^(?:https?:|mailto:|#|[^:/?#]*(?:[/?#]|$))", re.IGNORECASE)


def _md(text: str) -> Markup:
    # the batch commands' own Markdown: a tag in it (a profile's description, say) is shown as text, and a link a
    # user's words made ([x](javascript:…) in a --dut) keeps its text but not its target
    html = markdown.markdown(text.replace("<", "&lt;"), extensions=["tables", "fenced_code"], output_format="html")
    html = re.sub(
        r'\b(href|src)="([^"]*)"',
        lambda m: m.group(0) if _SAFE_URL.match(htmllib.unescape(m.group(2)).strip()) else f'{m.group(1)}="#"',
        html,
    )
    return Markup(html)  # noqa: S704 - Markdown's own output: its tags escaped, its links checked above


def _data_uri(png: bytes) -> str:
    return f"data:image/png;base64,{base64.b64encode(png).decode('ascii')}"


def _render(template: str, **context: Any) -> str:
    """A page from ``templates/`` (Jinja2, HTML autoescaped: a value is text unless it is :class:`Markup`)."""
    global _ENV
    if _ENV is None:
        _ENV = jinja2.Environment(
            loader=jinja2.FileSystemLoader(Path(__file__).resolve().parent / "templates"),
            autoescape=True,
            undefined=jinja2.StrictUndefined,
            trim_blocks=True,
            lstrip_blocks=True,
        )
    return _ENV.get_template(template).render(css=Markup(_CSS), **context)  # noqa: S704 - the rig's own stylesheet


_ENV: jinja2.Environment | None = None


def _footer(versions: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in versions.items() if not isinstance(v, (dict, list)))


def _version_rows(versions: dict[str, Any]) -> list[list[Any]]:
    rows = [[k, v] for k, v in versions.items() if not isinstance(v, (dict, list))]
    git = versions.get("git")
    if isinstance(git, dict):
        rows.append(["commit", f"{git.get('commit', '')}{' (dirty)' if git.get('dirty') else ''}"])
    return rows


def _value(v: Any) -> str:
    return fmt_number(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else ("" if v is None else str(v))


#: the loop section's keys in words (the record keeps the keys; the page reads as a sentence would)
LOOP_LABELS = {
    "ticks": "ticks run", "ticks_planned": "ticks planned", "period_s": "period", "rate_hz": "rate",
    "wall_s": "wall time of the loop", "cpu_s": "CPU time of the loop", "speed_factor": "speed (× real time)",
    "missed": "missed ticks", "late_p50_us": "lateness p50", "late_p99_us": "lateness p99",
    "late_p999_us": "lateness p99.9", "late_max_us": "lateness, worst tick", "work_p50_us": "work per tick p50",
    "work_p99_us": "work per tick p99", "work_max_us": "work per tick, worst", "engine": "loop that ran",
    "engine_why": "why not the compiled loop", "work_timing": "work timed",
    "late_over_50us": "ticks later than 50 µs", "late_over_200us": "ticks later than 200 µs",
    "late_over_period": "ticks later than a period",
}  # fmt: skip
_LOOP_UNITS = {"speed_factor": "×", "rate_hz": "Hz", "missed": "ticks", "ticks": "ticks", "ticks_planned": "ticks"}

#: what each file a run leaves is, for the page's list of them
FILE_WORDS = {
    "record.json": "the record: verdict, profile, backend, metrics, loop, events",
    "signals.parquet": "every tick's signals, units in the field metadata",
    "timing.parquet": "every tick's lateness and work",
    "controller_state.json": "the learned state, for --warm-start",
    "run.rrd": "the Rerun recording (rig view)",
    "plot.png": "rig plot's figure",
    "bus.log": "the CAN bus log (candump)",
    "bus.mf4": "the CAN bus log (ASAM MDF 4)",
}


def _unit(name: str) -> str:
    u = unit_of(name)
    return {"us": "µs", "um": "µm", "1": ""}.get(u, u)


def _files(directory: Path, href_base: Path) -> list[dict[str, str]]:
    """The run's files beside its record (not the page itself), with links relative to ``href_base``."""
    out = []
    for f in sorted(directory.iterdir()):
        if not f.is_file() or f.name == REPORT_HTML:
            continue
        size = f.stat().st_size
        words = FILE_WORDS.get(f.name, "")
        out.append({
            "name": f.name,
            "href": Path(os.path.relpath(f, href_base)).as_posix(),
            "what": words,
            "size": f"{size / 1e6:.1f} MB" if size >= 1e5 else f"{size / 1e3:.1f} kB",
        })  # fmt: skip
    return out


def _run_png(run: RunDir) -> bytes | None:
    """The run's signal figure as PNG bytes (None without signals); raises InputError (through
    :meth:`RunDir.signals`) for signals it cannot draw."""
    if not run.has_signals():
        return None
    import tempfile

    from rig.analysis.plots import run_figure

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "run.png"
        run_figure([run], path, dpi=80, title=run.label)
        return path.read_bytes()


def _expects_signals(run: RunDir) -> bool:
    """Whether the run should have a ``signals.parquet``: it had ticks, lists the file, or left a journal or a
    RUNNING record (only a run that ended before its first tick has none to have)."""
    rec = run.record
    ticks = rec.loop.get("ticks")
    return (
        (isinstance(ticks, int) and ticks > 0)
        or records.SIGNALS_FILE in rec.artifacts
        or rec.outcome == Outcome.RUNNING
        or (run.path / records.JOURNAL_FILE).is_file()
    )


def signals_problem(run: RunDir, read: bool = True) -> str | None:
    """What is wrong with the run's ``signals.parquet``, one line that names it: missing although the run should
    have one (deleted, or never written: with what gets it back), or not a readable Parquet file (truncated,
    overwritten). None when it reads — all of it, or with ``read`` False its footer only, as a suite's figures
    check it (:meth:`RunDir.has_signals`) — or when the run ended before its first tick."""
    path = run.path / records.SIGNALS_FILE
    if not path.is_file() and not _expects_signals(run):
        return None
    try:
        if read or not path.is_file():
            run.signals()
        else:
            import pyarrow.parquet as pq

            try:
                pq.read_metadata(path)
            except Exception as e:  # noqa: BLE001 - pyarrow raises assorted types on a damaged file
                raise InputError(f"{path}: not a readable Parquet file ({' '.join(str(e).split())[:160]})") from None
    except InputError as e:
        return str(e)
    return None


def _signals_section(run: RunDir) -> tuple[dict[str, Any], str | None]:
    """The page's Signals section — the figure, or a note where it would be saying why there is none — and the
    problem with the run's signals (:func:`signals_problem`), None when there is none."""
    problem = signals_problem(run)
    if problem is None:
        try:
            png = _run_png(run)
        except InputError as e:  # it reads, but lacks what the figure draws (a column)
            problem = str(e)
        else:
            if png is not None:
                return {"figure": _data_uri(png), "signals_damaged": False, "signals_note": ""}, None
            rec = run.record
            why = f"the run has no tick to draw (it ended {rec.outcome} before its first tick: {rec.outcome_reason})"
            return {"figure": None, "signals_damaged": False, "signals_note": why}, None
    return {"figure": None, "signals_damaged": True, "signals_note": problem}, problem


def _timing_section(timing: dict[str, Any], loop: dict[str, Any]) -> dict[str, Any]:
    """A real-time run's timing: the budget's verdict, the tail in words and the ticks by lateness."""
    hist = timing.get("late_histogram") or {}
    edges, counts = hist.get("edges_us") or [], hist.get("counts") or []
    rows = [
        [f"{lo:g} – {edges[i + 1]:g}" if i + 1 < len(edges) else f"≥ {lo:g}", n]
        for i, (lo, n) in enumerate(zip(edges, counts, strict=False))
    ]
    return {
        "cls": "PASS" if timing.get("within_budget") else "ERROR",
        "verdict": timing_verdict_text(timing),
        "tail": timing_tail(loop) if loop.get("late_max_us") is not None else "",
        "rows": rows,
    }


def run_report(run: RunDir, up: dict[str, str] | None = None) -> tuple[str, list[str]]:
    """The page of one run — verdict, unit under test, criteria and metrics with their units, timing, loop, events,
    the backend's counters, figure, files, profile, backend, versions — and the problems it notes on it (a damaged
    ``signals.parquet``: :func:`signals_problem`). ``up``: the batch page it belongs to (``href``, ``label``)."""
    rec = run.record
    uut = uut_of(run.raw)
    uut_rows = None
    if uut is not None:
        uut_rows = [["DUT" if k == "dut" else k, uut[k] or "not given"] for k in UUT_KEYS]
        daq = daq_words(run.raw)
        if daq is not None:
            uut_rows.append(["DAQ", daq])
    counts = rec.backend.get("counts") if isinstance(rec.backend.get("counts"), dict) else None
    signals, problem = _signals_section(run)
    page = _render(
        "run.html.j2",
        title=f"{rec.outcome} · {run.label} · rig report",
        footer=_footer(rec.versions),
        label=run.label,
        outcome=str(rec.outcome),
        reason=rec.outcome_reason,
        path=str(run.path),
        started=rec.started_utc,
        ended=rec.ended_utc,
        pacing="real time" if rec.realtime else "lockstep",
        backend_name=run.backend_name,
        up=up,
        uut_rows=uut_rows,
        uut_note=uut_words(None),
        criteria=[
            [m.name, _value(m.value), _unit(m.name or ""), _value(m.min), _value(m.max), m.outcome]
            for m in rec.measurements
        ],
        metrics=[[k, _value(v), _unit(k)] for k, v in rec.metrics.items()],
        timing=_timing_section(rec.timing, rec.loop) if rec.timing else None,
        loop=[[LOOP_LABELS.get(k, k), _value(v), _LOOP_UNITS.get(k, _unit(k))] for k, v in rec.loop.items()],
        events=[["–" if e.t_s is None else f"{e.t_s:.3f}", e.state, e.message] for e in rec.events],
        counters=[[k, _value(v)] for k, v in counts.items()] if counts else None,
        counters_note="the backend counts no frames (a simulated plant in this process)"
        if run.backend_name == "sim"
        else "none recorded",
        files=_files(run.path, run.path),
        profile_yaml=yaml.safe_dump(run.loaded_profile, sort_keys=False, allow_unicode=True),
        backend_yaml=yaml.safe_dump(
            {k: v for k, v in rec.backend.items() if k != "counts"}, sort_keys=False, allow_unicode=True
        ),
        version_rows=_version_rows(rec.versions),
        **signals,
    )
    return page, [problem] if problem else []


def _figures(directory: Path) -> list[dict[str, str]]:
    return [{"alt": p.stem, "src": _data_uri(p.read_bytes())} for p in sorted(directory.glob("*.png"))]


def _first_versions(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The versions of the first run whose record opens (a batch's runs share them)."""
    for r in runs:
        try:
            return open_run(r["out_dir"]).record.versions
        except (InputError, KeyError, OSError):
            continue
    return {}


def _damaged_signals(runs: list[dict[str, Any]]) -> list[str]:
    """The problems of the batch's runs' signals (:func:`signals_problem`, footer only: what decides whether a
    suite's figure draws a run); a run whose record does not open is not a signals problem."""
    problems = []
    for r in runs:
        try:
            run = open_run(r["out_dir"])
        except (InputError, KeyError, TypeError, OSError):
            continue
        problem = signals_problem(run, read=False)
        if problem:
            problems.append(problem)
    return problems


def _run_dir(directory: Path, out_dir: Any) -> Path | None:
    """Where a batch's run is now: as its summary names it, unless the batch directory was moved or copied (or the
    summary names it relative to where the batch ran): then the directory of that name inside the batch's."""
    if not isinstance(out_dir, str) or not out_dir:
        return None
    named = Path(out_dir)
    inside = directory / named.name
    if (inside / "record.json").is_file() and not named.resolve().is_relative_to(directory.resolve()):
        return inside  # a copy or a move of the batch: its own runs, not the originals'
    return named if named.is_absolute() or (named / "record.json").is_file() else inside


def _run_rows(
    directory: Path, runs: list[dict[str, Any]], label: str, page: Path
) -> tuple[list[dict[str, Any]], list[Path]]:
    """The batch's runs as rows of its ``page``, each run's own page written beside its record (linked from the
    row, and back to ``page``), every link relative to ``page``; returns the rows and the pages written. A run whose
    record does not open, or whose directory cannot take its page, gets a row without a link to one."""
    rows, pages = [], []
    here = page.parent
    for r in runs:
        row = {k: r.get(k, "") for k in ("profile", "controller", "seed", "outcome", "reason")}
        row["page"], row["files"] = None, []
        run_dir = _run_dir(directory, r.get("out_dir"))
        try:
            run = open_run(run_dir) if run_dir is not None else None
        except (InputError, TypeError, OSError):
            run = None
        if run is not None:
            row["files"] = [f for f in _files(run.path, here) if f["name"] in ("record.json", "signals.parquet",
                                                                              "plot.png", "run.rrd")]  # fmt: skip
            run_page = run.path / REPORT_HTML
            html_text, _ = run_report(
                run, up={"href": Path(os.path.relpath(page, run.path)).as_posix(), "label": label}
            )
            try:
                run_page.write_text(html_text, encoding="utf-8")
            except OSError:  # a read-only run: the row keeps its links to the files
                pass
            else:
                pages.append(run_page)
                row["page"] = Path(os.path.relpath(run_page, here)).as_posix()
        rows.append(row)
    return rows, pages


def batch_report(
    directory: Path, summary: dict[str, Any], kind: str, page_path: Path | None = None
) -> tuple[str, list[str]]:
    """The page of a suite or a campaign — its ``summary.md`` (and ``table3.md``) rendered, a row per run linking to
    that run's own page (written beside its record), its figures embedded — and the problems it notes on it: runs
    whose ``signals.parquet`` is damaged (a campaign keeps no run's). ``page_path``: where the page goes (default
    ``DIRECTORY/report.html``), which its links are relative to."""
    name = summary.get(kind, directory.name)
    runs = summary.get("runs") or []
    runs = runs if isinstance(runs, list) else []
    rows, _ = _run_rows(directory, runs, f"{kind} {name}", page_path or directory / REPORT_HTML)
    problems = _damaged_signals(runs)
    versions = _first_versions(runs) if runs else {}
    counts = c if isinstance(c := summary.get("counts"), dict) else {}
    worst = next((o for o in ("ERROR", "ABORTED", "FAIL") if counts.get(o)), "PASS" if counts else "")
    page = _render(
        "batch.html.j2",
        title=f"{worst + ' · ' if worst else ''}{kind} {name} · rig report",
        footer=_footer(versions),
        heading=None if (directory / "summary.md").is_file() else f"{kind.capitalize()} {name}",
        path=str(directory),
        started=summary.get("started_utc"),
        summaries=[_md((directory / f).read_text()) for f in ("summary.md", "table3.md") if (directory / f).is_file()],
        runs=rows,
        damaged=problems,
        damaged_whose=f"{len(problems)} run's" if len(problems) == 1 else f"{len(problems)} runs'",
        signals_file=records.SIGNALS_FILE,
        figures=_figures(directory),
        version_rows=_version_rows(versions) if versions else None,
    )
    return page, problems


def build_report(directory: Path | str, page_path: Path | None = None) -> tuple[str, list[str]]:
    """The report page of ``directory`` (a run, a suite or a campaign) and the problems noted on it (one line each:
    a damaged ``signals.parquet``); raises :class:`InputError` when it is none of them. ``page_path``: where it goes
    (a batch page's links are relative to it)."""
    directory = Path(directory)
    if (directory / "record.json").is_file():
        return run_report(open_run(directory))
    summary_path = directory / "summary.json"
    if summary_path.is_file():
        try:
            summary = json.loads(summary_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise InputError(f"{summary_path}: not valid JSON ({e})") from None
        for kind in ("suite", "campaign"):
            if isinstance(summary, dict) and kind in summary:
                return batch_report(directory, summary, kind, page_path)
        raise InputError(f"{summary_path}: neither a suite's nor a campaign's summary (no 'suite' or 'campaign' key)")
    raise InputError(f"{directory}: not a run, suite or campaign directory (no record.json or summary.json)")


def write_report(directory: Path | str, out: Path | str | None = None) -> tuple[Path, list[str]]:
    """Write the report of ``directory`` to ``out`` (default ``DIRECTORY/report.html``); returns its path and the
    problems noted on it (:func:`build_report`)."""
    path = Path(out) if out is not None else Path(directory) / REPORT_HTML
    page, problems = build_report(directory, path)
    path.write_text(page, encoding="utf-8")
    return path, problems


#: Chromium's names on Debian, Ubuntu and elsewhere; RIG_CHROMIUM overrides
_CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """The path of a Chromium to render with (``$RIG_CHROMIUM``, else the first on PATH), or None."""
    import os
    import shutil

    given = os.environ.get("RIG_CHROMIUM")
    if given:
        return shutil.which(given)
    return next((p for p in map(shutil.which, _CHROMIUM_NAMES) if p), None)


def headless_chromium(
    page: Path, *, pdf: Path | None = None, png: Path | None = None, timeout_s: float = 120.0
) -> None:
    """Render ``page`` with headless Chromium into ``pdf`` and/or ``png`` (a 1280 px wide screenshot); raises
    :class:`InputError` without a Chromium, and :class:`RuntimeError` when it fails or writes nothing. Chromium runs
    with a profile of its own in a temporary directory, no sandbox (root in a container has none), no GPU and no
    network use beyond the file."""
    import subprocess
    import tempfile

    exe = find_chromium()
    if exe is None:
        raise InputError("no Chromium found (apt install chromium, or set RIG_CHROMIUM to its path)")
    for out, flags in ((pdf, ["--no-pdf-header-footer", f"--print-to-pdf={pdf}"]),
                       (png, ["--window-size=1280,2000", "--hide-scrollbars", f"--screenshot={png}"])):  # fmt: skip
        if out is None:
            continue
        out.unlink(missing_ok=True)
        with tempfile.TemporaryDirectory() as profile_dir:
            cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                   "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
                   f"--user-data-dir={profile_dir}", *flags, page.resolve().as_uri()]  # fmt: skip
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
        if not out.is_file() or out.stat().st_size == 0:
            tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
            raise RuntimeError(f"chromium wrote no {out.name} (exit {p.returncode}): {tail}")
