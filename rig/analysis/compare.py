"""Two runs side by side: what changed in what was asked for (the resolved profile, controller parameters, backend
and plant, seed, versions) and in what came out (metrics, with ratios), and whether a named metric regressed.

The gate (``rig compare A B --metric M --tolerance F``): A is the reference run, B the run under test. A metric
where lower is better (tracking errors, convergence time, lateness) regressed when ``B > A·(1 + F)``; any other
metric when ``|B − A| > F·|A|``. A metric B lacks (a run that ended before its window) regressed; a metric A lacks
cannot be judged (bad input). ``--tolerance 0`` flags any worsening at all; a seeded repeat of a simulated run
compares equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from tabulate import tabulate

from rig.core.errors import InputError
from rig.core.metrics import TRACKING_METRICS
from rig.core.metrics import finite_or_none as _num
from rig.core.naming import safe_name
from rig.record.junit import JUnitCase
from rig.record.read import RunDir, flatten

DEFAULT_METRICS = ("s1rms_mm", "s1m_mm")
#: metrics where a larger value is worse (a regression is an increase)
#: a real-time run's loop figures compared, the tail first: a percentile hides a stall
REALTIME_FIGURES = ("late_max_us", "late_over_200us", "late_over_period", "missed_ticks", "late_p99_us",
                    "work_p99_us")  # fmt: skip
LOWER_IS_BETTER = {*TRACKING_METRICS, *REALTIME_FIGURES}
#: record fields that differ between any two runs and say nothing about what was asked for
_VOLATILE = ("backend.counts.", "backend.daq_status.", "backend.replay.", "backend.emulator.")
_VOLATILE_EXACT = {"profile.source", "backend.replay", "backend.sensor_timeout_s"}


@dataclass(frozen=True)
class MetricRow:
    name: str
    a: float | None
    b: float | None
    gated: bool
    verdict: str  # regressed, improved, same, changed, n/a

    @property
    def ratio(self) -> float | None:
        if self.a is None or self.b is None or self.a == 0:
            return None
        return self.b / self.a

    @property
    def delta(self) -> float | None:
        return None if self.a is None or self.b is None else self.b - self.a


def asked_for(run: RunDir) -> dict[str, Any]:
    """Everything that defines a run, flattened: resolved profile, controller and its parameters, backend and
    plant, seed, mode, versions (a different commit is a change worth seeing)."""
    rec = run.record
    out: dict[str, Any] = {}
    out.update(flatten(run.loaded_profile, "profile."))
    ctl = rec.controller
    out["controller.name"] = ctl.get("name")
    out.update(flatten(ctl.get("params") or {}, "controller.params."))
    if isinstance(ctl.get("warm_start"), dict):
        out["controller.warm_start"] = ctl["warm_start"].get("from")
    skip = ("counts", "daq_status", "replay", "emulator")
    be = {k: v for k, v in rec.backend.items() if k not in skip}
    out.update(flatten(be, "backend."))
    out["seed"] = rec.seed
    out["realtime"] = rec.section("realtime")  # None when the record does not say
    out.update(flatten(rec.versions, "versions."))
    return {k: v for k, v in out.items() if k not in _VOLATILE_EXACT and not k.startswith(_VOLATILE)}


def parameter_diff(a: RunDir, b: RunDir) -> list[tuple[str, Any, Any]]:
    """(key, A's value, B's value) for every field that differs; a field only one run has shows None for the other."""
    fa, fb = asked_for(a), asked_for(b)
    keys = sorted(set(fa) | set(fb))
    return [(k, fa.get(k), fb.get(k)) for k in keys if fa.get(k) != fb.get(k)]


def judge(name: str, a: float | None, b: float | None, tolerance: float) -> str:
    if a is None:
        return "n/a"
    if b is None:
        return "missing in B"
    if name in LOWER_IS_BETTER:
        if b > a * (1.0 + tolerance) + 0.0:
            return "regressed"
        if b < a:
            return "improved"
        return "same" if b == a else "within tolerance"
    if abs(b - a) > tolerance * abs(a):
        return "changed"
    return "same" if b == a else "within tolerance"


def values(run: RunDir) -> dict[str, Any]:
    """The run's metrics, and for a real-time run its loop figures (lockstep lateness is the machine's, not the
    run's: not compared unless named)."""
    out = dict(run.record.metrics)
    lp = run.record.loop
    if run.record.realtime:
        for name in REALTIME_FIGURES:
            out[name] = lp.get("missed" if name == "missed_ticks" else name)
    return out


def metric_rows(a: RunDir, b: RunDir, gated: list[str], tolerance: float) -> list[MetricRow]:
    ma, mb = values(a), values(b)
    names = list(dict.fromkeys([*gated, *ma, *(k for k in mb if k not in ma)]))
    rows = []
    for n in names:
        va, vb = _num(ma.get(n)), _num(mb.get(n))
        rows.append(MetricRow(n, va, vb, n in gated, judge(n, va, vb, tolerance)))
    return rows


@dataclass(frozen=True)
class Comparison:
    a: RunDir
    b: RunDir
    parameters: list[tuple[str, Any, Any]]
    metrics: list[MetricRow]
    tolerance: float

    @property
    def regressed(self) -> list[MetricRow]:
        return [m for m in self.metrics if m.gated and m.verdict in ("regressed", "changed", "missing in B")]

    @property
    def exit_status(self) -> int:
        return 1 if self.regressed else 0

    def as_dict(self) -> dict[str, Any]:
        return {
            "a": {"run_dir": str(self.a.path), "label": self.a.label, "outcome": self.a.outcome},
            "b": {"run_dir": str(self.b.path), "label": self.b.label, "outcome": self.b.outcome},
            "tolerance": self.tolerance,
            "changed": [{"key": k, "a": va, "b": vb} for k, va, vb in self.parameters],
            "metrics": [
                {
                    "name": m.name,
                    "a": m.a,
                    "b": m.b,
                    "ratio": m.ratio,
                    "delta": m.delta,
                    "gated": m.gated,
                    "verdict": m.verdict,
                }
                for m in self.metrics
            ],
            "regressed": [m.name for m in self.regressed],
            "exit_status": self.exit_status,
        }


def compare_runs(a: RunDir, b: RunDir, metrics: list[str] | None = None, tolerance: float = 0.05) -> Comparison:
    """Compare run B against reference run A; raises InputError for a tolerance or a metric that cannot be judged."""
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise InputError(f"--tolerance: expected a fraction >= 0 (0.05 = 5 % worse allowed), got {tolerance}")
    gated = list(dict.fromkeys(metrics or DEFAULT_METRICS))
    va = values(a)
    known = set(va) | set(values(b)) | LOWER_IS_BETTER
    for m in gated:
        if m not in known:
            raise InputError(f"--metric {m}: no such metric in these runs; valid: {', '.join(sorted(known))}")
        if _num(va.get(m)) is None:
            raise InputError(
                f"--metric {m}: the reference run {a.path} has no value for it (outcome {a.outcome}); "
                "compare against a run that completed"
            )
    return Comparison(a, b, parameter_diff(a, b), metric_rows(a, b, gated, tolerance), tolerance)


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.6g}"
    s = str(v)
    return s if len(s) <= 60 else s[:57] + "…"


def junit_cases(c: Comparison) -> list[JUnitCase]:
    """The gated metrics of ``c`` as JUnit cases (classname ``rig.compare.<B's label as a name>``, e.g.
    ``rig.compare.sine_025hz_drc_seed_1``; name the metric): a
    regression a failure; every case carries A, B, B/A and the tolerance as properties."""
    cases = []
    for m in c.metrics:
        if not m.gated:
            continue
        case = JUnitCase(f"rig.compare.{safe_name(c.b.label)}", m.name)
        case.properties = {"a": m.a, "b": m.b, "ratio": m.ratio, "tolerance": c.tolerance, "verdict": m.verdict}
        if m in c.regressed:
            case.failure = f"{m.name} {m.verdict}: A {_fmt(m.a)} -> B {_fmt(m.b)} (tolerance {c.tolerance:g})"
        cases.append(case)
    return cases


def comparison_text(c: Comparison) -> str:
    lines = [
        f"A  {c.a.path}  {c.a.label}: {c.a.outcome}",
        f"B  {c.b.path}  {c.b.label}: {c.b.outcome}",
        "",
    ]
    if c.parameters:
        lines.append(f"what changed ({len(c.parameters)})")
        rows = [[k, _fmt(va), _fmt(vb)] for k, va, vb in c.parameters]
        lines.append(tabulate(rows, headers=["field", "A", "B"], tablefmt="simple", disable_numparse=True))
    else:
        lines.append("what changed: nothing (same profile, controller, parameters, backend, seed and versions)")
    lines.append("")
    rows = []
    for m in c.metrics:
        ratio = "–" if m.ratio is None else f"{m.ratio:.4f}"
        delta = "–" if m.delta is None else f"{m.delta:+.4g}"
        rows.append([m.name, "gate" if m.gated else "", _fmt(m.a), _fmt(m.b), ratio, delta, m.verdict])
    lines.append(tabulate(rows, headers=["metric", "", "A", "B", "B/A", "B−A", ""], tablefmt="simple",
                          disable_numparse=True))  # fmt: skip
    gated = ", ".join(m.name for m in c.metrics if m.gated)
    if c.regressed:
        worse = "; ".join(f"{m.name} {_fmt(m.a)} -> {_fmt(m.b)}" for m in c.regressed)
        lines += ["", f"REGRESSED beyond {c.tolerance:g} ({c.tolerance:.0%}): {worse}"]
    else:
        lines += ["", f"no regression beyond {c.tolerance:g} ({c.tolerance:.0%}) in {gated}"]
    return "\n".join(lines)
