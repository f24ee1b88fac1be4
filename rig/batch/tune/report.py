"""What a tuning leaves: ``best.yaml`` for ``--set-file``, ``tune_summary.md`` and the exit status."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rig.batch.tune.spec import BEST_FILE, Tune, best_overrides
from rig.core.formats import fmt_number
from rig.record import files as records
from rig.record.schema import Outcome, aggregate_exit_status


def write_best(tune: Tune, results: dict[str, Any], out_dir: Path, summary: dict[str, Any]) -> None:
    lines = []
    desc = []
    for ctl, res in results.items():
        if "best" not in res:
            continue
        lines += best_overrides(tune, ctl, res["best"]["params"])
        desc.append(
            f"{ctl}: {best_trial_text(res)}, "
            f"{tune.spec.objective.aggregate} {tune.spec.objective.metric} = {res['best']['value']:.4g}"
        )
    if not lines:
        return
    prof = ", ".join(p.name for _, p, _ in tune.bases)
    other = [o for o in tune.overrides if not o.startswith("controller.params.")]
    text = [
        f"# Best gains of `rig tune {tune.source}` over {prof} (seeds {list(tune.spec.seeds)})"
        + (f", tuned with {' '.join(other)}" if other else ""),
        "# Use: rig run PROFILE --set-file best.yaml   or   rig suite SUITE --set-file best.yaml",
        "schema_version: 1",
        f"description: {_yaml_str('; '.join(desc))}",
        "overrides:",
        *[f"  - {_yaml_str(o)}" for o in lines],
        "",
    ]
    records.write_text(out_dir / BEST_FILE, "\n".join(text))
    summary["best_file"] = str(out_dir / BEST_FILE)


def _yaml_str(s: str) -> str:
    return json.dumps(s)  # a JSON string is a YAML string


def summary_markdown(summary: dict[str, Any]) -> str:
    """``tune_summary.md``: the objective and the study, then per controller its best trial against the base gains
    and, when asked for, the validation on other seeds."""
    obj = summary["objective"]
    lines = [
        f"# Tune `{summary['tune']}`",
        "",
        f"Objective: {obj['aggregate']} of {obj['metric']} over {len(summary['profiles'])} profiles × seeds "
        f"{summary['seeds']} (ERROR counts as {obj['error_penalty']:g}); {summary['trials_per_controller']} trials "
        f"per controller; {summary['wall_s']:.0f} s" + (" — interrupted" if summary["interrupted"] else "") + ".",
        f"Study storage: `{summary['storage']}`.",
        "",
    ]
    for ctl, res in summary["controllers"].items():
        lines += _controller_section(ctl, res)
    return "\n".join(lines)


def _controller_section(ctl: str, res: dict[str, Any]) -> list[str]:
    lines = [f"## {ctl}", ""]
    if "best" not in res:
        return lines + ["No complete trial.", ""]
    b = res.get("base")
    lines.append(
        f"Best: {best_trial_text(res)}, objective {res['best']['value']:.4g}"
        + (f" (base gains: {b['value']:.4g}, trial {b['trial']})" if b else "")
    )
    lines += ["", "| parameter | base | best |", "|---|---|---|"]
    for k, v in res["best"]["params"].items():
        lines.append(f"| `{k}` | {_v((b or {}).get('params', {}).get(k, '–'))} | {_v(v)} |")
    if res.get("validation"):
        lines += _validation(res["validation"])
    figs = res.get("figures", [])
    if figs:
        lines += ["", *[f"![{f}]({f})" for f in figs]]
    return lines + [""]


def _validation(val: dict[str, Any]) -> list[str]:
    """The base gains and the best on the validation seeds: the metric's mean per profile, and overall."""
    lines = [
        "",
        f"Validation, seeds {val['seeds']} — mean {val['base']['metric']} per profile:",
        "",
        "| profile | base | best | change |",
        "|---|---|---|---|",
    ]
    for p, bv in val["base"]["per_profile"].items():
        tv = val["best"]["per_profile"].get(p)
        ch = f"{(tv - bv) / bv * 100:+.1f} %" if tv is not None and bv else "–"
        lines.append(f"| {p} | {bv:.4f} | {_v(tv)} | {ch} |")
    lines.append(
        f"| **all** | **{val['base']['mean']:.4f}** | **{val['best']['mean']:.4f}** | **{val['change_pct']:+.1f} %** |"
    )
    return lines


def _v(v: Any) -> str:
    return "None" if v is None else fmt_number(v, significant=4)  # a profile the best gains left without a value


def best_trial_text(res: dict[str, Any]) -> str:
    """Which trial was best, by Optuna's number (from 0, over every trial: failed ones too), and how many trials
    completed — "trial 10 of 7" read as the tenth of seven."""
    n = res.get("trials", res["trials_complete"])  # summaries written before issue 19 lack "trials"
    return f"trial #{res['best']['trial']} (numbered from 0; {res['trials_complete']} of {n} trials complete)"


def tune_exit_status(summary: dict[str, Any]) -> int:
    """The tuning's exit status from the one table: a study that found no best trial counts as an error of the run."""
    no_best = not summary["controllers"] or any("best" not in r for r in summary["controllers"].values())
    outcomes = [Outcome.ERROR] if no_best else []
    return aggregate_exit_status(outcomes, summary["interrupted"], summary.get("interrupted_by"))
