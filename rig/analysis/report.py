"""``rig report DIR``: one self-contained ``report.html`` for a run, a suite or a campaign — a page a manager can
read and a CI can archive: the verdicts, Table 3 where it applies, the figures embedded as data URIs, the resolved
profile, the backend (station), the versions and the commit. No network resource: no script, font or stylesheet is
fetched, so the page renders the same offline, in a mail client or years later.

The Markdown the batch commands already write (``summary.md``, ``table3.md``) is rendered with Python-Markdown
rather than re-tabulated here, so the page and the files say the same thing.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

import markdown
import yaml

from rig.core.errors import InputError
from rig.core.formats import fmt_number
from rig.core.uut import UUT_KEYS, daq_words, uut_of, uut_words
from rig.record import files as records
from rig.record.read import RunDir, open_run
from rig.record.schema import Outcome
from rig.record.timing import timing_tail, timing_verdict_text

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


def _esc(v: Any) -> str:
    return html.escape("" if v is None else str(v))


def _md(text: str) -> str:
    return markdown.markdown(text, extensions=["tables", "fenced_code"], output_format="html")


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{_esc(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'


def _table(head: list[str], rows: list[list[Any]]) -> str:
    th = "".join(f"<th>{_esc(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def _page(title: str, body: list[str], versions: dict[str, Any]) -> str:
    foot = ", ".join(f"{k} {v}" for k, v in versions.items() if not isinstance(v, (dict, list)))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="viewport" content="width=device-width"><title>{_esc(title)}</title>'
        f"<style>{_CSS}</style></head><body>\n" + "\n".join(body) + f"\n<footer>{_esc(foot)}</footer></body></html>\n"
    )


def _versions_section(versions: dict[str, Any]) -> str:
    rows = [[k, v] for k, v in versions.items() if not isinstance(v, (dict, list))]
    git = versions.get("git")
    if isinstance(git, dict):
        rows.append(["commit", f"{git.get('commit', '')}{' (dirty)' if git.get('dirty') else ''}"])
    return "<h2>Versions</h2>" + _table(["", ""], rows)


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


def _signals_section(run: RunDir) -> tuple[list[str], str | None]:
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
                return ["<h2>Signals</h2>", _img(png, run.label)], None
            rec = run.record
            why = f"the run has no tick to draw (it ended {rec.outcome} before its first tick: {rec.outcome_reason})"
            return ["<h2>Signals</h2>", f'<p class="meta">No figure: {_esc(why)}</p>'], None
    return ["<h2>Signals</h2>", f'<p class="damaged">No figure: {_esc(problem)}</p>'], problem


def _timing_section(timing: dict[str, Any], loop: dict[str, Any]) -> list[str]:
    """A real-time run's timing: the budget's verdict, the tail in words and the ticks by lateness."""
    cls = "PASS" if timing.get("within_budget") else "ERROR"
    hist = timing.get("late_histogram") or {}
    edges, counts = hist.get("edges_us") or [], hist.get("counts") or []
    rows = [
        [f"{lo:g} – {edges[i + 1]:g}" if i + 1 < len(edges) else f"≥ {lo:g}", n]
        for i, (lo, n) in enumerate(zip(edges, counts, strict=False))
    ]
    out = [
        "<h2>Timing</h2>",
        f'<div class="verdict"><span class="{cls}">{_esc(timing_verdict_text(timing))}</span></div>',
    ]
    if loop.get("late_max_us") is not None:
        out.append(f'<p class="meta">{_esc(timing_tail(loop))}</p>')
    if rows:
        out.append(_table(["lateness (µs)", "ticks"], rows))
    return out


def _uut_section(uut: dict[str, Any] | None, daq: str | None = None) -> list[str]:
    """The unit under test, the operator, the station and the DAQ the device named; a line saying so for a record
    from before they were kept."""
    if uut is None:
        return ["<h2>Unit under test</h2>", f'<p class="meta">{_esc(uut_words(None))}</p>']
    rows = [["DUT" if k == "dut" else k, uut[k] or "not given"] for k in UUT_KEYS]
    if daq is not None:
        rows.append(["DAQ", daq])
    return ["<h2>Unit under test</h2>", _table(["", ""], rows)]


def run_report(run: RunDir) -> tuple[str, list[str]]:
    """The page of one run — verdict, unit under test, criteria, metrics, loop, figure, profile, backend, versions —
    and the problems it notes on it (a damaged ``signals.parquet``: :func:`signals_problem`)."""
    rec = run.record
    body = [
        f"<h1>{_esc(run.label)}</h1>",
        f'<div class="verdict"><span class="{_esc(rec.outcome)}">{_esc(rec.outcome)}</span> — '
        f"{_esc(rec.outcome_reason)}</div>",
        f'<p class="meta">{_esc(run.path)} · started {_esc(rec.started_utc)} · ended {_esc(rec.ended_utc)} · '
        f"{'real time' if rec.realtime else 'lockstep'} · backend {_esc(run.backend_name)}</p>",
        *_uut_section(uut_of(run.raw), daq_words(run.raw)),
    ]
    if rec.measurements:
        rows = [
            [m.name, fmt_number(m.value), fmt_number(m.min), fmt_number(m.max), m.outcome] for m in rec.measurements
        ]
        body += ["<h2>Criteria</h2>", _table(["criterion", "value", "min", "max", "verdict"], rows)]
    if rec.metrics:
        body += ["<h2>Metrics</h2>", _table(["metric", "value"], [[k, fmt_number(v)] for k, v in rec.metrics.items()])]
    if rec.timing:
        body += _timing_section(rec.timing, rec.loop)
    if rec.loop:
        body += ["<h2>Loop</h2>", _table(["", "value"], [[k, fmt_number(v)] for k, v in rec.loop.items()])]
    section, problem = _signals_section(run)
    body += section
    body += ["<h2>Profile (resolved)</h2>", f"<pre>{_esc(yaml.safe_dump(run.loaded_profile, sort_keys=False))}</pre>"]
    backend = {k: v for k, v in rec.backend.items() if k not in ("counts",)}
    body += ["<h2>Backend and station</h2>", f"<pre>{_esc(yaml.safe_dump(backend, sort_keys=False))}</pre>"]
    body.append(_versions_section(rec.versions))
    return _page(f"rig report: {run.label}", body, rec.versions), [problem] if problem else []


def _figures(directory: Path) -> list[str]:
    return [_img(p.read_bytes(), p.stem) for p in sorted(directory.glob("*.png"))]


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


def batch_report(directory: Path, summary: dict[str, Any], kind: str) -> tuple[str, list[str]]:
    """The page of a suite or a campaign — its ``summary.md`` (and ``table3.md``) rendered, its figures embedded —
    and the problems it notes on it: runs whose ``signals.parquet`` is damaged (a campaign keeps no run's)."""
    name = summary.get(kind, directory.name)
    body = [] if (directory / "summary.md").is_file() else [f"<h1>{_esc(kind.capitalize())} {_esc(name)}</h1>"]
    body.append(f'<p class="meta">{_esc(directory)} · started {_esc(summary.get("started_utc"))}</p>')
    for md in ("summary.md", "table3.md"):
        path = directory / md
        if path.is_file():
            body.append(_md(path.read_text()))
    runs = summary.get("runs") or []
    problems = _damaged_signals(runs) if isinstance(runs, list) else []
    if problems:
        whose = f"{len(problems)} run's" if len(problems) == 1 else f"{len(problems)} runs'"
        body += [
            "<h2>Damaged signals</h2>",
            f'<p class="damaged">{_esc(whose)} {records.SIGNALS_FILE} cannot be read: a figure drawn from the runs '
            "leaves them out</p>",
            "<ul>" + "".join(f"<li>{_esc(p)}</li>" for p in problems) + "</ul>",
        ]
    figures = _figures(directory)
    if figures:
        body += ["<h2>Figures</h2>", *figures]
    versions = _first_versions(runs) if runs else {}
    if versions:
        body.append(_versions_section(versions))
    return _page(f"rig report: {kind} {name}", body, versions), problems


def build_report(directory: Path | str) -> tuple[str, list[str]]:
    """The report page of ``directory`` (a run, a suite or a campaign) and the problems noted on it (one line each:
    a damaged ``signals.parquet``); raises :class:`InputError` when it is none of them."""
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
                return batch_report(directory, summary, kind)
        raise InputError(f"{summary_path}: neither a suite's nor a campaign's summary (no 'suite' or 'campaign' key)")
    raise InputError(f"{directory}: not a run, suite or campaign directory (no record.json or summary.json)")


def write_report(directory: Path | str, out: Path | str | None = None) -> tuple[Path, list[str]]:
    """Write the report of ``directory`` to ``out`` (default ``DIRECTORY/report.html``); returns its path and the
    problems noted on it (:func:`build_report`)."""
    page, problems = build_report(directory)
    path = Path(out) if out is not None else Path(directory) / REPORT_HTML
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
