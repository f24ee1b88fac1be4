"""``rig plot``: figures of one run or of several overlaid, as PNG, headless (no Rerun, no display)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.analysis.plots import FIGURE_SUFFIXES, PLOT_PANELS, run_figure
from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError
from rig.core.formats import comma_names
from rig.core.writable import cannot_write
from rig.record.read import open_run


def register(sub) -> None:
    p = sub.add_parser(
        "plot",
        help=COMMAND_HELP["plot"],
        description="Draw a run's signals as a PNG (or SVG, PDF: by --out's suffix), one panel per quantity with "
        "data (a pressure, velocity or diagnostic panel whose signals are constant throughout is left out): reference "
        "and measured (and, on sim, true) position, tracking error, the valve command u with its 0/10 V clamp, "
        "chamber pressures, velocity, θ̂ and the networks' diagnostics where the controller has them. The metric "
        "window and disturbance intervals are shaded, end-stop contact banded, trips and faults marked; the legend "
        "names only what is drawn. Several runs are overlaid, one colour and line style per run. Default file: "
        "RUN_DIR/plot.png (one run) or RUN_DIR/overlay.png (the first of several).",
        epilog="exit status: 0 written, 2 bad input (not a run, no signals, bad --range)",
    )
    p.add_argument("runs", metavar="RUN_DIR", nargs="+", help="run directories")
    p.add_argument("--out", "-o", metavar="FILE", type=Path,
                   help="the figure to write: .png, .svg or .pdf (vector, for reports and print), or a directory for "
                   "the default name")  # fmt: skip
    p.add_argument("--range", dest="t_range", metavar="T0:T1", help="only this time span in s (e.g. 30:40)")
    p.add_argument(
        "--panels",
        metavar="A,B,...",
        help=f"only these panels, of: {', '.join(PLOT_PANELS)} (default: every one with data)",
    )
    p.add_argument("--dpi", type=int, default=110, metavar="N", help="resolution (default 110)")
    p.set_defaults(handler=cmd_plot)


def parse_range(text: str | None) -> tuple[float, float] | None:
    if not text:
        return None
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise InputError(f"--range {text}: expected T0:T1 in seconds, e.g. 30:40") from None
    if not (a < b) or a < 0:
        raise InputError(f"--range {text}: expected 0 <= T0 < T1")
    return a, b


def cmd_plot(a: argparse.Namespace) -> int:
    runs = [open_run(r) for r in a.runs]
    panels = comma_names(a.panels, "--panels", f"some of {', '.join(PLOT_PANELS)}")
    if panels:
        bad = [x for x in panels if x not in PLOT_PANELS]
        if bad:
            raise InputError(f"--panels: unknown panel {bad[0]!r}; valid: {', '.join(PLOT_PANELS)}")
    if not 20 <= a.dpi <= 600:
        raise InputError(f"--dpi: expected 20 to 600, got {a.dpi}")
    default = "plot.png" if len(runs) == 1 else "overlay.png"
    out = a.out or runs[0].path / default
    if out.is_dir():  # --out DIR, as rig run and rig export take it: the default name in it
        out = out / default
    if out.suffix.lower() not in FIGURE_SUFFIXES:
        raise InputError(f"--out {out}: expected a {', '.join(FIGURE_SUFFIXES)} file")
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: no such directory {out.parent}")
    why = cannot_write(out)
    if why is not None:  # found before the figure is drawn
        raise InputError(f"--out {out}: cannot write it ({why})")
    t_range = parse_range(a.t_range)
    if t_range is not None:
        loops = [r.record.loop for r in runs]
        end_s = max((lp.get("ticks") or 0) * (lp.get("period_s") or 1e-3) for lp in loops)
        if t_range[0] >= end_s:
            raise InputError(f"--range {a.t_range}: starts after the runs end (they span 0 to {end_s:.3f} s)")
    drawn = run_figure(runs, out, panels, t_range, a.dpi)
    if not drawn:
        raise InputError("rig plot: none of the asked-for panels has data in these runs")
    print(f"{out}: {len(drawn)} panels ({', '.join(p.name for p in drawn)})")
    return 0
