"""``readings.md``: the study's result as a document."""

from __future__ import annotations

from typing import Any

from rig.batch.study.spec import RULE_TEXT, Study, _yaml
from rig.batch.table3 import CASE_TITLES, PAPER_CONTROLLERS, PAPER_TABLE3


def _f(v: float | None, nd: int = 3) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def readings_markdown(study: Study, result: dict[str, Any]) -> str:  # noqa: C901 - issue 17: to split
    spec = study.spec
    an = result["analysis"]
    cases = [p.name for p in study.cases]
    seeds = spec.seeds
    n_read = sum(1 for r in result["runs"] if r.get("section") == "readings")
    lines = [
        f"# Readings study `{spec.name}`",
        "",
        f"`rig study {result['source']}`: {len(result['runs'])} runs ({n_read} for the readings) in "
        f"{result['wall_s']:.0f} s wall, {result['jobs']} worker processes "
        f"(the runs' own wall times add up to {result.get('run_wall_sum_s', 0):.0f} s); seeds "
        f"{', '.join(map(str, seeds))}; cases of `{spec.suite}`; s1rms over the last 12 s from the measured position. "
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
    if an.get("readings"):
        n_cases = len(cases)
        lines += [
            "## Readings",
            "",
            f"Ordering: cases with ARNNC < ARC < DRC, per seed (of {n_cases}). ≤ paper: cases with ARNNC at or below "
            f"the paper's s1rms, per seed. Within 2×: runs (of all controllers) with s1rms ≤ 2× the paper's.",
            "",
            "| rank | reading | entry | literal | ordering per seed | ARNNC ≤ paper per seed | within 2× | ERROR |",
            "|---|---|---|---|---|---|---|---|",
        ]
        specs = {r.name: r for r in spec.readings}
        for i, name in enumerate(an["ranking"]):
            s = an["readings"][name]
            r = specs[name]
            lines.append(
                f"| {i + 1} | `{name}` | {r.label or '–'} | "
                f"{'(as shipped)' if r.shipped else ('yes' if r.literal else 'no')} | "
                f"{' / '.join(str(s['ordering_per_seed'][k]) for k in seeds)} | "
                f"{' / '.join(str(s['arnnc_at_or_below_paper_per_seed'][k]) for k in seeds)} | "
                f"{s['within_2x']}/{s['runs']} | {s['errors']} |"
            )
        lines += ["", f"**Winner under the rule: `{an['winner']}`.** "]
        diffs = an.get("shipped_differs", [])
        if diffs:
            lines[-1] += (
                f"The profiles as shipped differ from it in {len(diffs)} parameters, e.g. {diffs[0]}; "
                "`shipped` is ranked apart."
            )
        else:
            lines[-1] += "`profiles/paper/` ships exactly this reading (every controller parameter of every case)."
        lines.append("")
        for name in an["ranking"]:
            s = an["readings"][name]
            r = specs[name]
            lines += [f"### `{name}`", ""]
            if r.description:
                lines += [r.description, ""]
            if r.why:
                lines += [f"Why read it so: {r.why}", ""]
            sets = {**r.set}
            if sets or r.set_for:
                lines += [
                    "Sets: "
                    + ", ".join(f"`{k}: {_yaml(v)}`" for k, v in sets.items())
                    + "".join(
                        f"; for `{c}`: " + ", ".join(f"`{k}: {_yaml(v)}`" for k, v in d.items())
                        for c, d in r.set_for.items()
                    ),
                    "",
                ]
            lines += [
                "| case | DRC | ARC | ARNNC | paper D / A / N | fails | physical reason (worst run) |",
                "|---|---|---|---|---|---|---|",
            ]
            for case in cases:
                med = s["s1rms_median"].get(case, {})
                p = PAPER_TABLE3.get(case, {})
                f = s["cases"].get(case)
                lines.append(
                    f"| {CASE_TITLES.get(case, case)} | "
                    + " | ".join(_f(med.get(c)) for c in PAPER_CONTROLLERS)
                    + f" | {' / '.join(_f(p[c][0]) for c in PAPER_CONTROLLERS) if p else '–'} | "
                    + (("; ".join(f["failed"])) if f else "–")
                    + " | "
                    + ((f"{f['run']}: {f['why']}") if f else "")
                    + " |"
                )
            lines += ["", "s1rms in mm, median over the seeds.", ""]
    if an.get("variants"):
        v = spec.variants
        assert v is not None
        lines += [
            f"## `{v.controller}`: each modification's effect",
            "",
            f"On the profiles as shipped; `all` is `{v.controller}` with its defaults, every other row one change to "
            f"them. Goals per case × seed: at or below the paper's ARNNC, below the shipped `arc`, no more than 10 % "
            f"above the shipped `arnnc`.",
            "",
            "| variant | sets | ≤ paper ARNNC | < ARC | ≤ 1.1 × ARNNC | ERROR |",
            "|---|---|---|---|---|---|",
        ]
        for name, res in an["variants"].items():
            g = res["goals"]
            sets = ", ".join(f"`{k}: {_yaml(x)}`" for k, x in res["set"].items()) or "–"
            lines.append(
                f"| `{name}` | {sets} | {g['at_or_below_paper']}/{g['n']} | {g['below_arc']}/{g['n']} | "
                f"{g['within_10pct_of_arnnc']}/{g['n']} | {g['errors']} |"
            )
        first = next(iter(an["variants"]))
        res = an["variants"][first]
        lines += [
            "",
            f"Per case, `{first}` (s1rms mm, seeds {', '.join(map(str, seeds))}; median of the shipped `arnnc`, "
            "`arc`):",
            "",
            "| case | "
            + v.controller
            + " per seed | ARNNC | ARC | paper ARNNC | shortfall vs paper | what its signals show |",
            "|---|---|---|---|---|---|---|",
        ]
        for case in cases:
            c = res["cases"][case]
            short = f"{c['median'] / c['paper_arnnc']:.2f}×" if c["median"] is not None and c["paper_arnnc"] else "–"
            lines.append(
                f"| {CASE_TITLES.get(case, case)} | {' / '.join(_f(x) for x in c['s1rms'])} | {_f(c['arnnc'])} | "
                f"{_f(c['arc'])} | {_f(c['paper_arnnc'])} | {short} | {c['why']} |"
            )
        short_names = {c: c.replace("disturbance_", "dist_") for c in cases}
        lines += [
            "",
            "Each variant per case (s1rms mm, median over the seeds); the last column is the largest ratio to the "
            "paper's ARNNC:",
            "",
            "| variant | " + " | ".join(short_names[c] for c in cases) + " | worst / paper |",
            "|---|" + "---|" * (len(cases) + 1),
        ]
        for name, r in an["variants"].items():
            ratios = [
                r["cases"][c]["median"] / r["cases"][c]["paper_arnnc"]
                for c in cases
                if r["cases"][c]["median"] is not None and r["cases"][c]["paper_arnnc"]
            ]
            lines.append(
                f"| `{name}` | " + " | ".join(_f(r["cases"][c]["median"]) for c in cases) + f" | {max(ratios):.2f}× |"
                if ratios
                else f"| `{name}` | " + " | ".join("–" for _ in cases) + " | – |"
            )
        lines.append("")
    if an.get("variants_extra") and spec.variants and spec.variants.extra_cases:
        xc = spec.variants.extra_cases
        lines += [
            f"Each variant beyond the paper's cases (seeds {', '.join(map(str, spec.variants.extra_seeds))}; s1rms "
            "mm): what a switch is for may only show in a long run or under a heavy load.",
            "",
            "| variant | " + " | ".join(f"`{c.name}`" for c in xc) + " |",
            "|---|" + "---|" * len(xc),
        ]
        for name, res in an["variants_extra"].items():
            lines.append(f"| `{name}` | " + " | ".join(_f(res.get(c.name)) for c in xc) + " |")
        lines += [""] + [f"- `{c.name}`: {c.description}" for c in xc] + [""]
    if an.get("generalisation"):
        g = spec.generalisation
        assert g is not None
        lines += [
            "## Beyond the paper's cases",
            "",
            f"Controllers as shipped (no reading applied) on cases the defaults were not chosen on; seeds "
            f"{', '.join(map(str, g.seeds))}; s1rms mm (median).",
            "",
            "| case | what | " + " | ".join(g.controllers) + " |",
            "|---|---|" + "---|" * len(g.controllers),
        ]
        for case in g.cases:
            res = an["generalisation"][case.name]
            lines.append(
                f"| `{case.name}` | {case.description} | " + " | ".join(_f(res.get(c)) for c in g.controllers) + " |"
            )
        errs = [(c.name, e) for c in g.cases for e in an["generalisation"][c.name]["errors"]]
        if any(c.overrides for c in g.cases):
            lines += ["", "Overrides per case:", ""] + [
                f"- `{c.name}`: " + ", ".join(f"`{o}`" for o in c.overrides) for c in g.cases if c.overrides
            ]
        if errs:
            lines += ["", "Runs that ended ERROR:", ""] + [f"- `{n}` {e}" for n, e in errs]
        lines.append("")
    if an.get("warm_start"):
        w = spec.warm_start
        assert w is not None
        lines += [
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
        for res in an["warm_start"].values():
            for i, p in enumerate(res["seeds"]):
                goal = ("met" if res["goal_met"] else "missed") if i == 0 else ""
                if "error" in p:
                    lines.append(
                        f"| {res['case']} | {res['controller']} | {p['seed']} | {p['error']} | | | | | | {goal} |"
                    )
                    continue
                lines.append(
                    f"| {res['case']} | {res['controller']} | {p['seed']} | "
                    f"{_f(p['first_period'][0])} / {_f(p['first_period'][1])} | {_f(p['first_period_ratio'], 1)}× | "
                    f"{_f(p['0_10s'][0])} / {_f(p['0_10s'][1])} | {_f(p['0_10s_ratio'], 1)}× | "
                    f"{_f(p['final'][0])} / {_f(p['final'][1])} | {p['final_change']:+.1%} | {goal} |"
                )
        lines.append("")
    return "\n".join(lines)
