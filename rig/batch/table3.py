"""Table 3 of the paper next to the simulated figures, and the paper-style figures (docs/experiments.md#table-3).

Written by ``rig suite`` beside ``summary.json`` when the suite runs any of the paper's cases
(``profiles/paper/*.yaml``, matched by profile name) with any of the paper's controllers.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rig.analysis.plots import suite_figures
from rig.core.formats import fmt_number
from rig.record.files import write_text
from rig.record.schema import ran_to_end

# Table 3 [P]: (s1rms_mm, s1m_mm, s1r_pct); None where the paper gives none. Footnotes: docs/experiments.md#table-3.
PAPER_TABLE3: dict[str, dict[str, tuple[float, float, float | None]]] = {
    "step": {"drc": (0.9668, 2.3513, None), "arc": (0.6185, 1.3575, None), "arnnc": (0.1536, 0.9155, None)},
    "sine_0125hz": {"drc": (0.5484, 1.5971, 0.609), "arc": (0.3368, 1.4914, 0.374), "arnnc": (0.1363, 0.6822, 0.151)},
    "sine_025hz": {"drc": (0.8539, 1.8367, 0.949), "arc": (0.6291, 1.6868, 0.699), "arnnc": (0.1901, 0.7952, 0.211)},
    "sine_05hz": {"drc": (2.6377, 4.2300, 2.931), "arc": (2.2976, 4.4103, 2.552), "arnnc": (0.5183, 1.2494, 0.575)},
    "load_5kg": {"drc": (1.2565, 2.3853, 1.396), "arc": (0.6429, 1.6848, 0.714), "arnnc": (0.2325, 0.8915, 0.273)},
    "load_8kg": {"drc": (1.5386, 0.2706, 1.709), "arc": (0.7242, 1.5843, 0.804), "arnnc": (0.2345, 0.9668, 0.261)},
    "disturbance_step": {
        "drc": (0.8655, 1.8874, 0.962),
        "arc": (0.5975, 2.0280, 0.664),
        "arnnc": (0.1784, 0.8193, 0.198),
    },
    "disturbance_sine": {
        "drc": (0.8624, 1.8269, 0.958),
        "arc": (0.6223, 2.1272, 0.691),
        "arnnc": (0.3211, 1.6719, 0.357),
    },
}
FOOTNOTES = {
    ("load_5kg", "arnnc", "s1r"): "†",  # 0.2325/90 = 0.258 %, not 0.273 %
    ("load_8kg", "drc", "s1m"): "‡",  # a max below the rms: almost certainly 2.706
    ("load_8kg", "arnnc", "s1m"): "§",  # repeats the step DRC s1rms: possibly a copy error
}
FOOTNOTE_TEXT = {
    "†": "paper's s1r 0.273 % does not match its s1rms (0.2325/90 = 0.258 %)",
    "‡": "paper's s1m 0.2706 mm is below its own s1rms: almost certainly 2.706 mm",
    "§": "paper's s1m 0.9668 mm repeats the step DRC s1rms: possibly a copy error",
}
PAPER_CONTROLLERS = ("drc", "arc", "arnnc")
#: the rig's own controller that goes past the paper; Table 3 compares it with the paper's ARNNC
PLUS = "arnnc_plus"

#: controller parameters that read an open point of the paper: (entry, the paper's literal value, what a different
#: value means, why one would). docs/readings.md; the study (rig study profiles/paper/study.yaml) chose the defaults.
READINGS: dict[str, tuple[str, Any, str, str]] = {
    "friction_at_reference": (
        "A26",
        False,
        "Coulomb friction term at the reference velocity ẋ1r",
        "at rest the steep tanh(v/0.01) at x̂2 makes ∂p/∂x2 positive, which holds a piston pressed onto a cushion "
        "there with the valve fully open",
    ),
    "acceleration_source": (
        "A7",
        "model",
        "another acceleration in ṗc",
        "the model acceleration is wrong under load; see docs/readings.md#a7",
    ),
    "declared_payload_kg": (
        "A13",
        0.0,
        "the declared payload in θ1 = 1/M, its bounds and DRC's fixed mass",
        "a designer knows the mass he bolted on; with Table 2's bounds 1/M of 5 or 8 kg lies outside them",
    ),
    "k2_scaling": (
        "A13",
        "none",
        "k2 scaled to keep the robust gain k2/θ1min when the θ1 bound moves",
        "without it the moved bound quadruples (5 kg) or sextuples (8 kg) the robust gain",
    ),
    "theta_min": ("A13", [0.41, -10.5, -7.5, -7.5], "θ bounds other than Table 2's", ""),
    "u_db_v": ("A19", 0.0, "a valve dead band in the inversion", "a spool's overlap leaves a dead band at 5 V"),
    "nn_in_acceleration": ("A25", False, "the p-network in the model acceleration", ""),
    "td_h0_s": (
        "A24",
        0.03,
        "a TD filter factor other than the usual reading's 0.03 s (the paper gives none)",
        "with 0.03 s the TD reports the slip velocity for ~60 ms after each stick and all three controllers show "
        "5–11 mm spikes; docs/readings.md#td-filter-factor",
    ),
}
CASE_TITLES = {
    "step": "Smoothed step ±90 mm",
    "sine_0125hz": "90 sin(0.25πt − 0.5π), free",
    "sine_025hz": "90 sin(0.5πt − 0.5π), free",
    "sine_05hz": "90 sin(πt − 0.5π), free",
    "load_5kg": "90 sin(0.5πt − 0.5π), 5 kg",
    "load_8kg": "90 sin(0.5πt − 0.5π), 8 kg",
    "disturbance_step": "90 sin(0.5πt − 0.5π), step disturbance",
    "disturbance_sine": "90 sin(0.5πt − 0.5π), sinusoidal disturbance",
}


def applies(summary: dict) -> bool:
    cases = {r["profile"] for r in summary["runs"]}
    return bool(cases & set(PAPER_TABLE3)) and bool(set(summary["controllers"]) & set(PAPER_CONTROLLERS))


def _f(v: Any, nd: int = 4) -> str:
    return fmt_number(v, decimals=nd)


def _ratio(a: Any, b: Any) -> str:
    return "–" if a is None or b in (None, 0) else f"{a / b:.2f}"


def _yes(v: bool | None) -> str:
    return "–" if v is None else ("yes" if v else "no")


def _params(run: dict) -> dict | None:
    """The controller parameters a run used, from its record (None when the record is not there)."""
    try:
        rec = json.loads((Path(run["out_dir"]) / "record.json").read_text())
        return rec["controller"]["params"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def readings_in_force(summary: dict) -> list[str]:
    """Lines on which readings of the paper the runs used where they differ from its literal text (per parameter:
    the controllers and cases), read from the runs' records."""
    found: dict[tuple[str, str], dict[str, set]] = {}
    for r in summary["runs"]:
        if r["controller"] not in PAPER_CONTROLLERS:
            continue
        params = _params(r)
        if params is None:
            continue
        for field, (_, literal, _, _) in READINGS.items():
            if field in params and params[field] != literal:
                v = json.dumps(params[field])
                found.setdefault((field, v), {"ctl": set(), "case": set()})
                found[(field, v)]["ctl"].add(r["controller"])
                found[(field, v)]["case"].add(r["profile"])
    if not found:
        return [
            "The paper's controllers ran with the literal reading of every open point listed in "
            "docs/readings.md (or their records were not found)."
        ]
    lines = [
        "Readings that differ from the paper's literal text or the usual reading (the shipped defaults of "
        "`profiles/paper/`, chosen by `rig study profiles/paper/study.yaml`; docs/readings.md):",
        "",
    ]
    cases_all = {r["profile"] for r in summary["runs"]}
    for (field, v), where in sorted(found.items()):
        entry, literal, meaning, why = READINGS[field]
        ctl = ", ".join(c.upper() for c in PAPER_CONTROLLERS if c in where["ctl"])
        cases = "all cases" if where["case"] == cases_all else ", ".join(sorted(where["case"]))
        lines.append(
            f"- {entry} `{field}: {v}` ({'usual reading' if entry == 'A24' else 'literal'}: `{json.dumps(literal)}`) "
            f"— {meaning}; {ctl}, {cases}" + (f". Why: {why}." if why else ".")
        )
    return lines


def table3_markdown(summary: dict) -> str:
    """Table 3 with the simulated values beside the paper's, the ARNNC ratios and the goal checks."""
    runs = {(r["profile"], r["controller"]): r for r in summary["runs"]}
    ctls = list(summary["controllers"])
    cases = [c for c in PAPER_TABLE3 if any((c, k) in runs for k in ctls)]
    # per case: the s1rms of the paper's three controllers (None where a run is missing), and the paper's values
    checks = [
        (case, {c: (runs.get((case, c)) or {}).get("metrics", {}).get("s1rms_mm") for c in PAPER_CONTROLLERS})
        for case in cases
    ]
    lines = _intro(summary) + _table(runs, ctls, cases)
    lines += _arnnc_ratios(checks if all(c in ctls for c in PAPER_CONTROLLERS) else [])
    if PLUS in ctls:
        lines += _plus_against_paper(runs, checks)
    bad = [r for r in summary["runs"] if not ran_to_end(r["outcome"], r.get("ended_by"))]
    if bad:
        lines += ["", "## Runs that did not complete", ""]
        lines += [f"- `{r['profile']}` × `{r['controller']}`: {r['outcome']} — {r['reason']}" for r in bad]
    lines.append("")
    return "\n".join(lines)


def _windows_text(windows_s: list | None) -> str:
    """Which metric windows the table's figures use: the paper's 12 s, or what the overrides made of it."""
    where = "from the measured position (docs/experiments.md#metrics)"
    if not windows_s:  # an older summary
        return f"each profile's metric window {where}"
    text = f"the last {' or '.join(f'{w:g} s' for w in windows_s)} {where}"
    return text + (", as the paper's" if windows_s == [12.0] else "; the paper's is 12 s")


def _intro(summary: dict) -> list[str]:
    return [
        f"# Table 3 on the simulated rig — suite `{summary['suite']}`",
        "",
        f"Seed {summary['seed'] if summary['seed'] is not None else 'from each profile'}; overrides: "
        f"{', '.join('`' + o + '`' for o in summary['overrides']) or 'none'}. "
        f"Metrics over {_windows_text(summary.get('metric_windows_s'))}. "
        "`sim/paper` is the ratio of the simulated s1rms to the paper's"
        + (f"; `{PLUS}` is compared with the paper's ARNNC." if PLUS in summary["controllers"] else "."),
        "",
        *readings_in_force(summary),
        "",
    ]


def _table(runs: dict, ctls: list[str], cases: list[str]) -> list[str]:
    """The table itself: per case and controller the simulated metrics beside the paper's, with its footnotes."""
    lines = [
        "| case | controller | outcome | s1rms sim | s1rms paper | sim/paper | s1m sim | s1m paper | "
        "s1r % sim | s1r % paper |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    used_notes: set[str] = set()
    for case in cases:
        for c in ctls:
            r = runs.get((case, c))
            if r is None:
                continue
            m = r.get("metrics") or {}
            pv = PAPER_TABLE3[case].get(c) or (PAPER_TABLE3[case].get("arnnc") if c == PLUS else None)
            notes = {k: FOOTNOTES.get((case, c, k), "") for k in ("s1m", "s1r")}
            used_notes.update(n for n in notes.values() if n)
            s1r_sim = m.get("s1r_pct") if case != "step" else None
            lines.append(
                f"| {CASE_TITLES[case]} | {c} | {r['outcome']} | {_f(m.get('s1rms_mm'))} | "
                f"{_f(pv[0]) if pv else ''} | {_ratio(m.get('s1rms_mm'), pv[0]) if pv else ''} | "
                f"{_f(m.get('s1m_mm'))} | {(_f(pv[1]) + notes['s1m']) if pv else ''} | {_f(s1r_sim, 3)} | "
                f"{(_f(pv[2], 3) + notes['s1r']) if pv and pv[2] is not None else ('–' if pv else '')} |"
            )
    return lines + [""] + [f"{n} {FOOTNOTE_TEXT[n]}.  " for n in sorted(used_notes)]


def _arnnc_ratios(checks: list[tuple[str, dict]]) -> list[str]:
    """ARNNC against ARC and DRC, simulated and the paper's, and whether the ordering and the paper's ARNNC hold
    (the table is empty unless the suite ran all three)."""
    lines = [
        "",
        "## ARNNC ratios (s1rms)",
        "",
        "| case | ARNNC/ARC sim | ARNNC/ARC paper | ARNNC/DRC sim | ARNNC/DRC paper | ARNNC < ARC < DRC | "
        "ARNNC ≤ paper |",
        "|---|---|---|---|---|---|---|",
    ]
    held_order = held_paper = 0
    for case, sim in checks:
        paper = PAPER_TABLE3[case]
        a, r_, d = sim["arnnc"], sim["arc"], sim["drc"]
        order = None if None in (a, r_, d) else (a < r_ < d)
        below = None if a is None else a <= paper["arnnc"][0]
        held_order += bool(order)
        held_paper += bool(below)
        lines.append(
            f"| {CASE_TITLES[case]} | {_ratio(a, r_)} | {_ratio(paper['arnnc'][0], paper['arc'][0])} | "
            f"{_ratio(a, d)} | {_ratio(paper['arnnc'][0], paper['drc'][0])} | {_yes(order)} | {_yes(below)} |"
        )
    if checks:
        lines += [
            "",
            f"Ordering ARNNC < ARC < DRC holds in {held_order} of {len(checks)} cases; ARNNC's s1rms is at or "
            f"below the paper's in {held_paper} of {len(checks)}.",
        ]
    return lines


def _plus_against_paper(runs: dict, checks: list[tuple[str, dict]]) -> list[str]:
    """arnnc_plus against the paper's ARNNC and against this rig's ARC and ARNNC."""
    lines = [
        "",
        f"## `{PLUS}` against the paper's ARNNC (s1rms)",
        "",
        f"| case | {PLUS} | paper ARNNC | ratio | ≤ paper | < ARC (sim) | ≤ 1.1 × ARNNC (sim) |",
        "|---|---|---|---|---|---|---|",
    ]
    met = [0, 0, 0]
    n = 0
    for case, sim in checks:
        paper_arnnc = PAPER_TABLE3[case]["arnnc"][0]
        x = ((runs.get((case, PLUS)) or {}).get("metrics") or {}).get("s1rms_mm")
        if x is None:
            lines.append(f"| {CASE_TITLES[case]} | – | {_f(paper_arnnc)} | – | – | – | – |")
            continue
        n += 1
        goals = [
            x <= paper_arnnc,
            sim["arc"] is not None and x < sim["arc"],
            sim["arnnc"] is not None and x <= 1.1 * sim["arnnc"],
        ]
        met = [m + bool(g) for m, g in zip(met, goals, strict=True)]
        lines.append(
            f"| {CASE_TITLES[case]} | {_f(x)} | {_f(paper_arnnc)} | {_ratio(x, paper_arnnc)} | "
            + " | ".join(_yes(g) for g in goals)
            + " |"
        )
    if n:
        lines += [
            "",
            f"`{PLUS}` is at or below the paper's ARNNC in {met[0]} of {n} cases, below this rig's ARC in "
            f"{met[1]} of {n}, and within 10 % of this rig's ARNNC in {met[2]} of {n}.",
        ]
    return lines


def controller_label(c: str) -> str:
    return c.upper() if c in PAPER_CONTROLLERS else c


def write_figures(summary: dict, out_dir: Path, errors: list[dict[str, str]] | None = None) -> list[Path]:
    """Paper-style PNGs (rig/analysis/plots.py): per case the tracking error of each controller on its own axes with the
    paper's 0–10 s and 30–40 s zooms (Figs. 4–11), the metric window and disturbances shaded, end-stop contact and
    trips marked; the step's reference and positions; the command u and θ̂ for one case. With ``errors``, a figure
    that fails is listed there and the others are drawn."""
    written = suite_figures(
        summary["runs"], summary["controllers"], Path(out_dir), list(PAPER_TABLE3), CASE_TITLES, controller_label,
        errors=errors,
    )  # fmt: skip
    return list(written)


def write_paper_report(summary: dict, out_dir: Path) -> tuple[list[Path], list[dict[str, str]]]:
    """Write ``table3.md`` and the figures (nothing if the suite is not the paper's); returns the paths written and
    the stages that failed (``{"stage", "error"}``): a stage that fails costs neither the others nor the suite."""
    if not applies(summary):
        return [], []
    out_dir = Path(out_dir)
    errors: list[dict[str, str]] = []
    written = []
    try:
        write_text(out_dir / "table3.md", table3_markdown(summary))
        written.append(out_dir / "table3.md")
    except Exception as e:  # noqa: BLE001 - listed in the summary, and the figures are still drawn
        errors.append({"stage": "table3.md", "error": f"{type(e).__name__}: {e}"})
    return written + write_figures(summary, out_dir, errors), errors
