"""The shipped profiles, suites, studies, campaigns and stations (package data of ``rig.profiles``), by name.

A shipped file is named by its path under ``profiles/`` without ``.yaml``: ``paper/sine_025hz`` is the 0.25 Hz case,
``stations/virtual_demo`` the demo station. Every command that takes such a file takes a name or a path; a path that
exists always wins, so a user's own ``paper/sine_025hz.yaml`` in the working directory is never shadowed.
"""

from __future__ import annotations

import re
from importlib.resources import files
from pathlib import Path

from rig.core.suggest import FILE_NAME_SOURCES


def shipped_root() -> Path:
    """The directory of the shipped files: the installed package's data, or ``profiles/`` of a checkout."""
    return Path(str(files("rig.profiles")))


def shipped_files() -> list[Path]:
    """Every shipped YAML file, sorted."""
    return sorted(shipped_root().rglob("*.yaml"))


def shipped_name(path: Path) -> str | None:
    """``paper/sine_025hz`` for a shipped file, None for any other."""
    try:
        rel = Path(path).resolve().relative_to(shipped_root().resolve())
    except ValueError:
        return None
    return rel.with_suffix("").as_posix()


def shipped(name: str) -> Path:
    """The shipped file called ``name`` (``paper/sine_025hz``, with or without ``.yaml``).

    Raises:
        FileNotFoundError: no shipped file of that name.
    """
    rel = Path(name if name.endswith(".yaml") else f"{name}.yaml")
    candidate = shipped_root() / rel
    if rel.is_absolute() or ".." in rel.parts or not candidate.is_file():
        raise FileNotFoundError(name)
    return candidate


def _shipped_names() -> list[str]:
    return [n for n in map(shipped_name, shipped_files()) if n]


FILE_NAME_SOURCES.append(_shipped_names)  # a misspelt shipped name gets a suggestion from the loader's one line


def short_names(text: str) -> str:
    """``text`` (an error line) with every shipped file's full path replaced by its name (``paper/sine_025hz``): the
    name the user gave, not the site-packages path it resolved to."""
    root = str(shipped_root().resolve())
    return re.sub(re.escape(root) + r"/([\w./-]+?)\.yaml\b", r"\1", text)


def spec_path(text: str | Path) -> Path:
    """A file argument as given if it exists, else the shipped file of that name, else as given (the loader then
    reports it missing). Never raises: usable as an argparse ``type``."""
    path = Path(text)
    if path.exists():
        return path
    try:
        return shipped(str(text))
    except FileNotFoundError:
        return path
