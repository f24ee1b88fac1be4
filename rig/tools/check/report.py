"""A conformance report: each check a status (PASS, FAIL or SKIP) and a one-line detail."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rig.record.junit import JUnitCase

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"


def status(ok: bool | None) -> str:
    """PASS for True, FAIL for False, SKIP for None (not checked, the detail says why)."""
    return SKIP if ok is None else (PASS if ok else FAIL)


@dataclass
class Check:
    """One check's result: its name (what it checks), PASS, FAIL or SKIP, and a one-line detail."""

    name: str
    status: str
    detail: str = ""


@dataclass
class Report:
    """The checks run on one implementation."""

    kind: str
    target: str
    checks: list[Check] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.status != FAIL for c in self.checks)

    def add(self, name: str, ok: bool | None, detail: str = "") -> None:
        """Record one check: ``ok`` True, False or None (SKIP)."""
        self.checks.append(Check(name, status(ok), detail))

    def format(self) -> str:
        lines = [f"{self.kind} {self.target}: {'conforms' if self.ok else 'DOES NOT CONFORM'}"]
        lines += [f"  {c.status:4s}  {c.name}" + (f": {c.detail}" if c.detail else "") for c in self.checks]
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "target": self.target,
            "ok": self.ok,
            "figures": self.figures,
            "checks": [c.__dict__ for c in self.checks],
        }


def junit_cases(reports: list[Report]) -> list[JUnitCase]:
    """The checks of ``reports`` as JUnit cases: classname ``rig.check.KIND.TARGET``, one case per check; FAIL a
    failure, SKIP skipped, the detail the message; each report's figures as properties of its cases."""
    cases = []
    for r in reports:
        props = {f"figure.{k}": v for k, v in sorted(r.figures.items()) if not isinstance(v, (dict, list))}
        for c in r.checks:
            case = JUnitCase(f"rig.check.{r.kind}.{r.target}", c.name, properties=props)
            if c.status == FAIL:
                case.failure = c.detail or "failed"
            elif c.status == SKIP:
                case.skipped = c.detail or "not checked"
            cases.append(case)
    return cases


def exception_text(e: BaseException) -> str:
    """What an implementation raised, in one line: its type and message."""
    return f"{type(e).__name__}: {e}"
