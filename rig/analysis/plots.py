"""The rig's figures (matplotlib, Agg canvas, headless): ``rig plot``, ``rig compare`` and Table 3's figures.

Every figure shades the metric window and any disturbance interval, marks trips and faults from the record's
events, and bands the spans where the piston sits on an end stop. Long series are drawn as a min/max envelope per
pixel column, so a 40 s run at 1 kHz draws fast and no spike is lost.

The functions return what they drew (:class:`Panel`: name, axis limits, what is shaded and marked), so tests can
check a figure's content without looking at pixels.

No pyplot: figures are built on :class:`matplotlib.figure.Figure` with an Agg canvas, so importing this module never
changes the backend of a caller's session (a notebook keeps its own).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig.core.errors import InputError
from rig.record.read import Interval, RunDir, end_stop_intervals, open_run

#: colours: one per run or controller, in order (matplotlib's tab10, colour-blind friendly enough and familiar)
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22")
WINDOW_COLOUR = "#2ca02c"
DISTURBANCE_COLOUR = "#ff7f0e"
END_STOP_COLOUR = "#d62728"
MARKER_COLOUR = "#b00000"
ENVELOPE_BINS = 1500
#: ``rig plot`` panels, in order; each is drawn when its columns exist in some run
PLOT_PANELS = ("position", "error", "command", "pressure", "velocity", "theta", "nn_weights", "nn_outputs")


@dataclass
class Panel:
    """What one axes shows (for tests and for the caller's summary)."""

    name: str
    xlim: tuple[float, float]
    ylim: tuple[float, float]
    series: list[str] = field(default_factory=list)
    shaded: list[str] = field(default_factory=list)
    markers: int = 0


def _figure(width_in: float, height_in: float, dpi: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def envelope(t: np.ndarray, y: np.ndarray, bins: int = ENVELOPE_BINS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to the min and the max of each of ``bins`` time bins, in time order: what a plot of the whole
    series shows at screen resolution, spikes included. Short series come back as they are."""
    n = len(t)
    if n <= 4 * bins:
        return t, y
    per = n // bins
    m = per * bins
    yb = y[:m].reshape(bins, per)
    base = np.arange(bins) * per
    i_lo = base + np.argmin(yb, axis=1)
    i_hi = base + np.argmax(yb, axis=1)
    idx = np.sort(np.concatenate([i_lo, i_hi, np.arange(m, n)]))
    return t[idx], y[idx]


def _slice(t: np.ndarray, xlim: tuple[float, float] | None) -> slice:
    if xlim is None:
        return slice(None)
    a = int(np.searchsorted(t, xlim[0], side="left"))
    b = int(np.searchsorted(t, xlim[1], side="right"))
    return slice(max(0, a - 1), min(len(t), b + 1))


def _plot(ax, t, y, xlim=None, **kw):
    s = _slice(t, xlim)
    tt, yy = envelope(t[s], y[s])
    return ax.plot(tt, yy, **kw)


def _finite_ylim(ax, data: list[np.ndarray], pad: float = 0.08) -> tuple[float, float]:
    vals = [d[np.isfinite(d)] for d in data if len(d)]
    vals = [v for v in vals if len(v)]
    if not vals:
        return ax.get_ylim()
    lo = float(min(v.min() for v in vals))
    hi = float(max(v.max() for v in vals))
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5 * max(abs(lo), 1e-3), hi + 0.5 * max(abs(hi), 1e-3)
    span = hi - lo
    ax.set_ylim(lo - pad * span, hi + pad * span)
    return ax.get_ylim()


def _shade(
    ax, window: Interval | None, disturbances: list[Interval], stops: list[Interval], xlim: tuple[float, float]
) -> list[str]:
    """Shade the metric window, the disturbance intervals and end-stop contact that fall inside ``xlim``."""
    shaded = []

    def visible(iv: Interval) -> bool:
        return iv.end_s >= xlim[0] and iv.start_s <= xlim[1]

    if window is not None and visible(window):
        ax.axvspan(window.start_s, window.end_s, color=WINDOW_COLOUR, alpha=0.09, lw=0, zorder=0)
        shaded.append(window.label)
    for iv in disturbances:
        if visible(iv):
            ax.axvspan(iv.start_s, iv.end_s, facecolor="none", edgecolor=DISTURBANCE_COLOUR, hatch="///", alpha=0.35,
                       lw=0, zorder=0)  # fmt: skip
            shaded.append(f"{iv.label} {iv.start_s:g}–{iv.end_s:g} s")
    for iv in stops:
        if visible(iv):
            ax.axvspan(iv.start_s, max(iv.end_s, iv.start_s + 1e-3), color=END_STOP_COLOUR, alpha=0.25, lw=0,
                       zorder=0)  # fmt: skip
            shaded.append(f"{iv.label} {iv.start_s:.2f}–{iv.end_s:.2f} s")
    return shaded


def _mark(ax, run: RunDir, xlim: tuple[float, float], text: bool = True) -> int:
    n = 0
    for m in run.markers():
        if xlim[0] <= m.t_s <= xlim[1]:
            ax.axvline(m.t_s, color=MARKER_COLOUR, lw=1.0, ls="--", zorder=3)
            if text:
                short = m.message if len(m.message) <= 60 else m.message[:57] + "…"
                ax.annotate(short, (m.t_s, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -3),
                            textcoords="offset points", va="top", fontsize=6.5, color=MARKER_COLOUR)  # fmt: skip
            n += 1
    return n


def _contact(run: RunDir, sig: dict[str, np.ndarray]) -> list[Interval]:
    x = sig.get("true_x_m", sig.get("y_x_m"))
    if x is None:
        return []
    return end_stop_intervals(sig["t_s"], x, run.stroke_m())


def _margins(fig, left_in, right_in, top_in, bottom_in, hspace=0.2, wspace=0.2) -> None:
    """Fixed margins in inches: the suite draws dozens of axes, and tight_layout's measuring costs a third of
    the drawing time for a layout that is the same every time."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left_in / w, right=1 - right_in / w, top=1 - top_in / h, bottom=bottom_in / h,
                        hspace=hspace, wspace=wspace)  # fmt: skip


def _legend_handles(kinds: set[str] | None = None):
    """The shading's legend: every kind, or only ``kinds`` (of "window", "disturbance", "end stop") — a figure's
    legend names only what it draws."""
    from matplotlib.patches import Patch

    handles = {
        "window": Patch(color=WINDOW_COLOUR, alpha=0.2, label="metric window"),
        "disturbance": Patch(facecolor="none", edgecolor=DISTURBANCE_COLOUR, hatch="///", label="disturbance"),
        "end stop": Patch(color=END_STOP_COLOUR, alpha=0.35, label="end-stop contact"),
    }
    return [h for k, h in handles.items() if kinds is None or k in kinds]


def _shaded_kinds(shaded: list[str], window: Interval | None) -> set[str]:
    """Which kinds of shading ``_shade`` drew, from its labels."""
    kinds = set()
    for label in shaded:
        if window is not None and label == window.label:
            kinds.add("window")
        elif "end stop" in label:
            kinds.add("end stop")
        else:
            kinds.add("disturbance")
    return kinds


#: the figure formats matplotlib's Agg and vector backends write without a display
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")

#: the panels a run figure always has, whatever the data: what an engineer looks at first when something failed
ALWAYS_DRAWN = ("position", "error", "command")

#: the line style of the i-th run of an overlay, beside its colour: two runs' commands stay apart where they agree
OVERLAY_STYLES = ("-", "--", ":", "-.")


def _any_varies(sigs: list[dict[str, np.ndarray]], series: list) -> bool:
    """Whether any measured (not reference) signal of a panel varies in any run."""
    return any(_varies(s[c]) for s in sigs for c, *_ in series if c in s and not c.startswith("ref_"))


def _varies(y: np.ndarray) -> bool:
    """Whether a signal is worth a line: finite somewhere and not the same value throughout."""
    f = y[np.isfinite(y)]
    return len(f) > 0 and bool(np.ptp(f) > 0)


# ----------------------------------------------------------------------------------------------------------------
# rig plot: one run, or several overlaid


def _panel_specs(have: set[str]) -> list[tuple[str, str, list[tuple[str, str, float, dict]]]]:
    """(panel, y label, [(column, series label, scale, line style)]) for the panels whose columns exist."""
    specs: list[tuple[str, str, list[tuple[str, str, float, dict]]]] = [
        ("position", "position (mm)", [("ref_x_m", "reference", 1e3, {"ls": "--", "color": "k", "lw": 0.9}),
                                       ("y_x_m", "measured", 1e3, {}), ("true_x_m", "true", 1e3, {"ls": ":"})]),
        ("error", "tracking error s1 (mm)", [("s1_mm", "measured", 1.0, {}), ("true_s1_mm", "true", 1.0, {"ls": ":"})]),
        ("command", "valve command (V)", [("u_v", "u (applied)", 1.0, {}),
                                          ("u_ctrl_v", "u (controller)", 1.0, {"ls": ":", "alpha": 0.8})]),
        ("pressure", "chamber pressure (kPa)", [("y_pa_pa", "pa", 1e-3, {}), ("y_pb_pa", "pb", 1e-3, {"ls": "--"})]),
        ("velocity", "velocity (m/s)", [("ref_v_mps", "reference", 1.0, {"ls": "--", "color": "k", "lw": 0.9}),
                                        ("ctrl_td_v_mps", "TD estimate", 1.0, {}),
                                        ("true_v_mps", "true", 1.0, {"ls": ":"})]),
        ("theta", "θ̂ (θ̂1 1/kg, θ̂2 m/s², θ̂3,4 bar/s)", [("ctrl_theta1", "θ̂1", 1.0, {}), ("ctrl_theta2", "θ̂2", 1.0, {}),
                                                     ("ctrl_theta3", "θ̂3", 1.0, {}),
                                                     ("ctrl_theta4", "θ̂4", 1.0, {})]),
        ("nn_weights", "network weight norms", [("ctrl_wp_norm", "‖Wp‖", 1.0, {}),
                                                ("ctrl_wq_norm", "‖Wq‖", 1.0, {"ls": "--"})]),
        ("nn_outputs", "network outputs", [("ctrl_nnp_mps2", "NNp (m/s²)", 1.0, {}),
                                           ("ctrl_nnq_bar_s", "NNq (bar/s)", 1.0, {"ls": "--"})]),
    ]  # fmt: skip
    out = []
    for name, ylabel, series in specs:
        present = [s for s in series if s[0] in have]
        if name in ("position", "velocity"):
            core = [s for s in present if not s[0].startswith("ref_")]
            if not core:
                continue
        if present:
            out.append((name, ylabel, present))
    return out


def _signals_with_ticks(run: RunDir) -> dict[str, np.ndarray]:
    """The run's signals; raises InputError (one line: how the run ended) when they hold no tick."""
    sig = run.signals()
    if not len(sig["t_s"]):
        why = f"it ended {run.outcome} at tick 0: {run.record.outcome_reason}"
        raise InputError(f"{run.path}: the run has no ticks to plot ({why})"[:400])
    return sig


def run_labels(runs: Sequence[RunDir]) -> list[str]:
    """The shortest names that tell the runs apart: the controller when only it differs, the profile when only it
    does, the seed, else ``profile × controller (seed)``, else the directory names."""
    for key in (
        lambda r: r.controller_name,
        lambda r: r.profile_name,
        lambda r: f"seed {r.record.seed}",
        lambda r: r.label,
        lambda r: r.name,
    ):
        names = [key(r) for r in runs]
        if len(set(names)) == len(names):
            return names
    return [f"{i + 1}: {r.name}" for i, r in enumerate(runs)]


def _draw_series(ax, sigs: list[dict[str, np.ndarray]], series: list, names: list[str], xl: tuple[float, float]):
    """One panel's lines for every run (one colour and line style per run in an overlay, one reference for all);
    returns what was drawn (for the y limits) and the labels."""
    multi = len(sigs) > 1
    drawn: list[np.ndarray] = []
    labels: list[str] = []
    for i, sig in enumerate(sigs):
        for j, (col, lab, scale, style) in enumerate(series):
            if col not in sig or (col.startswith("ref_") and i > 0):
                continue  # one reference for all runs
            kw: dict[str, object] = dict(lw=0.7)  # matplotlib keywords: numbers and colour names
            kw.update(style)
            if multi and not col.startswith("ref_"):
                kw["color"] = COLOURS[i % len(COLOURS)]
                if "ls" not in style:  # the first series of a panel: the run's own line style
                    kw["ls"] = OVERLAY_STYLES[i % len(OVERLAY_STYLES)]
                kw["alpha"] = 0.85
            elif "color" not in kw:  # measured is the first colour in every panel, whatever comes before it
                k = j - sum(1 for s in series[:j] if s[0].startswith("ref_"))
                kw["color"] = COLOURS[k % len(COLOURS)]
            y = sig[col] * scale
            if multi and col.startswith("true_"):
                kw["alpha"] = 0.6
            label = lab if not multi or col.startswith("ref_") else f"{lab} — {names[i]}"
            _plot(ax, sig["t_s"], y, xl, label=label, **kw)
            s = _slice(sig["t_s"], xl)
            drawn.append(y[s])
            labels.append(label)
    return drawn, labels


def run_figure(
    runs: Sequence[RunDir],
    path: Path,
    panels: Sequence[str] | None = None,
    xlim: tuple[float, float] | None = None,
    dpi: int = 110,
    title: str | None = None,
) -> list[Panel]:
    """Signals of one run, or of several overlaid (one colour per run), one panel per quantity; returns the panels.

    The θ̂ panel is split into one axes per estimate (their units differ). Raises InputError (through
    :meth:`RunDir.signals`) for a run without signals.
    """
    sigs = [_signals_with_ticks(r) for r in runs]
    # a diagnostic that is zero throughout (ARC's networks, say) is not there to see; nor is a second line that
    # repeats the first of its panel in every run (the controller's u where the clamp never acted)
    have = {k for s in sigs for k, v in s.items() if not (k.startswith("ctrl_") and not np.any(v))}
    if all(np.array_equal(s.get("u_ctrl_v", np.empty(0)), s.get("u_v", np.empty(1))) for s in sigs):
        have.discard("u_ctrl_v")
    specs = _panel_specs(have)
    # a panel of pressures, velocities or diagnostics whose every signal is constant in every run (a held estimate)
    # says nothing; position, error and command stay, constant or not (a piston stuck on a stop, u pinned at 10 V)
    specs = [sp for sp in specs if sp[0] in ALWAYS_DRAWN or _any_varies(sigs, sp[2])]
    if panels:
        specs = [s for s in specs if s[0] in panels]
    rows: list[tuple[str, str, list]] = []
    for name, ylabel, series in specs:
        if name == "theta":
            for col, lab, scale, style in series:
                unit = {"ctrl_theta1": "1/kg", "ctrl_theta2": "m/s²"}.get(col, "bar/s")
                rows.append((f"theta:{col}", f"{lab} ({unit})", [(col, lab, scale, style)]))
        else:
            rows.append((name, ylabel, series))
    if not rows:  # none of the asked-for panels has data: the caller says so in one line
        return []
    t_end = max(float(s["t_s"][-1]) for s in sigs if len(s["t_s"]))
    xl = xlim or (0.0, t_end)
    fig = _figure(11.5, 1.0 + 2.1 * len(rows), dpi)
    axes = fig.subplots(len(rows), 1, sharex=True, squeeze=False)[:, 0]
    out: list[Panel] = []
    multi = len(runs) > 1
    names = run_labels(runs)
    kinds: set[str] = set()
    for ax, (name, ylabel, series) in zip(axes, rows, strict=True):
        drawn, labels = _draw_series(ax, sigs, series, names, xl)
        if name == "command":
            for v in (0.0, 10.0):
                ax.axhline(v, color="0.4", lw=0.8, ls="-.")
            ax.axhline(5.0, color="0.6", lw=0.6, ls=":")
            drawn.append(np.array([0.0, 10.0]))
            labels.append("clamp 0 / 10 V")
        if name == "error" and not multi:
            drawn += _criterion_band(ax, runs[0], labels)
        ylim = _finite_ylim(ax, drawn)
        first = runs[0]
        stops = _contact(first, sigs[0]) if name in ("position", "error") else []
        shaded = _shade(ax, first.metric_window(), first.disturbance_intervals(), stops, xl)
        kinds |= _shaded_kinds(shaded, first.metric_window())
        n_marks = sum(_mark(ax, r, xl, text=(ax is axes[0])) for r in runs)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, borderaxespad=0)
        out.append(Panel(name, xl, ylim, labels, shaded, n_marks))
    axes[0].set_xlim(*xl)
    axes[-1].set_xlabel("t (s)")
    if kinds:
        fig.legend(handles=_legend_handles(kinds), loc="lower right", fontsize=7, ncol=3, frameon=False)
    if title is None:
        title = f"{runs[0].label} — {runs[0].outcome}" if not multi else " vs ".join(r.label for r in runs)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.02, 1, 0.98))
    fig.savefig(path)  # PNG, SVG or PDF by the file's suffix
    return out


#: the criteria that bound the tracking error tick by tick (the largest |s1| over the window), by name
_ERROR_BOUNDS = {"s1m_mm": "measured", "true_s1m_mm": "true"}


def _criterion_band(ax: Any, run: RunDir, labels: list[str]) -> list[np.ndarray]:
    """The run's criteria on the largest tracking error (``s1m_mm``, ``true_s1m_mm``: max |s1| over the metric
    window) drawn as ±limit over that window, with the verdict in the label; returns what was drawn (for the y
    limits). Criteria on averages (s1rms) bound no tick and are not drawn."""
    window = run.metric_window()
    drawn = []
    for m in run.record.measurements:
        if m.name not in _ERROR_BOUNDS or m.max is None or window is None:
            continue
        label = f"{m.name} ≤ {m.max:g} mm ({m.outcome})"
        color = "#b00020" if m.outcome == "FAIL" else "#116329"
        ax.hlines([m.max, -m.max], window.start_s, window.end_s, color=color, lw=0.9, ls="--", label=label)
        labels.append(label)
        drawn.append(np.array([m.max, -m.max]))
    return drawn


# ----------------------------------------------------------------------------------------------------------------
# Table 3: per case, the tracking error of each controller with the paper's zoom panels


def zoom_windows(duration_s: float) -> list[tuple[float, float]]:
    """The full run, its first 10 s and its last 10 s (0–10 s and 30–40 s for the paper's 40 s runs, Figs. 4–11)."""
    z = min(10.0, duration_s)
    return [(0.0, duration_s), (0.0, z), (duration_s - z, duration_s)]


def case_error_figure(
    runs: dict[str, RunDir], path: Path, title: str, label: Callable[[str], str] = str, dpi: int = 110
) -> list[Panel]:
    """One row per controller (its own y axis: a lock-up in one row does not flatten the others), three columns:
    the whole run and the two zooms; tracking error s1 from the measured position (the metrics' signal), the true
    position's error faint behind it on sim. Returns the panels, row by row."""
    names = list(runs)
    sigs = {c: runs[c].signals() for c in names}
    duration = max(float(s["t_s"][-1]) for s in sigs.values())
    cols = zoom_windows(duration)
    fig = _figure(13.0, 0.9 + 1.9 * len(names), dpi)
    axes = fig.subplots(
        len(names), len(cols), squeeze=False, sharex="col", gridspec_kw={"width_ratios": [2.2, 1, 1]}
    )  # x tick labels on the bottom row only: a column shares its time axis
    out: list[Panel] = []
    for i, c in enumerate(names):
        run, sig = runs[c], sigs[c]
        t = sig["t_s"]
        stops = _contact(run, sig)
        for j, xl in enumerate(cols):
            ax = axes[i, j]
            s = _slice(t, xl)
            drawn = [sig["s1_mm"][s]]
            if "true_s1_mm" in sig:
                _plot(ax, t, sig["true_s1_mm"], xl, color="0.55", lw=0.5, label="true")
                drawn.append(sig["true_s1_mm"][s])
            _plot(ax, t, sig["s1_mm"], xl, color=COLOURS[i % len(COLOURS)], lw=0.6, label="measured")
            ax.axhline(0.0, color="0.5", lw=0.5)
            ylim = _finite_ylim(ax, drawn)
            shaded = _shade(ax, run.metric_window(), run.disturbance_intervals(), stops, xl)
            n_marks = _mark(ax, run, xl, text=(j == 0))
            ax.set_xlim(*xl)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_ylabel(f"{label(c)}\ns1 (mm)", fontsize=8)
            if i == 0:
                ax.set_title(f"{xl[0]:g}–{xl[1]:g} s", fontsize=8)
            if i == len(names) - 1:
                ax.set_xlabel("t (s)", fontsize=8)
            if i == 0 and j == len(cols) - 1 and "true_s1_mm" in sig:
                ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
            out.append(Panel(f"{c}: {xl[0]:g}–{xl[1]:g} s", xl, ylim, ["s1_mm"], shaded, n_marks))
    fig.legend(handles=_legend_handles(), loc="lower right", fontsize=7, ncol=3, frameon=False)
    fig.suptitle(f"{title} — tracking error", fontsize=10)
    _margins(fig, left_in=0.85, right_in=0.95, top_in=0.75, bottom_in=0.65, hspace=0.35, wspace=0.16)
    fig.savefig(path)
    return out


def case_command_figure(
    runs: dict[str, RunDir], path: Path, title: str, label: Callable[[str], str] = str, dpi: int = 110
) -> list[Panel]:
    """For one case: the valve command u of each controller (own axes, the 0/10 V clamp drawn) and the adaptive
    estimates θ̂1..θ̂4 of the controllers that have them, overlaid per estimate. Returns the panels."""
    names = list(runs)
    sigs = {c: runs[c].signals() for c in names}
    all_thetas = ("ctrl_theta1", "ctrl_theta2", "ctrl_theta3", "ctrl_theta4")
    thetas = [k for k in all_thetas if any(k in s for s in sigs.values())]
    n_rows = len(names) + len(thetas)
    fig = _figure(11.5, 1.0 + 1.6 * n_rows, dpi)
    axes = fig.subplots(n_rows, 1, sharex=True, squeeze=False)[:, 0]
    duration = max(float(s["t_s"][-1]) for s in sigs.values())
    xl = (0.0, duration)
    out: list[Panel] = []
    for i, c in enumerate(names):
        ax, run, sig = axes[i], runs[c], sigs[c]
        _plot(ax, sig["t_s"], sig["u_v"], xl, color=COLOURS[i % len(COLOURS)], lw=0.5, label="u")
        for v in (0.0, 10.0):
            ax.axhline(v, color="0.4", lw=0.8, ls="-.")
        ax.axhline(5.0, color="0.6", lw=0.6, ls=":")
        ax.set_ylim(-0.5, 10.5)
        shaded = _shade(ax, run.metric_window(), run.disturbance_intervals(), [], xl)
        marks = _mark(ax, run, xl)
        ax.set_ylabel(f"{label(c)}\nu (V)", fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        out.append(Panel(f"{c}: u", xl, ax.get_ylim(), ["u_v"], shaded, marks))
    units = {"ctrl_theta1": "1/kg", "ctrl_theta2": "m/s²", "ctrl_theta3": "bar/s", "ctrl_theta4": "bar/s"}
    for k, col in enumerate(thetas):
        ax = axes[len(names) + k]
        drawn = []
        series = []
        for i, c in enumerate(names):
            if col in sigs[c]:
                _plot(ax, sigs[c]["t_s"], sigs[c][col], xl, color=COLOURS[i % len(COLOURS)], lw=0.8, label=label(c))
                drawn.append(sigs[c][col])
                series.append(c)
        ylim = _finite_ylim(ax, drawn)
        first = runs[names[0]]
        shaded = _shade(ax, first.metric_window(), first.disturbance_intervals(), [], xl)
        ax.set_ylabel(f"θ̂{col[-1]} ({units[col]})", fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, borderaxespad=0)
        out.append(Panel(f"theta{col[-1]}", xl, ylim, series, shaded, 0))
    axes[0].set_xlim(*xl)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"{title} — valve command and adaptive estimates", fontsize=10)
    _margins(fig, left_in=0.85, right_in=0.95, top_in=0.6, bottom_in=0.5, hspace=0.18)
    fig.savefig(path)
    return out


def step_tracking_figure(
    runs: dict[str, RunDir], path: Path, title: str, label: Callable[[str], str] = str, dpi: int = 110
) -> list[Panel]:
    """Reference and measured position of each controller, overlaid (the smoothed step)."""
    names = list(runs)
    sigs = {c: runs[c].signals() for c in names}
    fig = _figure(10.0, 3.6, dpi)
    ax = fig.subplots()
    first = sigs[names[0]]
    duration = float(first["t_s"][-1])
    xl = (0.0, duration)
    _plot(ax, first["t_s"], first["ref_x_m"] * 1e3, xl, color="k", ls="--", lw=1.0, label="reference")
    for i, c in enumerate(names):
        _plot(ax, sigs[c]["t_s"], sigs[c]["y_x_m"] * 1e3, xl, color=COLOURS[i % len(COLOURS)], lw=0.7, label=label(c))
    run0 = runs[names[0]]
    shaded = _shade(ax, run0.metric_window(), run0.disturbance_intervals(), [], xl)
    ax.set_xlim(*xl)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("position (mm)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return [Panel("position", xl, ax.get_ylim(), ["reference", *names], shaded, 0)]


def suite_figures(
    runs: list[dict],
    controllers: Sequence[str],
    out_dir: Path,
    cases: Sequence[str],
    titles: dict[str, str],
    label: Callable[[str], str] = str,
    command_case: Sequence[str] = ("sine_025hz",),
    errors: list[dict[str, str]] | None = None,
) -> dict[Path, list[Panel]]:
    """The figures of a suite's summary rows (``profile``, ``controller``, ``out_dir``) for ``cases``:
    ``fig_<case>_error.png`` per case, ``fig_step_tracking.png`` for the step, and ``fig_<case>_command.png`` for the
    first of ``command_case`` that ran (else the first case). Runs without signals, or without a tick, are left out.

    With ``errors`` given, a figure that raises is left out and listed there (``{"stage": file name, "error":
    "Type: message"}``) and the others are still drawn; without it, the exception propagates."""

    def draw(p: Path, fn: Callable[..., list[Panel]], *args: Any) -> None:
        if errors is None:
            written[p] = fn(*args)
            return
        try:
            written[p] = fn(*args)
        except Exception as e:  # noqa: BLE001 - one figure must not cost the others (listed by the caller)
            errors.append({"stage": p.name, "error": f"{type(e).__name__}: {e}"})

    by: dict[tuple[str, str], RunDir] = {}
    for r in runs:
        d = Path(r.get("out_dir", ""))
        try:
            run = open_run(d)
        except InputError:
            continue
        if run.has_signals():
            by[(r["profile"], r["controller"])] = run
    out_dir = Path(out_dir)
    written: dict[Path, list[Panel]] = {}
    present = []
    for case in cases:
        case_runs = {c: by[(case, c)] for c in controllers if (case, c) in by}
        if not case_runs:
            continue
        present.append(case)
        title = titles.get(case, case)
        p = out_dir / f"fig_{case}_error.png"
        draw(p, case_error_figure, case_runs, p, title, label)
        if case == "step":
            p = out_dir / "fig_step_tracking.png"
            draw(p, step_tracking_figure, case_runs, p, f"{title} — reference and measured position", label)
    chosen = next((c for c in command_case if c in present), present[0] if present else None)
    if chosen is not None:
        case_runs = {c: by[(chosen, c)] for c in controllers if (chosen, c) in by}
        p = out_dir / f"fig_{chosen}_command.png"
        draw(p, case_command_figure, case_runs, p, titles.get(chosen, chosen), label)
    return written
