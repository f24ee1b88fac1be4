"""Analysis of a study: per reading the ordering, ARNNC against the paper, runs within 2×, errors; the rule's
ranking; the variants and the warm start.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rig.batch.study.signature import physical_reason
from rig.batch.study.spec import ReadingSpec, Study, StudySpec, WarmStartSpec, reading_overrides
from rig.batch.table3 import PAPER_CONTROLLERS, PAPER_TABLE3
from rig.core.formats import set_text
from rig.profile.load import load_profile
from rig.record.schema import ran_to_end


def _paper(case: str, c: str) -> float | None:
    v = PAPER_TABLE3.get(case, {}).get(c)
    return v[0] if v else None


def _s1(row: dict[str, Any] | None) -> float | None:
    if row is None or not ran_to_end(row["outcome"], row.get("ended_by")):
        return None
    return (row.get("metrics") or {}).get("s1rms_mm")


def reading_stats(rows: list[dict[str, Any]], cases: list[str], seeds: list[int], ctls: list[str]) -> dict[str, Any]:
    """Counts and per-case findings of one reading's runs (``rows``: case × controller × seed)."""
    idx = {(r["case"], r["controller"], r["seed"]): r for r in rows}
    order_per_seed = {}
    below_per_seed = {}
    within = 0
    total = 0
    errors = 0
    log_ratio = 0.0
    fails: dict[str, list[str]] = {}
    for s in seeds:
        order_per_seed[s] = 0
        below_per_seed[s] = 0
    for case in cases:
        for s in seeds:
            v = {c: _s1(idx.get((case, c, s))) for c in ctls}
            for c in ctls:
                r = idx.get((case, c, s))
                if r is None:
                    continue
                total += 1
                if not ran_to_end(r["outcome"], r.get("ended_by")):
                    errors += 1
                    fails.setdefault(case, []).append(f"{c} s{s} {r['outcome']}")
                    log_ratio += math.log(1e3)
                    continue
                p, vc = _paper(case, c), v[c]
                if p and vc is not None:
                    log_ratio += abs(math.log(vc / p))
                    within += vc <= 2 * p
            if all(c in v for c in PAPER_CONTROLLERS):
                a, b, d = v["arnnc"], v["arc"], v["drc"]
                if a is not None and b is not None and d is not None:
                    if a < b < d:
                        order_per_seed[s] += 1
                    else:
                        fails.setdefault(case, []).append(f"s{s} order")
                pa = _paper(case, "arnnc")
                if (va := v.get("arnnc")) is not None and pa is not None:
                    if va <= pa:
                        below_per_seed[s] += 1
    return {
        "ordering_per_seed": order_per_seed,
        "ordering": sum(order_per_seed.values()),
        "arnnc_at_or_below_paper_per_seed": below_per_seed,
        "arnnc_at_or_below_paper": sum(below_per_seed.values()),
        "within_2x": within,
        "runs": total,
        "errors": errors,
        "sum_log_ratio": log_ratio,
    }


def case_findings(rows: list[dict[str, Any]], case: str, seeds: list[int], ctls: list[str]) -> dict[str, Any] | None:
    """Why a case fails under one reading, or None if it does not: the failed checks and, for the run that fails
    worst, a physical reason from its signature."""
    idx = {(r["controller"], r["seed"]): r for r in rows if r["case"] == case}
    failed: list[str] = []
    worst: tuple[float, dict[str, Any]] | None = None
    for s in seeds:
        v = {c: _s1(idx.get((c, s))) for c in ctls}
        for c in ctls:
            r = idx.get((c, s))
            if r is None:
                continue
            p = _paper(case, c)
            if not ran_to_end(r["outcome"], r.get("ended_by")):
                failed.append(f"{c.upper()} ERROR (s{s})")
                worst = (math.inf, r) if worst is None or worst[0] < math.inf else worst
                continue
            vc = v[c]
            if p and vc is not None and vc > 2 * p:
                failed.append(f"{c.upper()} > 2× paper (s{s})")
                score = vc / p
                if worst is None or score > worst[0]:
                    worst = (score, r)
        if all(c in v for c in PAPER_CONTROLLERS) and None not in v.values():
            a, b, d = v["arnnc"], v["arc"], v["drc"]
            assert a is not None and b is not None and d is not None  # none of v's values is None
            if not a < b < d:
                pair = "ARNNC ≥ ARC" if a >= b else "ARC ≥ DRC"
                failed.append(f"{pair} (s{s})")
                loser = "arnnc" if a >= b else "arc"
                if worst is None:
                    worst = (0.0, idx[(loser, s)])
        pa = _paper(case, "arnnc")
        if (va := v.get("arnnc")) is not None and pa is not None and va > pa:
            failed.append(f"ARNNC > paper (s{s})")
            if worst is None:
                worst = (0.0, idx[("arnnc", s)])
    if not failed:
        return None
    r = worst[1] if worst else None
    why = physical_reason(r.get("signature", {}), r["outcome"], r.get("reason", ""), r.get("ended_by")) if r else ""
    return {
        "failed": _compress(failed),
        "run": f"{r['controller']} s{r['seed']}" if r else "",
        "s1rms_mm": _s1(r) if r else None,
        "paper_mm": _paper(case, r["controller"]) if r else None,
        "why": why,
    }


def _compress(items: list[str]) -> list[str]:
    """'ARNNC > paper (s1)', 'ARNNC > paper (s2)' -> 'ARNNC > paper (s1, s2)'."""
    groups: dict[str, list[str]] = {}
    for it in items:
        head, _, seed = it.rpartition(" (")
        groups.setdefault(head, []).append(seed.rstrip(")"))
    return [f"{h} ({', '.join(s)})" for h, s in groups.items()]


def rank_key(stats: dict[str, Any], rule: Sequence[str]) -> tuple:
    """Sort key of a reading under ``rule`` (smaller is better)."""
    key = []
    for k in rule:
        if k == "no_error":
            key.append(stats["errors"])
        elif k == "sum_log_ratio":
            key.append(stats["sum_log_ratio"])
        else:
            key.append(-stats[k])
    return tuple(key)


def analyse(study: Study, rows: list[dict[str, Any]]) -> dict[str, Any]:
    spec = study.spec
    cases = [p.name for p in study.cases]
    out: dict[str, Any] = {"readings": {}, "variants": None, "generalisation": None}
    rr = [r for r in rows if r.get("section") == "readings"]
    for reading in spec.readings:
        mine = [r for r in rr if r.get("group") == reading.name]
        if not mine:
            continue
        stats = reading_stats(mine, cases, spec.seeds, spec.controllers)
        stats["cases"] = {c: case_findings(mine, c, spec.seeds, spec.controllers) for c in cases}
        stats["s1rms_median"] = {
            c: {k: _median([_s1(r) for r in mine if r["case"] == c and r["controller"] == k]) for k in spec.controllers}
            for c in cases
        }
        out["readings"][reading.name] = stats
    if out["readings"]:
        ranked = sorted(out["readings"], key=lambda n: rank_key(out["readings"][n], spec.rule))
        ranked = [n for n in ranked if not _reading(spec, n).shipped] + [n for n in ranked if _reading(spec, n).shipped]
        out["ranking"] = ranked
        out["winner"] = ranked[0]
        out["shipped_differs"] = shipped_differences(study, _reading(spec, ranked[0]))
    vr = [r for r in rows if r.get("section") == "variants"]
    if vr and spec.variants:
        out["variants"] = _variants(spec, cases, vr)
        xr = [r for r in rows if r.get("section") == "variants_extra"]
        out["variants_extra"] = {
            item.name: {
                c.name: _median([_s1(r) for r in xr if r["group"] == item.name and r["case"] == c.name])
                for c in spec.variants.extra_cases
            }
            for item in spec.variants.items
        }
    gr = [r for r in rows if r.get("section") == "generalisation"]
    if gr and spec.generalisation:
        out["generalisation"] = {
            g.name: {
                c: _median([_s1(r) for r in gr if r["group"] == g.name and r["controller"] == c])
                for c in spec.generalisation.controllers
            }
            | {
                "errors": [
                    f"{r['controller']} s{r['seed']}: "
                    + physical_reason(r.get("signature", {}), r["outcome"], r["reason"], r.get("ended_by"))
                    for r in gr
                    if r["group"] == g.name and not ran_to_end(r["outcome"], r.get("ended_by"))
                ]
            }
            for g in spec.generalisation.cases
        }
    wr = [r for r in rows if r.get("section") == "warm_start"]
    if wr and spec.warm_start:
        out["warm_start"] = _warm(spec.warm_start, wr)
    return out


def _warm(w: WarmStartSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    idx = {(r["case"], r["controller"], r["seed"], r.get("role")): r for r in rows}
    res: dict[str, Any] = {}
    for case in w.cases:
        for c in w.controllers:
            per_seed = []
            for s in w.seeds:
                cold, warm = idx.get((case, c, s, "cold")), idx.get((case, c, s, "warm"))
                fin_c, fin_w = _s1(cold), _s1(warm)
                if cold is None or warm is None or fin_c is None or fin_w is None:
                    per_seed.append({"seed": s, "error": (warm or cold or {}).get("reason", "missing")})
                    continue
                sc, sw = cold.get("signature", {}), warm.get("signature", {})
                fp_c, fp_w = sc.get("s1rms_first_period_mm"), sw.get("s1rms_first_period_mm")
                e_c, e_w = sc.get("s1rms_0_10s_mm"), sw.get("s1rms_0_10s_mm")
                per_seed.append(
                    {
                        "seed": s,
                        "first_period": [fp_c, fp_w],
                        "first_period_ratio": fp_c / fp_w if fp_c and fp_w else None,
                        "0_10s": [e_c, e_w],
                        "0_10s_ratio": e_c / e_w if e_c and e_w else None,
                        "final": [fin_c, fin_w],
                        "final_change": fin_w / fin_c - 1.0 if fin_c else None,
                    }
                )
            ok = [p for p in per_seed if "error" not in p]
            met = bool(ok) and len(ok) == len(per_seed)
            met = met and all((p["first_period_ratio"] or 0) >= w.goal_ratio for p in ok)
            met = met and all((p["final_change"] or 0) <= w.final_tolerance for p in ok)
            res[f"{case}|{c}"] = {"case": case, "controller": c, "seeds": per_seed, "goal_met": met}
    return res


def _reading(spec: StudySpec, name: str) -> ReadingSpec:
    return next(r for r in spec.readings if r.name == name)


def shipped_differences(study: Study, reading: ReadingSpec) -> list[str]:
    """Where the profiles as shipped differ from ``reading`` (controller parameters per case): empty when
    ``profiles/paper/`` ships it."""
    diffs = []
    for prof in study.cases:
        applied = load_profile(prof.source, reading_overrides(study, reading, prof))
        shipped = load_profile(prof.source)
        for c in study.spec.controllers:
            a = applied.params_for(c).model_dump()
            b = shipped.params_for(c).model_dump()
            for k in sorted(a):
                if a[k] != b[k]:
                    diffs.append(f"{prof.name}: {c}.{k} is {set_text(b[k])}, the reading has {set_text(a[k])}")
    return diffs


def _median(xs: Sequence[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.median(v)) if v else None


def _variants(spec: StudySpec, cases: list[str], rows: list[dict[str, Any]]) -> dict[str, Any]:
    v = spec.variants
    assert v is not None
    cmp = {(r["case"], r["controller"], r["seed"]): _s1(r) for r in rows if r["group"] == "compare"}
    res: dict[str, Any] = {}
    for item in v.items:
        per_case = {}
        goals = {"at_or_below_paper": 0, "below_arc": 0, "within_10pct_of_arnnc": 0, "errors": 0, "n": 0}
        for case in cases:
            vals: list[float | None] = []
            for s in spec.seeds:
                r = next((x for x in rows if x["group"] == item.name and x["case"] == case and x["seed"] == s), None)
                if r is None:
                    continue
                x = _s1(r)
                goals["n"] += 1
                if x is None:
                    goals["errors"] += 1
                    vals.append(None)
                    continue
                pa = _paper(case, "arnnc")
                arc = cmp.get((case, "arc", s))
                arn = cmp.get((case, "arnnc", s))
                goals["at_or_below_paper"] += bool(pa is not None and x <= pa)
                goals["below_arc"] += bool(arc is not None and x < arc)
                goals["within_10pct_of_arnnc"] += bool(arn is not None and x <= 1.1 * arn)
                vals.append(x)
            per_case[case] = {
                "s1rms": vals,
                "median": _median(vals),
                "arnnc": _median([cmp.get((case, "arnnc", s)) for s in spec.seeds]),
                "arc": _median([cmp.get((case, "arc", s)) for s in spec.seeds]),
                "paper_arnnc": _paper(case, "arnnc"),
                "why": physical_reason(
                    (next((x for x in rows if x["group"] == item.name and x["case"] == case), {}) or {}).get(
                        "signature", {}
                    ),
                    "PASS",
                    "",
                ),
            }
        res[item.name] = {"goals": goals, "cases": per_case, "description": item.description, "set": item.set}
    return res
