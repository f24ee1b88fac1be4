"""``--junit FILE``, as every command that can gate a CI takes it: checked when the arguments are parsed, before
anything runs, so a bad path never costs a run."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.core.writable import cannot_write


def junit_path(text: str) -> Path:
    """An argparse ``type``: the JUnit file's path; raises :class:`argparse.ArgumentTypeError` for a directory, a
    path whose directory cannot be created, or one the rig cannot write (a read-only file system, no permission:
    tried, :func:`~rig.core.writable.cannot_write`)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a directory; give a file name such as {path / 'junit.xml'}")
    parent = next((p for p in path.absolute().parents if p.exists()), None)
    if parent is None or not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: its directory cannot be created ({parent} is not a directory)")
    why = cannot_write(path)
    if why is not None:
        raise argparse.ArgumentTypeError(f"{text}: cannot write it ({why})")
    return path


def add_junit_arg(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--junit", metavar="FILE", type=junit_path, help=f"also write a JUnit XML report ({what})")
    p.add_argument(
        "--junit-properties",
        action="store_true",
        help="in the JUnit report, each case's properties (record, seed, outcome, metrics) in a <properties> element "
        "of its own too, as pytest and GitLab read them; without it the file is valid against the Jenkins JUnit "
        "schema and they are lines of the case's system-out",
    )
