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
# how deeply 'not' and parentheses may nest: far beyond a hand-written expression, well inside Python's recursion
# limit (the parser and the matcher recurse once per level)
MAX_DEPTH = 100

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
        self.expr, self.option, self.i, self.depth = expr, option, 0, 0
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
        return self._joined("or", self._and, any)

    def _and(self) -> Node:
        return self._joined("and", self._not, all)

    def _joined(self, word: str, operand: Callable[[], Node], fold: Callable[[Iterable[bool]], bool]) -> Node:
        """operand (word operand)*, evaluated left to right with short-circuit; one flat node however long the
        chain, so a long chain costs no recursion."""
        operands = [operand()]
        while self._peek() == word:
            self.i += 1
            operands.append(operand())
        if len(operands) == 1:
            return operands[0]
        return lambda n: fold(op(n) for op in operands)

    def _not(self) -> Node:
        tok = self._peek()
        if tok in ("not", "("):
            self.depth += 1
            if self.depth > MAX_DEPTH:
                col = self.tokens[self.i][0] + 1
                raise InputError(
                    f"{self.option} {self.expr!r}: 'not' and parentheses nest deeper than {MAX_DEPTH} levels "
                    f"at column {col}"
                )
            inner = self._nested(tok)
            self.depth -= 1
            return inner
        if tok is None or tok == ")" or tok in _WORDS:
            raise self._fail("a name")
        self.i += 1
        word = tok.lower()
        return lambda n: any(word in name for name in n)

    def _nested(self, tok: str) -> Node:
        self.i += 1
        if tok == "not":
            inner = self._not()
            return lambda n: not inner(n)
        inner = self._or()
        if self._peek() != ")":
            raise self._fail("')'")
        self.i += 1
        return inner


def run_names(profile: str, controller: str) -> tuple[str, str, str]:
    """The names ``-k`` matches of one run: its profile, its controller and ``profile[controller]``."""
    return profile, controller, f"{profile}[{controller}]"
