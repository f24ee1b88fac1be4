"""One runner for the conformance checks, as Gymnasium's ``check_env`` runs its ``check_*`` functions.

A check is a small function of the implementation under test (a *subject*: the controller or backend with the
inputs the checks share) that returns its verdict, named once by the :func:`check` decorator::

    @check("reset(), then the same inputs: bit-identical commands and diagnostics")
    def check_reset_is_bit_identical(s: ControllerUnderTest) -> Verdict:
        ...
        return same, "" if same else f"first difference at tick {k}"

Called on its own, a check returns one :class:`Check` (or None when it does not apply to this subject, another check
saying why). :func:`run_checks` runs a list of them in order and builds the :class:`Report`: what a misbehaving
implementation raises becomes that check's FAIL with the exception as its detail, and a check whose failure leaves
nothing for the ones after it to test raises :class:`Stop`, which ends the run with its own FAIL.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Generic, TypeVar

from rig.tools.check.report import FAIL, Check, Report, exception_text, status

S = TypeVar("S")
#: what a check function returns: ok (PASS or FAIL), or (ok, detail) with ok None for SKIP
Verdict = bool | tuple[bool | None, str]


class Stop(Exception):
    """Raised by a check when the implementation failed in a way that leaves the later checks nothing to test (it
    could not be opened, its first rollout raised): the run ends with this FAIL."""

    def __init__(self, name: str, detail: str) -> None:
        super().__init__(f"{name}: {detail}")
        self.check = Check(name, FAIL, detail)


class NamedCheck(Generic[S]):
    """A check function with its name: calling it gives the :class:`Check` of its verdict."""

    def __init__(self, name: str, fn: Callable[[S], Verdict | Check | None]) -> None:
        self.name = name
        self.fn = fn
        self.__doc__ = fn.__doc__
        self.__name__ = getattr(fn, "__name__", name)

    def __call__(self, subject: S) -> Check | None:
        """The check's result on ``subject`` (None: it does not apply). Raises what the implementation raised."""
        out = self.fn(subject)
        if out is None or isinstance(out, Check):
            return out
        ok, detail = out if isinstance(out, tuple) else (out, "")
        return Check(self.name, status(ok), detail)

    def __repr__(self) -> str:
        return f"<check {self.__name__}: {self.name!r}>"


def check(name: str) -> Callable[[Callable[[S], Verdict | Check | None]], NamedCheck[S]]:
    """Name a check function: ``name`` is the report's line for its verdict, and for what it raised."""

    def named(fn: Callable[[S], Verdict | Check | None]) -> NamedCheck[S]:
        return NamedCheck(name, fn)

    return named


def run_checks(report: Report, subject: S, checks: Iterable[NamedCheck[S]]) -> Report:
    """Run ``checks`` on ``subject`` in order, appending each one's :class:`Check` to ``report``; returns it.

    Never raises for the implementation's faults: an exception from a check is that check's FAIL, and a
    :class:`Stop` is its FAIL and the end of the run.
    """
    for named in checks:
        try:
            result = named(subject)
        except Stop as stop:
            report.checks.append(stop.check)
            break
        except Exception as e:  # noqa: BLE001 - a misbehaving implementation is a failed check, never a crash
            report.checks.append(Check(named.name, FAIL, exception_text(e)))
        else:
            if result is not None:
                report.checks.append(result)
    return report
