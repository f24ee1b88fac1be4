""" "Did you mean …?" for a misspelt name — a command, an option, a controller, a backend, a profile — in the one
line that reports it."""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable
from pathlib import Path

#: where a missing file's name may have come from besides its own directory: the profile layer registers the shipped
#: files' names here (``paper/sine_025hz``), so the foundation suggests them without importing that layer
FILE_NAME_SOURCES: list[Callable[[], Iterable[str]]] = []


def close_matches(word: str, candidates: Iterable[str], n: int = 3) -> list[str]:
    """Up to ``n`` of ``candidates`` that look like ``word`` (difflib's ratio ≥ 0.6), best first."""
    return difflib.get_close_matches(word, list(dict.fromkeys(candidates)), n=n, cutoff=0.6)


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """``"; did you mean 'arc'?"`` (or ``'a' or 'b'``) for a word like some of ``candidates``, else ``""``."""
    m = close_matches(word, candidates)
    return f"; did you mean {' or '.join(repr(c) for c in m)}?" if m else ""


def did_you_mean_file(path: Path) -> str:
    """:func:`did_you_mean` for a file that does not exist: the YAML files beside where it would be, and the names
    of :data:`FILE_NAME_SOURCES` (shipped profiles), as the user would type them."""
    text = str(path)
    candidates: list[str] = []
    parent = path.parent
    if parent.is_dir():
        candidates += [str(parent / p.name) if str(parent) != "." else p.name for p in sorted(parent.glob("*.y*ml"))]
    for source in FILE_NAME_SOURCES:
        candidates += list(source())
    stem = text[: -len(path.suffix)] if path.suffix in (".yaml", ".yml") else text
    m = close_matches(text, candidates) or close_matches(stem, candidates)
    return f"; did you mean {' or '.join(repr(c) for c in m)}?" if m else ""
