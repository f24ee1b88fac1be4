"""``rig show``: a finished run in the terminal — outcome, criteria, metrics, loop timing, events, backend counters,
artefacts — without Rerun or a notebook."""

from __future__ import annotations

import argparse
import json
from typing import Any

from tabulate import tabulate

from rig.cli.parser import COMMAND_HELP
from rig.core.metrics import TRACKING_METRICS
from rig.core.uut import daq_words, uut_of, uut_words
from rig.record.read import RunDir, open_run
from rig.record.schema import Event, Measurement, Outcome
from rig.record.timing import io_lines, timing_verdict_text
from rig.record.units import unit_of

#: metrics in the order a reader looks for them
METRIC_ORDER = (*TRACKING_METRICS, "du_rms_v")


def register(sub) -> None:
    p = sub.add_parser(
        "show",
        help=COMMAND_HELP["show"],
        description="Show a run's unit under test (DUT, operator, station), outcome and reason, each criterion "
        "(value, limit, PASS/FAIL), the metrics, the loop's timing, the events, the backend's counters (CAN, "
        "replay) and the files with their sizes. "
        "--json prints the record itself, with the run directory and the file sizes added.",
        epilog="exit status: 0 shown, 2 not a run directory",
    )
    p.add_argument("run", metavar="RUN_DIR", help="a run directory (or its record.json)")
    p.add_argument("--json", action="store_true", help="the record as JSON, plus run_dir and artifact_bytes")
    p.add_argument("--events", type=int, default=20, metavar="N", help="show at most N events (default 20; 0: all)")
    p.set_defaults(handler=cmd_show)


def _num(v: Any, nd: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, float)):
        return f"{v:.{nd}g}" if isinstance(v, float) else str(v)
    return str(v)


def _us(v: Any) -> str:
    return "–" if not isinstance(v, (int, float)) else f"{v:.1f}"


def _size(n: int | None) -> str:
    if n is None:
        return "missing"
    for unit, div in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= div:
            return f"{n / div:.1f} {unit}"
    return f"{n} B"


def show_json(run: RunDir) -> dict[str, Any]:
    """The record, unchanged, plus ``run_dir`` and ``artifact_bytes`` (None for a listed file that is missing)."""
    out = dict(run.raw)
    out["run_dir"] = str(run.path)
    out["artifact_bytes"] = dict(run.artifacts())
    return out


def show_text(run: RunDir, max_events: int = 20) -> str:
    """The run for a terminal: a head, then one block per section the record holds (blank-line separated)."""
    rec = run.record
    lines = _head(run)
    for block in (
        _criteria(rec.measurements),
        _metrics(rec.metrics),
        _loop(rec.loop, rec.realtime),
        _timing(rec.timing),
        _backend(rec.backend),
        _replay(rec.section("replay")),
        _telemetry(rec.telemetry),
        _events(rec.events, max_events),
        _error(rec.error),
        _files(run.artifacts()),
        _versions(rec.versions),
    ):
        if block:
            lines += ["", *block]
    return "\n".join(lines)


def _head(run: RunDir) -> list[str]:
    rec = run.record
    mode = "real time" if rec.realtime else "lockstep"
    lines = [
        f"run      {run.path}",
        f"         {run.label} on {run.backend_name}, {mode}",
        f"         started {rec.started_utc or '?'}, ended {rec.ended_utc or '(not ended)'}",
        f"outcome  {run.outcome}: {rec.outcome_reason}",
    ]
    if run.outcome == Outcome.RUNNING:
        lines.append(
            "         (still running, or its process died: then `rig recover DIR` completes the record from its "
            "journal)"
        )
    lines.append(f"unit     {uut_words(uut_of(run.raw))}")
    daq = daq_words(run.raw)
    if daq:
        lines.append(f"daq      {daq}")
    return lines


def _table(rows: list[list[Any]], **kw: Any) -> str:
    return _indent(tabulate(rows, tablefmt="plain", disable_numparse=True, **kw))


def _criteria(meas: list[Measurement]) -> list[str]:
    if not meas:
        return []
    rows = []
    for m in meas:
        lim = ", ".join(f"{k} {v:g}" for k, v in (("min", m.min), ("max", m.max)) if v is not None)
        rows.append([m.outcome, m.name, _num(m.value), lim])
    return ["criteria", _table(rows)]


def _metrics(metrics: dict[str, Any]) -> list[str]:
    if not metrics:
        return []
    keys = [k for k in METRIC_ORDER if k in metrics] + sorted(k for k in metrics if k not in METRIC_ORDER)
    return ["metrics", _table([[k, _num(metrics[k]), unit_of(k)] for k in keys])]


def _loop(lp: dict[str, Any], realtime: bool) -> list[str]:
    if not lp:
        return []
    t = f"  {lp.get('ticks', '?')} of {lp.get('ticks_planned', '?')} ticks, {lp.get('missed', 0)} missed"
    if lp.get("wall_s") is not None:
        t += f", {lp['wall_s']:.2f} s wall"
    if lp.get("speed_factor"):
        t += f" ({lp['speed_factor']:.0f}× real time)"
    if lp.get("cpu_s") is not None:
        t += f", {lp['cpu_s']:.2f} s CPU"
    lines = ["loop", t]
    if realtime and lp.get("late_max_us") is not None:  # lockstep has no deadlines to be late for
        lines.append(f"  worst tick {_us(lp.get('late_max_us'))} µs late")
        if lp.get("late_over_period") is not None:
            lines.append(
                f"  ticks later than 50 µs / 200 µs / a period: {lp['late_over_50us']} / {lp['late_over_200us']} / "
                f"{lp['late_over_period']}; late + work (command out, row written) p99.9 / max "
                f"{_us(lp.get('late_plus_work_p999_us'))} / {_us(lp.get('late_plus_work_max_us'))} µs"
            )
        late = (lp.get(k) for k in ("late_p50_us", "late_p99_us", "late_p999_us", "late_max_us"))
        lines.append("  lateness p50 / p99 / p99.9 / max " + " / ".join(map(_us, late)) + " µs")
    if lp.get("work_p50_us") is not None:
        work = (lp.get(k) for k in ("work_p50_us", "work_p99_us", "work_max_us"))
        how = f" ({lp['work_timing']})" if lp.get("work_timing") else ""
        lines.append("  work per tick p50 / p99 / max " + " / ".join(map(_us, work)) + f" µs{how}")
    if lp.get("engine"):
        why = f" ({lp['engine_why']})" if lp.get("engine_why") else ""
        lines.append(f"  {lp['engine']} loop{why}")
    return lines


def _timing(timing: dict[str, Any] | None) -> list[str]:
    """A real-time run's timing verdict and its lateness histogram (µs; the last bin open)."""
    if not timing:
        return []
    lines = ["timing", f"  {timing_verdict_text(timing)}"]
    hist = timing.get("late_histogram") or {}
    edges, counts = hist.get("edges_us") or [], hist.get("counts") or []
    bins = [
        f"{lo:g}–{edges[i + 1]:g}: {n}" if i + 1 < len(edges) else f"≥ {lo:g}: {n}"
        for i, (lo, n) in enumerate(zip(edges, counts, strict=False))
        if n
    ]
    if bins:
        lines.append("  ticks by lateness (µs)  " + ", ".join(bins))
    lines += [f"  {ln}" for ln in io_lines(timing.get("io"))]
    return lines


def _backend(be: dict[str, Any]) -> list[str]:
    counts = be.get("counts")
    if not (counts or be.get("interface")):
        return []
    lines = [f"backend  {be.get('name')} {be.get('interface', '')}/{be.get('channel', '')}".rstrip("/")]
    if be.get("bitrate"):
        lines.append(f"  {be['bitrate'] / 1e3:g} kbit/s, bus load {be.get('bus_load', 0):.0%}")
    if counts:
        lines.append("  " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in counts.items()))
    if be.get("bus_log"):
        fmt, base = be.get("bus_log_format", ""), be.get("bus_log_time_base", "")
        lines.append(f"  bus log {be['bus_log']} ({fmt}), {base}")
    return lines


def _replay(rp: Any) -> list[str]:
    if not isinstance(rp, dict):
        return []
    first = f", first at tick {rp['first_mismatch_tick']}" if rp.get("first_mismatch_tick") is not None else ""
    return [
        "replay",
        f"  {rp.get('ticks_compared')} ticks compared with {rp.get('log')}: {rp.get('mismatches')} mismatches "
        f"beyond {rp.get('tolerance_v', 0):g} V, max |du| {_num(rp.get('max_abs_du_v'))} V{first}",
    ]


def _telemetry(tel: dict[str, Any] | None) -> list[str]:
    if tel is None:
        return []
    return [
        f"telemetry  {tel.get('mode')}: {tel.get('rrd') or 'no recording'}",
        *(f"  {n}" for n in tel.get("notes") or []),
    ]


def _events(events: list[Event], max_events: int) -> list[str]:
    if not events:
        return []
    shown = events if max_events <= 0 or len(events) <= max_events else events[-max_events:]
    title = "events" + (f" (last {len(shown)} of {len(events)})" if len(shown) < len(events) else "")
    rows = [["" if e.t_s is None else f"{e.t_s:.3f} s", e.state, e.message] for e in shown]
    return [title, _table(rows)]


def _error(err: dict[str, Any] | None) -> list[str]:
    if err is None:
        return []
    return [f"error    {err.get('type')}: {err.get('message')} (traceback in record.json)"]


def _files(arts: list[tuple[str, int | None]]) -> list[str]:
    if not arts:
        return []
    return ["files", _table([[a, _size(n)] for a, n in arts], colalign=("left", "right"))]


def _versions(v: dict[str, Any]) -> list[str]:
    if not v:
        return []
    git = ""
    if v.get("rig_commit"):
        git = f" (git {str(v['rig_commit'])[:12]}{', dirty' if v.get('rig_dirty') else ''})"
    others = ", ".join(f"{k} {v[k]}" for k in ("python", "numpy", "numba", "python-can", "rerun-sdk") if k in v)
    return [f"versions rig {v.get('rig', '?')}{git}; {others}"]


def _indent(text: str, pad: str = "  ") -> str:
    return "\n".join(pad + ln for ln in text.splitlines())


def cmd_show(a: argparse.Namespace) -> int:
    run = open_run(a.run)
    if a.json:
        print(json.dumps(show_json(run), indent=2))
    else:
        print(show_text(run, a.events))
    return 0
