"""Names on disk: the one rule that turns a name (a controller, a swept path, a recording) into part of a file name,
and the one place a new output directory under ``logs/`` is named.

The rule (:func:`safe_name`), the same on every file system and for every command:

1. every run of characters other than ASCII letters, digits, ``_`` and ``-`` becomes one ``_`` — spaces, dots,
   slashes, colons (a plugin's ``package.module:Class``) and every non-ASCII character alike, so a name never
   leaves its directory, never hides (a leading dot) and reads the same on Windows;
2. ``_`` and ``-`` at either end are dropped (no name looks like an option, none is only punctuation);
3. what is left is cut to :data:`MAX_NAME_CHARS` characters; an empty result (``""``, ``..``, ``θ``) is
   :data:`EMPTY_NAME`.

A default output directory is ``logs/<UTC time>_<part>_<part>...`` (:func:`stamped_dir`), each part by the rule.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime
from pathlib import Path

#: where a command writes when no --out is given (relative to the working directory)
LOGS_DIR = Path("logs")
#: the longest name part :func:`safe_name` returns (a file name holds 255 bytes; a directory name joins several)
MAX_NAME_CHARS = 100
#: what :func:`safe_name` returns for a name with nothing usable in it
EMPTY_NAME = "unnamed"

_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")


def safe_name(name: str) -> str:
    """``name`` as part of a file or directory name, by the module's rule (ASCII letters, digits, ``_``, ``-``).

    Never raises; never returns an empty string, ``.`` or ``..``."""
    text = _UNSAFE.sub("_", str(name)).strip("_-")[:MAX_NAME_CHARS].rstrip("_-")
    return text or EMPTY_NAME


def utc_stamp() -> str:
    """The current UTC time as part of a directory name (``20250101T120000_123456Z``: sortable, microseconds)."""
    return datetime.now(UTC).strftime("%Y%m%dT%H%M%S_%fZ")


def stamped_dir(*parts: str, root: Path = LOGS_DIR) -> Path:
    """A new output directory's path: ``root/<UTC time>_<part>_...``, each part by :func:`safe_name` (the
    directory is not created)."""
    return Path(root) / "_".join([utc_stamp(), *(safe_name(p) for p in parts)])
