"""A conformance report: each check a status (PASS, FAIL or SKIP) and a one-line detail."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"


@dataclass
class Check:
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
        self.checks.append(Check(name, SKIP if ok is None else (PASS if ok else FAIL), detail))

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


def _exc(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"
