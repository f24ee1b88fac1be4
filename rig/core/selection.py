"""``-k EXPR``: which runs of a suite or campaign to run, in the words of pytest's ``-k``.

An expression of names joined by ``and``, ``or``, ``not`` and parentheses; a name matches a run when it is part of
(a case-insensitive substring of) one of the run's names — its profile, its controller, ``profile[controller]``.
``-k "sine and not arnnc"`` runs every sinusoid case with every controller but the ARNNCs. Written here (a small
recursive-descent parser) rather than borrowed: pytest's own parser is private to pytest, which the rig does not
need at run time.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable

from rig.core.errors import InputError

_TOKEN = re.compile(r"\s*(\(|\)|[^\s()]+)")
_WORDS = ("and", "or", "not")

Matcher = Callable[[Iterable[str]], bool]


def keyword_matcher(expr: str, option: str = "-k") -> Matcher:
    """A function of a run's names that says whether ``expr`` selects it; raises InputError (naming ``option`` and
    the column) for an expression that does not parse."""
    match = _Parser(expr, option).parse()
    return lambda names: match([str(n).lower() for n in names])


Node = Callable[[list[str]], bool]


class _Parser:
    """expr := and ('or' and)* ; and := not ('and' not)* ; not := 'not' not | '(' expr ')' | name"""

    def __init__(self, expr: str, option: str) -> None:
        self.expr, self.option, self.i = expr, option, 0
        self.tokens = [(m.start(1), m.group(1)) for m in _TOKEN.finditer(expr)]
        if not self.tokens:
            raise InputError(f"{option} {expr!r}: an empty expression; give names joined by and, or, not")

    def parse(self) -> Node:
        node = self._or()
        if self.i < len(self.tokens):
            raise self._fail("and, or or the end")
        return node

    def _peek(self) -> str | None:
        return self.tokens[self.i][1] if self.i < len(self.tokens) else None

    def _fail(self, what: str) -> InputError:
        col = self.tokens[self.i][0] + 1 if self.i < len(self.tokens) else len(self.expr) + 1
        return InputError(f"{self.option} {self.expr!r}: expected {what} at column {col}")

    def _or(self) -> Node:
        return self._joined("or", self._and, lambda a, b: lambda n: a(n) or b(n))

    def _and(self) -> Node:
        return self._joined("and", self._not, lambda a, b: lambda n: a(n) and b(n))

    def _joined(self, word: str, operand: Callable[[], Node], combine: Callable[[Node, Node], Node]) -> Node:
        """operand (word operand)*, left to right."""
        left = operand()
        while self._peek() == word:
            self.i += 1
            left = combine(left, operand())
        return left

    def _not(self) -> Node:
        tok = self._peek()
        if tok == "not":
            self.i += 1
            inner = self._not()
            return lambda n: not inner(n)
        if tok == "(":
            self.i += 1
            inner = self._or()
            if self._peek() != ")":
                raise self._fail("')'")
            self.i += 1
            return inner
        if tok is None or tok == ")" or tok in _WORDS:
            raise self._fail("a name")
        self.i += 1
        word = tok.lower()
        return lambda n: any(word in name for name in n)


def run_names(profile: str, controller: str) -> tuple[str, str, str]:
    """The names ``-k`` matches of one run: its profile, its controller and ``profile[controller]``."""
    return profile, controller, f"{profile}[{controller}]"
