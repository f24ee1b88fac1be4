"""``readings.md``: the study's result as a document, one section function per part of it."""

from __future__ import annotations

from typing import Any

from rig.batch.study.spec import RULE_TEXT, GeneralisationSpec, ReadingSpec, Study, VariantsSpec, WarmStartSpec
from rig.batch.table3 import CASE_TITLES, PAPER_CONTROLLERS, PAPER_TABLE3
from rig.core.formats import fmt_number, set_text


def _f(v: float | None, nd: int = 3) -> str:
    return fmt_number(v, decimals=nd)


def _seeds(seeds: list[int]) -> str:
    return ", ".join(map(str, seeds))


def readings_markdown(study: Study, result: dict[str, Any]) -> str:
    """The whole document: the header, then each section the analysis holds (readings, variants, the variants on
    the extra cases, generalisation, warm start)."""
    spec = study.spec
    an = result["analysis"]
    cases = [p.name for p in study.cases]
    lines = _header(study, result)
    if an.get("readings"):
        lines += _readings(spec.readings, an, cases, spec.seeds)
    if an.get("variants"):
        assert spec.variants is not None
        lines += _variants(spec.variants, an["variants"], cases, spec.seeds)
    if an.get("variants_extra") and spec.variants and spec.variants.extra_cases:
        lines += _variants_extra(spec.variants, an["variants_extra"])
    if an.get("generalisation"):
        assert spec.generalisation is not None
        lines += _generalisation(spec.generalisation, an["generalisation"])
    if an.get("warm_start"):
        assert spec.warm_start is not None
        lines += _warm_start(spec.warm_start, an["warm_start"])
    return "\n".join(lines)


def _header(study: Study, result: dict[str, Any]) -> list[str]:
    spec = study.spec
    n_read = sum(1 for r in result["runs"] if r.get("section") == "readings")
    lines = [
        f"# Readings study `{spec.name}`",
        "",
        f"`rig study {result['source']}"
        + "".join(f" --set {o}" for o in result.get("overrides") or [])
        + f"`: {len(result['runs'])} runs ({n_read} for the readings) in "
        f"{result['wall_s']:.0f} s wall, {result['jobs']} worker processes "
        f"(the runs' own wall times add up to {result.get('run_wall_sum_s', 0):.0f} s); seeds "
        f"{_seeds(spec.seeds)}; cases of `{spec.suite}`; s1rms over the last 12 s from the measured position. "
        "Each reading is applied on a clean base: every parameter any reading sets is reset to the controller's "
        "default first (`shipped` applies nothing: the profiles as shipped).",
        "",
        "**Rule** (the defaults of `profiles/paper/` are the winner): readings ranked by "
        + ", then ".join(RULE_TEXT[k] for k in spec.rule)
        + ".",
        "",
    ]
    if result.get("interrupted"):
        lines += ["**Interrupted**: the figures below cover only the runs that finished.", ""]
    return lines


def _readings(readings: list[ReadingSpec], an: dict[str, Any], cases: list[str], seeds: list[int]) -> list[str]:
    """The ranking of the readings, the winner, then one table per reading."""
    specs = {r.name: r for r in readings}
    lines = [
        "## Readings",
        "",
        f"Ordering: cases with ARNNC < ARC < DRC, per seed (of {len(cases)}). ≤ paper: cases with ARNNC at or below "
        f"the paper's s1rms, per seed. Within 2×: runs (of all controllers) with s1rms ≤ 2× the paper's.",
        "",
        "| rank | reading | entry | literal | ordering per seed | ARNNC ≤ paper per seed | within 2× | ERROR |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, name in enumerate(an["ranking"]):
        s, r = an["readings"][name], specs[name]
        literal = "(as shipped)" if r.shipped else ("yes" if r.literal else "no")
        lines.append(
            f"| {i + 1} | `{name}` | {r.label or '–'} | {literal} | "
            f"{' / '.join(str(s['ordering_per_seed'][k]) for k in seeds)} | "
            f"{' / '.join(str(s['arnnc_at_or_below_paper_per_seed'][k]) for k in seeds)} | "
            f"{s['within_2x']}/{s['runs']} | {s['errors']} |"
        )
    diffs = an.get("shipped_differs", [])
    if diffs:
        shipped = (
            f"The profiles as shipped differ from it in {len(diffs)} parameters, e.g. {diffs[0]}; "
            "`shipped` is ranked apart."
        )
    else:
        shipped = "`profiles/paper/` ships exactly this reading (every controller parameter of every case)."
    lines += ["", f"**Winner under the rule: `{an['winner']}`.** " + shipped, ""]
    for name in an["ranking"]:
        lines += _reading(specs[name], an["readings"][name], cases)
    return lines


def _sets(values: dict[str, Any]) -> str:
    return ", ".join(f"`{k}: {set_text(v)}`" for k, v in values.items())


def _reading(r: ReadingSpec, s: dict[str, Any], cases: list[str]) -> list[str]:
    """One reading: what it is and sets, and per case the medians beside the paper's, what failed and why."""
    lines = [f"### `{r.name}`", ""]
    if r.description:
        lines += [r.description, ""]
    if r.why:
        lines += [f"Why read it so: {r.why}", ""]
    if r.set or r.set_for:
        lines += ["Sets: " + _sets(r.set) + "".join(f"; for `{c}`: " + _sets(d) for c, d in r.set_for.items()), ""]
    lines += [
        "| case | DRC | ARC | ARNNC | paper D / A / N | fails | physical reason (worst run) |",
        "|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        med = s["s1rms_median"].get(case, {})
        p = PAPER_TABLE3.get(case, {})
        f = s["cases"].get(case)
        paper = " / ".join(_f(p[c][0]) for c in PAPER_CONTROLLERS) if p else "–"
        lines.append(
            f"| {CASE_TITLES.get(case, case)} | "
            + " | ".join(_f(med.get(c)) for c in PAPER_CONTROLLERS)
            + f" | {paper} | "
            + ("; ".join(f["failed"]) if f else "–")
            + " | "
            + (f"{f['run']}: {f['why']}" if f else "")
            + " |"
        )
    return lines + ["", "s1rms in mm, median over the seeds.", ""]


def _variants(v: VariantsSpec, variants: dict[str, Any], cases: list[str], seeds: list[int]) -> list[str]:
    """Each modification's goals, the first variant per case, and each variant per case."""
    lines = [
        f"## `{v.controller}`: each modification's effect",
        "",
        f"On the profiles as shipped; `all` is `{v.controller}` with its defaults, every other row one change to "
        f"them. Goals per case × seed: at or below the paper's ARNNC, below the shipped `arc`, no more than 10 % "
        f"above the shipped `arnnc`.",
        "",
        "| variant | sets | ≤ paper ARNNC | < ARC | ≤ 1.1 × ARNNC | ERROR |",
        "|---|---|---|---|---|---|",
    ]
    for name, res in variants.items():
        g, n = res["goals"], res["goals"]["n"]
        lines.append(
            f"| `{name}` | {_sets(res['set']) or '–'} | {g['at_or_below_paper']}/{n} | {g['below_arc']}/{n} | "
            f"{g['within_10pct_of_arnnc']}/{n} | {g['errors']} |"
        )
    return lines + _first_variant(v, variants, cases, seeds) + _variants_per_case(variants, cases)


def _first_variant(v: VariantsSpec, variants: dict[str, Any], cases: list[str], seeds: list[int]) -> list[str]:
    first = next(iter(variants))
    res = variants[first]
    lines = [
        "",
        f"Per case, `{first}` (s1rms mm, seeds {_seeds(seeds)}; median of the shipped `arnnc`, `arc`):",
        "",
        f"| case | {v.controller} per seed | ARNNC | ARC | paper ARNNC | shortfall vs paper | what its signals show |",
        "|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        c = res["cases"][case]
        short = f"{c['median'] / c['paper_arnnc']:.2f}×" if c["median"] is not None and c["paper_arnnc"] else "–"
        lines.append(
            f"| {CASE_TITLES.get(case, case)} | {' / '.join(_f(x) for x in c['s1rms'])} | {_f(c['arnnc'])} | "
            f"{_f(c['arc'])} | {_f(c['paper_arnnc'])} | {short} | {c['why']} |"
        )
    return lines


def _variants_per_case(variants: dict[str, Any], cases: list[str]) -> list[str]:
    short_names = {c: c.replace("disturbance_", "dist_") for c in cases}
    lines = [
        "",
        "Each variant per case (s1rms mm, median over the seeds); the last column is the largest ratio to the "
        "paper's ARNNC:",
        "",
        "| variant | " + " | ".join(short_names[c] for c in cases) + " | worst / paper |",
        "|---|" + "---|" * (len(cases) + 1),
    ]
    for name, r in variants.items():
        per_case = [r["cases"][c] for c in cases]
        ratios = [c["median"] / c["paper_arnnc"] for c in per_case if c["median"] is not None and c["paper_arnnc"]]
        if ratios:
            lines.append(f"| `{name}` | " + " | ".join(_f(c["median"]) for c in per_case) + f" | {max(ratios):.2f}× |")
        else:
            lines.append(f"| `{name}` | " + " | ".join("–" for _ in cases) + " | – |")
    return lines + [""]


def _variants_extra(v: VariantsSpec, extra: dict[str, Any]) -> list[str]:
    xc = v.extra_cases
    lines = [
        f"Each variant beyond the paper's cases (seeds {_seeds(v.extra_seeds)}; s1rms mm): what a switch is for may "
        "only show in a long run or under a heavy load.",
        "",
        "| variant | " + " | ".join(f"`{c.name}`" for c in xc) + " |",
        "|---|" + "---|" * len(xc),
    ]
    for name, res in extra.items():
        lines.append(f"| `{name}` | " + " | ".join(_f(res.get(c.name)) for c in xc) + " |")
    return lines + [""] + [f"- `{c.name}`: {c.description}" for c in xc] + [""]


def _generalisation(g: GeneralisationSpec, general: dict[str, Any]) -> list[str]:
    lines = [
        "## Beyond the paper's cases",
        "",
        f"Controllers as shipped (no reading applied) on cases the defaults were not chosen on; seeds "
        f"{_seeds(g.seeds)}; s1rms mm (median).",
        "",
        "| case | what | " + " | ".join(g.controllers) + " |",
        "|---|---|" + "---|" * len(g.controllers),
    ]
    for case in g.cases:
        res = general[case.name]
        lines.append(
            f"| `{case.name}` | {case.description} | " + " | ".join(_f(res.get(c)) for c in g.controllers) + " |"
        )
    if any(c.overrides for c in g.cases):
        lines += ["", "Overrides per case:", ""] + [
            f"- `{c.name}`: " + ", ".join(f"`{o}`" for o in c.overrides) for c in g.cases if c.overrides
        ]
    errs = [(c.name, e) for c in g.cases for e in general[c.name]["errors"]]
    if errs:
        lines += ["", "Runs that ended ERROR:", ""] + [f"- `{n}` {e}" for n, e in errs]
    return lines + [""]


def _warm_start(w: WarmStartSpec, warm: dict[str, Any]) -> list[str]:
    lines = [
        "## Warm start",
        "",
        f"Per case × controller × seed s: a training run (seed s + {w.train_seed_offset}) leaves its learned "
        "state; a cold run and a run warm-started from that state (both seed s) are compared. s1rms (mm) over "
        "the first reference period, over 0–10 s, and over the final metric window. Goal: the first period "
        f"≥ {w.goal_ratio:g}× lower warm on every seed, with the final window no more than "
        f"{w.final_tolerance:.0%} worse than cold.",
        "",
        "| case | controller | seed | first period cold / warm | ratio | 0–10 s cold / warm | ratio | "
        "final cold / warm | final change | goal |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for res in warm.values():
        for i, p in enumerate(res["seeds"]):
            goal = ("met" if res["goal_met"] else "missed") if i == 0 else ""
            head = f"| {res['case']} | {res['controller']} | {p['seed']} | "
            if "error" in p:
                lines.append(head + f"{p['error']} | | | | | | {goal} |")
                continue
            lines.append(
                head + f"{_f(p['first_period'][0])} / {_f(p['first_period'][1])} | {_f(p['first_period_ratio'], 1)}× | "
                f"{_f(p['0_10s'][0])} / {_f(p['0_10s'][1])} | {_f(p['0_10s_ratio'], 1)}× | "
                f"{_f(p['final'][0])} / {_f(p['final'][1])} | {p['final_change']:+.1%} | {goal} |"
            )
    return lines + [""]
