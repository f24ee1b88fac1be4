"""What ``rig identify`` writes: ``plant_fit.yaml`` (the overlay), ``identify.md``, ``identify.json`` and figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rig.core.formats import fmt_number
from rig.identify.base import Base
from rig.identify.fit import FitResult
from rig.identify.recordings import Recording
from rig.record import files as records

FIT_FILE = "plant_fit.yaml"
REPORT_FILE = "identify.md"
JSON_FILE = "identify.json"

# how each signal is shown: column of pred/y, label, unit scale, unit
_SIGNALS = (("x", 0, "position", 1e3, "mm"), ("pa", 1, "pa", 1e-3, "kPa"), ("pb", 2, "pb", 1e-3, "kPa"))


def fmt(v: float | None) -> str:
    """A parameter's value or standard error in the report: 4 significant digits, scientific outside
    [1e-3, 1e5)."""
    return fmt_number(v, significant=4, exponent_outside=(1e-3, 1e5))


def write_plant_fit(path: Path, res: FitResult, base: Base, recordings: list[Recording]) -> None:
    """The overlay (only the determined values), with its provenance beside it."""
    lines = [
        f"# rig identify, {records.utc_now()}: fitted to {', '.join(r.name for r in recordings)}",
        f"# relative to the base plant of {base.source} (preset {base.preset}"
        + (f", params {base.params}" if base.params else "")
        + ")",
        "# use: rig run PROFILE --plant-fit plant_fit.yaml (rig suite too), or the plant: section in a station file",
        "plant:",
        "  params:",
    ]
    det = [p for p in res.params if p.value is not None]
    for p in det:
        lines.append(f"    {p.name}: {p.value!r}  # ± {fmt(p.se)} (base {fmt(p.base)})")
    if not det:
        lines[-1] = "  params: {}"
    ident = {
        "utc": records.utc_now(),
        "recordings": [str(r.path) for r in recordings],
        "base": {"source": base.source, "preset": base.preset, "params": base.params},
        "standard_errors": {p.name: p.se for p in det},
        "not_determined": {p.name: p.reason for p in res.params if p.value is None},
        "weighted_rms": res.rms_sigma,
    }
    text = "\n".join(lines) + "\n" + yaml.safe_dump({"identified": ident}, sort_keys=False, width=200)
    records.write_text(path, text)


def _corr_pairs(res: FitResult, k: int = 6) -> list[tuple[str, str, float]]:
    c = np.asarray(res.stats["corr"])
    labels = res.labels
    pairs = []
    for i in range(len(labels)):
        for j in range(i + 1, len(labels)):
            if math.isfinite(c[i, j]):
                pairs.append((labels[i], labels[j], float(c[i, j])))
    pairs.sort(key=lambda t: -abs(t[2]))
    return pairs[:k]


def _rms_table(
    rms: dict[str, dict[str, dict[str, float]]], cols=("base", "fit"), names=("base plant", "fitted")
) -> list[str]:
    out = [
        "| recording | signal | " + " | ".join(f"rms, {n}" for n in names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for rec, d in rms.items():
        for key, label, scale, unit in (
            ("x_m", "position", 1e6, "µm"),
            ("pa_pa", "pa", 1e-3, "kPa"),
            ("pb_pa", "pb", 1e-3, "kPa"),
        ):
            if key in d[cols[0]]:
                vals = " | ".join(f"{d[c][key] * scale:.4g} {unit}" for c in cols)
                out.append(f"| {rec} | {label} | {vals} |")
    return out


def report_markdown(
    res: FitResult,
    base: Base,
    recordings: list[Recording],
    settings: dict[str, Any],
    validation: list[dict[str, Any]],
    figures: list[str],
) -> str:
    """``identify.md``: the recordings, the method, the parameters, the residuals, the conditioning, the cost, the
    validation on held-out recordings and the figures."""
    lines = _recordings(recordings, base) + _method(res, settings) + _parameters(res)
    lines += _residuals_and_conditioning(res) + _cost(res, recordings, settings)
    if validation:
        lines += ["", "## Validation on held-out recordings", ""]
        for v in validation:
            lines += _validation(v)
    if figures:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def _recordings(recordings: list[Recording], base: Base) -> list[str]:
    lines = [
        "# Plant identification",
        "",
        f"Written by `rig identify` on {records.utc_now()}. Fitted values are in [{FIT_FILE}]({FIT_FILE}) "
        "(only those the data determine); `rig run PROFILE --plant-fit plant_fit.yaml` runs a profile on the "
        "calibrated sim.",
        "",
        "## Recordings",
        "",
        "| recording | duration | controller | backend | signals | segments |",
        "|---|---|---|---|---|---|",
    ]
    for r in recordings:
        rec = r.record or {}
        lines.append(
            f"| {r.name} | {r.duration_s:.3g} s | {(rec.get('controller') or {}).get('name', '?')} | "
            f"{(rec.get('backend') or {}).get('name', '?')} | {', '.join(r.signals)} | {len(r.starts) - 1} |"
        )
    params = f", params `{base.params}`" if base.params else ""
    return lines + ["", f"Base plant: {base.source}, preset `{base.preset}`{params}.", ""]


def _method(res: FitResult, settings: dict[str, Any]) -> list[str]:
    prob = res.problem
    smoothing = ", ".join(f"{k}: {v[0]:g} and {v[1]:g} ms" for k, v in settings["smooth_ms"].items())
    return [
        "## Method",
        "",
        f"Output error on the recorded command: the truth kernels re-simulate each recording driven by its `u_v`, in "
        f"segments of about {settings['segment_s']:g} s (multiple shooting), each started from the measured state. "
        "Position and velocity at a segment start come from a cubic Savitzky–Golay fit of the measured position, "
        f"the pressures from one of the measured pressures ({smoothing}); the states "
        "no sensor measures (chamber temperatures, LuGre bristle deflection, spool position and rate) carry over from "
        "the end of the previous segment's simulation, and start the first at the rig's initial state. Segment "
        "boundaries sit where the piston moves fastest (at least "
        f"{settings['start_speed_mps'] * 1e3:g} mm/s). Residuals: position and both pressures, each divided by its "
        f"declared sensor noise with quantisation (σx = {prob.sigma_x * 1e6:.3g} µm, σp = {prob.sigma_p:.3g} Pa). "
        "`scipy.optimize.least_squares` (trust region, the fields' own validation bounds, x_scale), then coordinate "
        "scans that restart it from any better point. Standard errors: the larger of the Gauss–Newton and the "
        "cluster-robust (segments as clusters) estimate from the Jacobian at the solution (central differences).",
        "",
    ]


def _parameters(res: FitResult) -> list[str]:
    """Each parameter's base and fitted value ± its standard error (notes on a rugged cost below), then the
    pressure sensors' offsets."""
    lines = [
        "## Parameters",
        "",
        "| parameter | base | fitted | ± standard error | change | status |",
        "|---|---|---|---|---|---|",
    ]
    notes = []
    for p in res.params:
        if p.value is None:
            lines.append(f"| `{p.name}` | {fmt(p.base)} | not determined | – | – | {p.reason} |")
            continue
        ch = (p.value - p.base) / p.base * 100 if p.base else math.nan
        mark = ""
        if p.note:
            notes.append(f"`{p.name}`: {p.note}.")
            mark = f" [{len(notes)}]"
        lines.append(
            f"| `{p.name}` | {fmt(p.base)} | {fmt(p.value)} | {fmt(p.se)} | "
            f"{'' if math.isnan(ch) else f'{ch:+.1f} %'} | determined{mark} |"
        )
    for i, n in enumerate(notes, 1):
        lines += ["", f"[{i}] {n}"]
    if res.offsets:
        lines += ["", "Pressure-sensor offsets (fitted per recording, not part of the plant):", ""]
        lines += ["| recording | pa offset | pb offset |", "|---|---|---|"]
        for name, (oa, sa, ob, sb) in res.offsets.items():
            lines.append(f"| {name} | {oa:.0f} ± {sa:.0f} Pa | {ob:.0f} ± {sb:.0f} Pa |")
    return lines


def _residuals_and_conditioning(res: FitResult) -> list[str]:
    st = res.stats
    n = len(res.labels)
    return [
        "",
        "## Residuals",
        "",
        f"Weighted rms of all residuals (1 = the declared sensor noise): base plant {res.rms_sigma['base']:.4g}, "
        f"fitted {res.rms_sigma['fit']:.4g}.",
        "",
        *_rms_table(res.rms),
        "",
        "## Conditioning",
        "",
        f"Scaled Jacobian ({res.problem.n_rows} residuals × {n} parameters): rank {st['rank']} of {n}, condition "
        f"number {st['condition']:.3g}; singular values "
        + ", ".join(f"{v:.3g}" for v in np.asarray(st["singular_values"]))
        + ".",
        "",
        "Most correlated pairs:",
        "",
        "| parameter | parameter | correlation |",
        "|---|---|---|",
        *[f"| `{a}` | `{b}` | {c:+.3f} |" for a, b, c in _corr_pairs(res)],
    ]


def _cost(res: FitResult, recordings: list[Recording], settings: dict[str, Any]) -> list[str]:
    return [
        "",
        "## Cost",
        "",
        f"{res.evals} residual evaluations, median {res.eval_ms_median:.1f} ms each "
        f"({sum(r.n for r in recordings)} ticks re-simulated per evaluation), {res.iterations} iterations, "
        f"{res.wall_s:.1f} s in all, {settings['threads']} thread(s).",
    ]


def _validation(v: dict[str, Any]) -> list[str]:
    """One held-out recording: open loop per segment, and closed loop against what was recorded."""
    lines = [
        f"### {v['name']}",
        "",
        "Open loop, per segment (the sensors' offsets fitted, the plant fixed):",
        "",
        *_rms_table({v["name"]: v["open_loop"]}, ("base", "fit"), ("base plant", "calibrated")),
    ]
    cl = v.get("closed_loop")
    if cl:
        lines += [
            "",
            f"Closed loop: the recorded profile and controller ({cl['controller']}) on the simulated plant, "
            f"seed {cl['seed']} (the recording's + {v['seed_offset']}):",
            "",
            "| metric | recorded | calibrated sim | error | base-plant sim | error |",
            "|---|---|---|---|---|---|",
        ]
        for m in ("s1rms_mm", "s1m_mm"):
            rec_v = cl["recorded"].get(m)
            row = [f"| {m} | {fmt(rec_v)}"]
            for key in ("calibrated", "base"):
                got = cl[key].get(m)
                err = (got - rec_v) / rec_v * 100 if (got is not None and rec_v) else None
                row.append(f"{fmt(got)} | {'–' if err is None else f'{err:+.1f} %'}")
            lines.append(" | ".join(row) + " |")
    elif v.get("closed_loop_note"):
        lines += ["", v["closed_loop_note"]]
    return lines + [""]


def write_json(path: Path, res: FitResult, base: Base, settings: dict, validation: list[dict]) -> None:
    st = res.stats
    records.write_json(
        path,
        {
            "base": {"source": base.source, "preset": base.preset, "params": base.params},
            "settings": settings,
            "params": [p.__dict__ for p in res.params],
            "offsets_pa": {k: {"pa": v[0], "pa_se": v[1], "pb": v[2], "pb_se": v[3]} for k, v in res.offsets.items()},
            "rms": res.rms,
            "weighted_rms": res.rms_sigma,
            "rank": st["rank"],
            "condition": st["condition"],
            "singular_values": st["singular_values"],
            "labels": res.labels,
            "correlation": np.asarray(st["corr"]).tolist(),
            "evals": res.evals,
            "eval_ms_median": res.eval_ms_median,
            "iterations": res.iterations,
            "wall_s": res.wall_s,
            "validation": validation,
        },
    )


def figure(
    path: Path, rec: Recording, fitted: np.ndarray, basepred: np.ndarray, offsets: tuple[float, float], title: str
) -> None:
    """Measured against re-simulated position and pressures (and the position residual) of one recording."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = rec.n
    step = max(1, n // 20000)
    t = np.arange(n)[::step] * rec.period_s
    rows = [s for s in _SIGNALS if s[0] in rec.signals]
    fig, axes = plt.subplots(len(rows) + 1, 1, figsize=(11, 2.3 * (len(rows) + 1)), sharex=True)
    oa, ob = offsets
    for ax, (sig, j, label, scale, unit) in zip(axes, rows, strict=False):
        off = 0.0 if sig == "x" else (oa if sig == "pa" else ob)
        ax.plot(t, (rec.y[::step, j] - off) * scale, color="0.55", lw=0.8, label="measured")
        ax.plot(t, fitted[::step, j] * scale, color="C0", lw=0.8, label="re-simulated, fitted")
        ax.plot(t, basepred[::step, j] * scale, color="C1", lw=0.6, ls="--", label="re-simulated, base plant")
        ax.set_ylabel(f"{label} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax = axes[-1]
    ax.plot(t, (rec.y[::step, 0] - fitted[::step, 0]) * 1e6, color="C0", lw=0.6, label="fitted")
    ax.plot(t, (rec.y[::step, 0] - basepred[::step, 0]) * 1e6, color="C1", lw=0.5, alpha=0.6, label="base plant")
    lim = max(1.0, 6 * float(np.std((rec.y[1:, 0] - fitted[1:, 0]) * 1e6)))
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("x residual (µm)")
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
