"""``rig identify``: calibrate the simulated plant to recorded runs, with a verdict on how good it is."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT
from rig.core.errors import InputError
from rig.core.formats import comma_names, fmt_number
from rig.core.naming import safe_name, stamped_dir
from rig.core.writable import check_batch_dir, make_out_dir
from rig.identify.base import Base, base_from
from rig.identify.bode import bode_figure, excitation_kind, mismatch_db, response
from rig.identify.fit import FitResult, fit
from rig.identify.params import (
    DEFAULT_PARAMS,
    SIGNALS,
    START_SPEED_MPS,
    field_bounds,
    fittable_params,
    parse_params,
    say_stderr,
)
from rig.identify.recordings import Recording, load_recording, prepare
from rig.identify.report import (
    FIT_FILE,
    JSON_FILE,
    REPORT_FILE,
    figure,
    fmt,
    report_markdown,
    write_json,
    write_plant_fit,
)
from rig.identify.validate import check_base, closed_loop, default_threads, open_loop_rms, recorded_metrics


def register(sub) -> None:
    p = sub.add_parser(
        "identify",
        help=COMMAND_HELP["identify"],
        description="Fit chosen PlantParams fields to one or more recorded runs: the truth kernels re-simulate "
        "each recording driven by its recorded command, in short segments each started from the measured state "
        "(multiple shooting), and least squares adjusts the parameters so that position and both pressures match, "
        "each weighted by its sensor noise. Writes plant_fit.yaml (a plant: overlay for rig run --plant-fit), "
        "identify.md (values ± standard errors, correlations, residuals, what the data could not determine), "
        "identify.json and figures. --validate re-simulates held-out runs open loop and closed loop. "
        "Record excitation runs with profiles/identify/*.yaml (lockstep or --realtime without missed ticks).",
        epilog=EPILOG_EXIT,
    )
    p.add_argument("runs", metavar="RUN_DIR", nargs="*", type=Path, help="run directories to fit (signals.parquet)")
    p.add_argument(
        "--params",
        metavar="A,B,C",
        help="PlantParams fields to fit (default: " + ",".join(DEFAULT_PARAMS) + "); see --list-params",
    )
    p.add_argument("--list-params", action="store_true", help="list the fittable fields with their bounds and exit")
    p.add_argument(
        "--base",
        metavar="PROFILE",
        type=Path,
        help="profile whose plant: section (preset and params) the fit starts from and is relative to "
        "(default: the first run's own profile, from its record.json)",
    )
    p.add_argument(
        "--validate",
        metavar="RUN_DIR",
        type=Path,
        action="append",
        default=[],
        help="a held-out run: re-simulate it open loop per segment and closed loop (its profile and controller on "
        "the calibrated sim) and compare; repeatable",
    )
    p.add_argument("--out", metavar="DIR", type=Path, help="output directory (default: logs/<UTC time>_identify)")
    p.add_argument("--segment-s", type=float, default=0.5, metavar="S", help="segment length (default 0.5 s)")
    p.add_argument(
        "--smooth-ms",
        type=float,
        default=None,
        metavar="MS",
        help="Savitzky-Golay window for the segments' start position and velocity (default 50 ms; 5 ms for a "
        "recording whose profile declares a noise-free position sensor)",
    )
    p.add_argument(
        "--p-smooth-ms",
        type=float,
        default=None,
        metavar="MS",
        help="window for the start pressures (default 50 ms; 5 ms for noise-free pressure sensors)",
    )
    p.add_argument(
        "--signals",
        metavar="x,pa,pb",
        help="residuals on these signals (default: every one recorded); x alone for a position-only fit, the "
        "pressures then carried by the model",
    )
    p.add_argument("--no-offsets", action="store_true", help="do not fit the pressure sensors' offsets (take them 0)")
    p.add_argument(
        "--threads", type=int, default=None, metavar="N", help="threads for the Jacobian (default: the usable CPUs)"
    )
    p.add_argument(
        "--max-evals",
        type=int,
        default=50,
        metavar="N",
        help="residual evaluations per local fit (default 50)",
    )
    p.add_argument(
        "--scan-rounds",
        type=int,
        default=2,
        metavar="N",
        help="coordinate scans after the local fit, each restarting it from a better point (default 2; 0: none)",
    )
    p.add_argument(
        "--seed-offset",
        type=int,
        default=1000,
        metavar="N",
        help="closed-loop validation runs with the recording's seed + N (default 1000): a calibrated sim must not "
        "share the recording's noise",
    )
    p.add_argument("--no-figures", action="store_true", help="write no PNG figures")
    p.add_argument("--json", action="store_true", help="print identify.json's figures to stdout")
    p.set_defaults(handler=cmd_identify)


def _signals(text: str | None) -> tuple[str, ...] | None:
    sig = comma_names(text, "--signals", "some of x, pa, pb")
    if sig is None:
        return None
    for s in sig:
        if s not in SIGNALS:
            raise InputError(f"--signals {s}: expected a list of x, pa, pb")
    if "x" not in sig:
        raise InputError("--signals: the position x is needed (the segments start from it)")
    if ("pa" in sig) != ("pb" in sig):
        raise InputError("--signals: give both pressures or neither")
    return tuple(s for s in SIGNALS if s in sig)


def list_params() -> int:
    names = fittable_params()
    print("fittable PlantParams fields (bounds are the fields' own validation bounds):")
    for n in names:
        lo, hi = field_bounds(n, exclusive_step=0.0)
        left = "(" if field_bounds(n)[0] != lo else "["
        right = ")" if field_bounds(n)[1] != hi else "]"
        star = " (default group)" if n in DEFAULT_PARAMS else ""
        print(f"  {n:26s} {left}{lo:.4g}, {hi:.4g}{right}{star}")
    return 0


def cmd_identify(a: argparse.Namespace) -> int:
    if a.list_params:
        return list_params()
    names, signals = _check_args(a)
    recs, held = _recordings(a, signals)
    base = base_from(a.base, recs)
    check_base(base)
    threads = a.threads or default_threads()
    out = a.out or stamped_dir("identify")
    check_batch_dir(out, "rig identify", (REPORT_FILE,), replace=True)  # an earlier identify's files are replaced
    make_out_dir(out)  # bad input, before the fit
    settings = {
        "params": names,
        "segment_s": a.segment_s,
        "smooth_ms": {r.name: list(r.smooth_ms) for r in recs},
        "start_speed_mps": START_SPEED_MPS,
        "signals": {r.name: list(r.signals) for r in recs},
        "fit_offsets": not a.no_offsets,
        "threads": threads,
        "max_evals": a.max_evals,
        "scan_rounds": a.scan_rounds,
    }
    res = fit(
        recs,
        base,
        names,
        fit_offsets=not a.no_offsets,
        threads=threads,
        max_iter=a.max_evals,
        scan_rounds=a.scan_rounds,
    )
    figures = [] if a.no_figures else _fit_figures(res, recs, out, a.segment_s)
    validation = [_validate(r, res, base, out, a.seed_offset, figures, not a.no_figures) for r in held]
    bode = [] if a.no_figures else _bode(recs + held, res, base, out, a.seed_offset, figures)
    write_plant_fit(out / FIT_FILE, res, base, recs)
    write_json(out / JSON_FILE, res, base, settings, validation)
    (out / REPORT_FILE).write_text(report_markdown(res, base, recs, settings, validation, figures))
    if a.json:
        print((out / JSON_FILE).read_text())
        return 0
    _summary(res, validation, out)
    for b in bode:
        print(f"frequency response of {b['name']}: {b['figure']} (model against measured: median "
              f"{fmt_number(b['mismatch_db'])} dB over {b['points']} frequencies)")  # fmt: skip
    return 0


def _check_args(a: argparse.Namespace) -> tuple[list[str], tuple[str, ...] | None]:
    """The parameters to fit and the signals of the residuals; raises InputError for a bad option."""
    if not a.runs:
        raise InputError("rig identify: give at least one RUN_DIR (or --list-params)")
    for name, v in (("--segment-s", a.segment_s), ("--smooth-ms", a.smooth_ms), ("--p-smooth-ms", a.p_smooth_ms)):
        if v is not None and not v > 0:
            raise InputError(f"{name}: must be > 0, got {v}")
    for name, v, least in (
        ("--threads", a.threads, 1),
        ("--max-evals", a.max_evals, 2),
        ("--scan-rounds", a.scan_rounds, 0),
    ):
        if v is not None and v < least:
            raise InputError(f"{name}: must be >= {least}, got {v}")
    return parse_params(a.params), _signals(a.signals)


def _recordings(a: argparse.Namespace, signals: tuple[str, ...] | None) -> tuple[list[Recording], list[Recording]]:
    """The recordings to fit and the held-out ones, checked, cut into segments; raises InputError."""
    fit_paths = [Path(r) for r in a.runs]
    if set(map(Path.resolve, fit_paths)) & set(map(Path.resolve, a.validate)):
        raise InputError("--validate: a held-out run must not also be fitted")
    recs = [load_recording(r, signals) for r in fit_paths]
    held = [load_recording(r, signals) for r in a.validate]
    periods = {r.period_s for r in recs + held}
    if len(periods) > 1:
        raise InputError(f"runs: the control periods differ ({', '.join(f'{p:g} s' for p in sorted(periods))})")
    for r in recs + held:
        prepare(r, a.segment_s, a.smooth_ms, a.p_smooth_ms)
    return recs, held


def _fit_figures(res: FitResult, recs: list[Recording], out: Path, segment_s: float) -> list[str]:
    names = []
    prob = res.problem
    for i, r in enumerate(recs):
        name = f"fit_{safe_name(r.name)}.png"
        figure(
            out / name,
            r,
            prob.predict(res.theta, i),
            prob.predict(res.theta_base, i),
            prob.offsets(res.theta, i),
            f"{r.name}: measured and re-simulated (segments of {segment_s:g} s)",
        )
        names.append(name)
    return names


def _validate(
    r: Recording, res: FitResult, base: Base, out: Path, seed_offset: int, figures: list[str], with_figure: bool
) -> dict[str, Any]:
    """A held-out recording re-simulated open loop with the fitted and the base plant, and closed loop (its profile
    and controller on the calibrated and on the base-plant sim) when its record holds the profile."""
    values = res.overlay_params()
    say_stderr(f"validating on {r.name}: open loop per segment")
    fit_rms, th_fit, pfit = open_loop_rms(r, base, values)
    base_rms, th_base, pbase = open_loop_rms(r, base, {})
    v: dict[str, Any] = {"name": r.name, "open_loop": {"fit": fit_rms, "base": base_rms}, "seed_offset": seed_offset}
    if with_figure:
        name = f"validate_{safe_name(r.name)}.png"
        figure(
            out / name,
            r,
            pfit.predict(th_fit, 0),
            pbase.predict(th_base, 0),
            pfit.offsets(th_fit, 0),
            f"{r.name} (held out): measured and re-simulated",
        )
        figures.append(name)
    if not (r.record and (r.record.get("profile") or {}).get("loaded")):
        v["closed_loop_note"] = "No closed-loop check: the run has no record.json with its profile."
        return v
    say_stderr(f"validating on {r.name}: closed loop on the calibrated and on the base-plant sim")
    cal = closed_loop(r, base, values, out / f"closed_loop_{safe_name(r.name)}_calibrated", seed_offset)
    unc = closed_loop(r, base, {}, out / f"closed_loop_{safe_name(r.name)}_base", seed_offset)
    v["closed_loop"] = {
        "recorded": recorded_metrics(r),
        "calibrated": cal,
        "base": unc,
        "controller": cal["controller"],
        "seed": cal["seed"],
    }
    return v


def _bode(
    recs: list[Recording], res: FitResult, base: Base, out: Path, seed_offset: int, figures: list[str]
) -> list[dict[str, Any]]:
    """``bode_<recording>.png`` for each chirp or multisine recording whose record holds its profile: the measured
    response against that of the same profile run on the calibrated sim (rig/identify/bode.py)."""
    done = []
    for r in recs:
        loaded = ((r.record or {}).get("profile") or {}).get("loaded") or {}
        reference = loaded.get("reference") or {}
        if excitation_kind(reference) is None:
            continue
        say_stderr(f"frequency response of {r.name}: measured, and the same run on the calibrated sim")
        measured = response(read_signals(r.path), reference, r.period_s, str(r.path))
        sim_dir = out / f"bode_{safe_name(r.name)}_calibrated"
        closed_loop(r, base, res.overlay_params(), sim_dir, seed_offset)
        model = response(read_signals(sim_dir), reference, r.period_s, str(sim_dir))
        name = f"bode_{safe_name(r.name)}.png"
        bode_figure(out / name, measured, model, f"{r.name}: position per valve volt, measured and calibrated model")
        figures.append(name)
        done.append({"name": r.name, "figure": str(out / name), "points": len(measured.f_hz),
                     "mismatch_db": mismatch_db(measured, model)})  # fmt: skip
    return done


def read_signals(run_dir: Path) -> dict[str, np.ndarray]:
    """The columns a frequency response needs, from a run directory's ``signals.parquet``."""
    import pyarrow.parquet as pq

    table = pq.read_table(Path(run_dir) / "signals.parquet", columns=["ref_x_m", "u_v", "y_x_m"])
    return {k: table.column(k).to_numpy() for k in table.column_names}


def _summary(res: FitResult, validation: list[dict], out: Path) -> None:
    print(f"identified {len([p for p in res.params if p.value is not None])} of {len(res.params)} parameters:")
    for p in res.params:
        if p.value is None:
            print(f"  {p.name:22s} not determined: {p.reason}")
        else:
            note = "  (rugged cost: ± from the smoothed cost)" if p.note else ""
            print(f"  {p.name:22s} {fmt(p.value):>12s} ± {fmt(p.se):<10s} (base {fmt(p.base)}){note}")
    w = res.rms_sigma
    print(f"weighted residual rms (1 = sensor noise): base plant {w['base']:.4g}, fitted {w['fit']:.4g}")
    for name, d in res.rms.items():
        f = d["fit"]
        line = f"  {name}: rms x {f['x_m'] * 1e6:.1f} µm"
        if "pa_pa" in f:
            line += f", pa {f['pa_pa'] / 1e3:.2f} kPa, pb {f['pb_pa'] / 1e3:.2f} kPa"
        print(line)
    print(
        f"{res.evals} residual evaluations, {res.eval_ms_median:.1f} ms each (median), {res.iterations} iterations, "
        f"{res.wall_s:.1f} s"
    )
    for v in validation:
        ol = v["open_loop"]
        print(
            f"held out {v['name']}: open-loop rms x {ol['fit']['x_m'] * 1e6:.1f} µm calibrated, "
            f"{ol['base']['x_m'] * 1e6:.1f} µm base plant"
        )
        cl = v.get("closed_loop")
        if cl:
            rec, cal, unc = cl["recorded"], cl["calibrated"], cl["base"]
            for m in ("s1rms_mm", "s1m_mm"):
                if rec.get(m) and cal.get(m) is not None and unc.get(m) is not None:
                    e_cal = (cal[m] - rec[m]) / rec[m] * 100
                    e_unc = (unc[m] - rec[m]) / rec[m] * 100
                    print(
                        f"  {m}: recorded {rec[m]:.4g}, calibrated sim {cal[m]:.4g} ({e_cal:+.1f} %), "
                        f"base-plant sim {unc[m]:.4g} ({e_unc:+.1f} %)"
                    )
    print(f"written: {out / FIT_FILE}, {out / REPORT_FILE}, {out / JSON_FILE}", file=sys.stdout)
