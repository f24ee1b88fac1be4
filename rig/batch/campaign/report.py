"""What a campaign shows people: ``summary.md`` (per controller: n, pass fraction, mean / median / p95 of s1rms and
s1m, and plant by plant against the PID baseline; the worst runs with their swept values) and PNG figures (Agg
backend, headless): the distribution per controller, each metric against one swept parameter, and a heat map over
two grid axes.

Works on the campaign's rows (plain dicts: one per run, as in ``campaign.parquet``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from tabulate import tabulate

from rig.core.formats import count_of, fmt_number, runs_line
from rig.core.metrics import finite_or_none as _num
from rig.core.naming import safe_name
from rig.core.uut import UUT_KEYS
from rig.record.files import write_text
from rig.record.schema import ENDED, Outcome
from rig.record.units import unit_of

SUMMARY_METRICS = ("s1rms_mm", "s1m_mm")
#: at most this many "metric against a parameter" figures
MAX_PARAM_FIGURES = 8
#: the controller every other one is compared with plant by plant, when the campaign runs it
REFERENCE_CONTROLLER = "baseline"


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "median": None, "p95": None, "max": None}
    a = np.asarray(values, dtype=float)
    return {
        "mean": float(np.mean(a)),
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(np.max(a)),
    }


def _plant_means(rows: list[dict[str, Any]]) -> dict[tuple, tuple[float, set]]:
    """s1rms (mm) per plant — a campaign point of a profile — averaged over its seeds, with the seeds; ``inf`` for a
    plant with a run that has no s1rms (it ended before its metric window)."""
    runs: dict[tuple, dict[Any, float]] = {}
    for r in rows:
        v = _num(r.get("s1rms_mm"))
        runs.setdefault((r.get("profile"), r.get("point")), {})[r.get("seed")] = math.inf if v is None else v
    return {k: (float(np.mean(list(v.values()))), set(v)) for k, v in runs.items()}


def versus_reference(rows: list[dict[str, Any]], ref_rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Plant by plant, ``rows``' mean s1rms over the seeds against the reference controller's on the same plant
    and seeds: how many plants are at or below it, and the worst ratio (with its point). None without a plant in
    common. A plant where the reference has no s1rms is not compared."""
    mine, ref = _plant_means(rows), _plant_means(ref_rows)
    ratios = {}
    for plant, (v, seeds) in mine.items():
        if plant not in ref or ref[plant][1] != seeds or not math.isfinite(ref[plant][0]):
            continue
        ratios[plant] = v / ref[plant][0] if ref[plant][0] > 0.0 else (1.0 if v == 0.0 else math.inf)
    if not ratios:
        return None
    worst = max(ratios, key=lambda k: ratios[k])
    return {
        "plants": len(ratios),
        "at_or_below": sum(1 for r in ratios.values() if r <= 1.0),
        "worst_ratio": ratios[worst],
        "worst_profile": worst[0],
        "worst_point": worst[1],
    }


def controller_stats(rows: list[dict[str, Any]], by_profile: bool = False) -> list[dict[str, Any]]:
    """Per controller (and profile): n, outcome counts, pass fraction, statistics of s1rms and s1m, and (when the
    campaign runs :data:`REFERENCE_CONTROLLER`) the plant-by-plant comparison with it (``vs_reference``)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        g = (r.get("profile"), r["controller"]) if by_profile else (r["controller"],)
        groups.setdefault(g, []).append(r)
    out = []
    for g, rs in groups.items():
        counts: dict[str, int] = {k: sum(1 for r in rs if r.get("outcome") == k) for k in ENDED}
        entry: dict[str, Any] = {
            "controller": g[-1],
            "n": len(rs),
            **counts,
            "pass_fraction": counts[Outcome.PASS] / len(rs),
        }
        if by_profile:
            entry["profile"] = g[0]
        for m in SUMMARY_METRICS:
            vals = [v for v in (_num(r.get(m)) for r in rs) if v is not None]
            entry[m] = _stats(vals)
        ref = [r for r in rows if r["controller"] == REFERENCE_CONTROLLER]
        if ref and g[-1] != REFERENCE_CONTROLLER:
            entry["vs_reference"] = versus_reference(rs, ref)
        out.append(entry)
    return out


def _f(v: float | None) -> str:
    return fmt_number(v)


def _value(v: Any) -> str:
    """A swept value: 4 significant digits ("None" for a row without it)."""
    return "None" if v is None else fmt_number(v, significant=4)


def stats_table(stats: list[dict[str, Any]], fmt: str = "github") -> str:
    head = ["controller", "n", "pass", "PASS", "FAIL", "ERROR"]
    if stats and "profile" in stats[0]:
        head = ["profile", *head]
    for m in SUMMARY_METRICS:
        head += [f"{m} mean", f"{m} median", f"{m} p95"]
    compared = any("vs_reference" in s for s in stats)
    if compared:
        head += [f"plants <= {REFERENCE_CONTROLLER}", f"worst / {REFERENCE_CONTROLLER}"]
    body = []
    for s in stats:
        line = [s["controller"], s["n"], f"{s['pass_fraction']:.1%}", s["PASS"], s["FAIL"], s["ERROR"] + s["ABORTED"]]
        if "profile" in s:
            line = [s["profile"], *line]
        for m in SUMMARY_METRICS:
            line += [_f(s[m]["mean"]), _f(s[m]["median"]), _f(s[m]["p95"])]
        if compared:
            line += _versus_cells(s.get("vs_reference"), "vs_reference" in s)
        body.append(line)
    return tabulate(body, headers=head, tablefmt=fmt, disable_numparse=True)


def _versus_cells(v: dict[str, Any] | None, applies: bool) -> list[str]:
    if not applies:
        return ["–", "–"]  # the reference itself
    if v is None:
        return ["no plant in common", "–"]
    return [
        f"{v['at_or_below']} of {v['plants']}",
        f"{fmt_number(v['worst_ratio'], significant=3)} (point {v['worst_point']})",
    ]


def query_hint(parquet: Path) -> str:
    """A command that queries ``campaign.parquet`` with DuckDB's Python package (a dependency: ``pip install duckdb``
    brings no ``duckdb`` command), printed by ``rig campaign``; tests/batch/campaign/test_campaign.py runs it."""
    sql = f"select controller, count(*) runs, avg(s1rms_mm) mean_mm from '{parquet}' group by controller order by 1"
    return f'python -c "import duckdb; duckdb.sql(\\"{sql}\\").show()"'


def this_time(meta: dict[str, Any]) -> str:
    """What this invocation ran and how long it took; a resume that had nothing left to run says so (it said "0.0 s
    wall" as if the campaign had taken no time)."""
    now, before = meta["runs_this_time"], meta["runs_done_before"]
    if not now and before:
        return f"all {count_of(before, 'run')} done before (nothing left to run this time)"
    text = f"{count_of(now, 'run')} this time in {meta['wall_s']:.1f} s wall"
    return text + (f", {before} done before" if before else "")


def write_summary(rows: list[dict[str, Any]], meta: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    """Write ``summary.md``; return the statistics for ``summary.json``."""
    stats = controller_stats(rows)
    profiles = sorted({p for r in rows if (p := r.get("profile"))})
    per_profile = controller_stats(rows, by_profile=True) if len(profiles) > 1 else []
    c = meta["counts"]
    lines = [
        f"# Campaign `{meta['campaign']}`",
        "",
        runs_line(len(rows), meta["runs_planned"], c, of=" of ")
        + (" — interrupted" if meta["interrupted"] else "")
        + f"; {this_time(meta)}.",
        *_uut_lines(rows),
        "",
        "Pass fraction: the share of runs whose every criterion passed. s1 from the measured position over the "
        "profile's metric window (mm)."
        + (
            f" Plants <= {REFERENCE_CONTROLLER}: the campaign points (of each profile) where the controller's s1rms, "
            f"averaged over the seeds, is at or below {REFERENCE_CONTROLLER}'s on the same plant and seeds; worst: the "
            "largest such ratio (a run without s1rms counts as infinite)."
            if any("vs_reference" in s for s in stats)
            else ""
        ),
        "",
        stats_table(stats),
        "",
    ]
    if per_profile:
        lines += ["## Per profile", "", stats_table(per_profile), ""]
    lines += _worst_runs(rows, stats, meta.get("swept_columns", []))
    lines += _errors(rows)
    write_text(out_dir / "summary.md", "\n".join(lines))
    return {"controllers": stats, "per_profile": per_profile}


def _uut_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The runs' unit under test, operator and station, each value with its count of runs when the rows differ (a
    --resume with another --dut); nothing when no row has them (rows written before the rig recorded them)."""
    if not any(k in r for r in rows for k in UUT_KEYS):
        return []
    words = []
    for k in UUT_KEYS:
        counts: dict[str, int] = {}
        for r in rows:
            v = r.get(k) or "not given"
            counts[v] = counts.get(v, 0) + 1
        shown = list(counts) if len(counts) == 1 else [f"{v} ({count_of(n, 'run')})" for v, n in counts.items()]
        words.append(f"{'DUT' if k == 'dut' else k} {', '.join(shown)}")
    return ["", f"Unit under test: {' · '.join(words)}."]


def _worst_runs(rows: list[dict[str, Any]], stats: list[dict[str, Any]], swept: list[str]) -> list[str]:
    """The three runs of each controller with the largest s1rms, with their swept values."""
    worst = []
    for s in stats:
        rs = [r for r in rows if r["controller"] == s["controller"] and _num(r.get("s1rms_mm")) is not None]
        rs.sort(key=lambda r: -float(r["s1rms_mm"]))
        for r in rs[:3]:
            vals = ", ".join(f"{k}={_value(r.get(k))}" for k in swept)
            worst.append(
                f"- `{r['controller']}` {r['profile']} seed {r['seed']}: s1rms {_f(r['s1rms_mm'])} mm, s1m "
                f"{_f(r.get('s1m_mm'))} mm, {r['outcome']}" + (f" — {vals}" if vals else "") + f" (key `{r['key']}`)"
            )
    return ["## Worst runs (by s1rms)", "", *worst, ""] if worst else []


def _errors(rows: list[dict[str, Any]], listed: int = 20) -> list[str]:
    bad = [r for r in rows if r.get("outcome") in (Outcome.ERROR, Outcome.ABORTED)]
    if not bad:
        return []
    lines = ["## Errors", ""]
    lines += [
        f"- `{r['controller']}` {r['profile']} seed {r['seed']} (key `{r['key']}`): {r['outcome']} — {r.get('reason')}"
        for r in bad[:listed]
    ]
    if len(bad) > listed:
        lines.append(f"- … and {len(bad) - listed} more (campaign.parquet, outcome = 'ERROR')")
    return lines + [""]


def axis_label(field: str) -> str:
    """A figure axis's label: the field and its unit (from the name's suffix, as everywhere in the rig):
    ``plant.params.fc_ext_n (N)``, ``s1rms_mm (mm)``; a factor or a count without a unit is its name alone."""
    unit = unit_of(field.rsplit(".", 1)[-1])
    return f"{field} ({unit})" if unit and unit != "1" else field


def write_figures(
    rows: list[dict[str, Any]], swept: list[str], grid: list[str], out_dir: Path, metric: str = "s1rms_mm"
) -> list[str]:
    """The PNG figures of a campaign; returns their file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if _num(r.get(metric)) is not None]
    if not ok:
        return []
    ctls = list(dict.fromkeys(r["controller"] for r in ok))
    colours = {c: f"C{i % 10}" for i, c in enumerate(ctls)}
    written = []

    # distribution per controller: box and the runs as a strip
    fig, ax = plt.subplots(figsize=(1.6 + 1.4 * len(ctls), 4.2))
    data = [[float(r[metric]) for r in ok if r["controller"] == c] for c in ctls]
    ax.boxplot(data, tick_labels=ctls, showfliers=False, widths=0.5)
    rng = np.random.default_rng(0)
    for i, d in enumerate(data):
        ax.scatter(i + 1 + rng.uniform(-0.15, 0.15, len(d)), d, s=8, alpha=0.5, color=colours[ctls[i]], zorder=3)
    flat = [v for d in data for v in d]
    if flat and min(flat) > 0 and max(flat) / min(flat) > 20:
        ax.set_yscale("log")
    ax.set_ylabel(axis_label(metric))
    ax.set_title(f"{metric} per controller ({len(ok)} runs)")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "fig_distribution.png", dpi=110)
    plt.close(fig)
    written.append("fig_distribution.png")

    # the metric against each numeric swept parameter
    numeric = [c for c in swept if all(_num(r.get(c)) is not None for r in ok)]
    for col in numeric[:MAX_PARAM_FIGURES]:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        xs_all = sorted({float(r[col]) for r in ok})
        discrete = len(xs_all) <= 24
        for c in ctls:
            rs = [r for r in ok if r["controller"] == c]
            x = np.array([float(r[col]) for r in rs])
            y = np.array([float(r[metric]) for r in rs])
            if discrete:
                ux = np.array(sorted(set(x)))
                med = np.array([np.median(y[x == u]) for u in ux])
                lo = np.array([np.min(y[x == u]) for u in ux])
                hi = np.array([np.max(y[x == u]) for u in ux])
                ax.plot(ux, med, "o-", color=colours[c], label=f"{c} (median)")
                ax.fill_between(ux, lo, hi, color=colours[c], alpha=0.2, lw=0)
            else:
                ax.scatter(x, y, s=7, alpha=0.35, color=colours[c])
                edges = np.quantile(x, np.linspace(0, 1, 9))
                centres, meds = [], []
                for a, b in zip(edges[:-1], edges[1:], strict=True):
                    sel = (x >= a) & (x <= b)
                    if np.any(sel):
                        centres.append(0.5 * (a + b))
                        meds.append(float(np.median(y[sel])))
                ax.plot(centres, meds, "-", color=colours[c], lw=2, label=f"{c} (binned median)")
        ax.set_xlabel(axis_label(col))
        ax.set_ylabel(axis_label(metric))
        band = "band: min–max over seeds and other points" if discrete else "points: runs"
        ax.set_title(f"{metric} against {col}\n({band})", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.tight_layout()
        name = f"fig_{metric}_vs_{safe_name(col)}.png"
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        written.append(name)

    # heat map over the first two numeric grid axes, one panel per controller
    gnum = [c for c in grid if c in numeric]
    if len(gnum) >= 2:
        a, b = gnum[0], gnum[1]
        av = sorted({float(r[a]) for r in ok})
        bv = sorted({float(r[b]) for r in ok})
        fig, axes = plt.subplots(1, len(ctls), figsize=(0.6 + 3.6 * len(ctls), 3.6), squeeze=False)
        for ax, c in zip(axes[0], ctls, strict=True):
            grid_m = np.full((len(bv), len(av)), np.nan)
            for i, b_val in enumerate(bv):
                for j, a_val in enumerate(av):
                    vals = [float(r[metric]) for r in ok if r["controller"] == c and r[a] == a_val and r[b] == b_val]
                    if vals:
                        grid_m[i, j] = float(np.mean(vals))
            im = ax.imshow(grid_m, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(av)), [f"{v:.3g}" for v in av], rotation=45, fontsize=7)
            ax.set_yticks(range(len(bv)), [f"{v:.3g}" for v in bv], fontsize=7)
            ax.set_xlabel(axis_label(a), fontsize=8)
            ax.set_ylabel(axis_label(b), fontsize=8)
            ax.set_title(f"{c}: mean {axis_label(metric)}", fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
        fig.tight_layout()
        name = f"fig_{metric}_heatmap.png"
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        written.append(name)
    return written
