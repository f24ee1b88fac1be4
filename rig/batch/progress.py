"""Progress of a batch (suite, study, campaign, tune): a tqdm bar on a terminal, and elsewhere — a CI log, a file, a
pipe — one plain line per finished run or trial, so a captured log holds no carriage returns or escape codes."""

from __future__ import annotations

import sys
from typing import Any, TextIO

from tqdm import tqdm


class LineProgress:
    """tqdm's ``update``/``set_postfix_str``/``close`` as one line per update: ``rig: suite paper: 3/40 runs
    (step × arc: PASS)``."""

    def __init__(self, total: int | None, desc: str, unit: str, file: TextIO) -> None:
        self.total, self.desc, self.unit, self.file = total, desc, unit, file
        self.n = 0
        self._postfix = ""

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self._postfix = s

    def update(self, n: int = 1) -> None:
        self.n += n
        of = f"/{self.total}" if self.total is not None else ""
        tail = f" ({self._postfix})" if self._postfix else ""
        print(f"rig: {self.desc}: {self.n}{of} {self.unit}s{tail}", file=self.file, flush=True)

    def close(self) -> None:
        pass


def progress_bar(**kw: Any) -> Any:
    """A tqdm bar with tqdm's keyword arguments on a terminal (or none with ``disable=True``); a
    :class:`LineProgress` when ``file`` (default stderr) is not a terminal."""
    file = kw.get("file") or sys.stderr
    if kw.get("disable") or _is_terminal(file):
        return tqdm(**kw)
    return LineProgress(kw.get("total"), kw.get("desc", ""), kw.get("unit", "it"), file)


def _is_terminal(file: TextIO) -> bool:
    try:
        return file.isatty()
    except (AttributeError, ValueError):  # a closed or unusual stream: not a terminal
        return False
