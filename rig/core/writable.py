"""Whether a file can be written, found by trying before anything runs: a bad output path is bad input, refused at
once, not found after a run (or a measurement) has been paid for.

The answer comes from the file system, never from permission bits: root ignores those, while a read-only mount
refuses root as well (``os.access`` says yes to root either way). Nothing but the standard library and the rig's
errors, so that an option's check costs no imports.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from rig.core.errors import InputError


def cannot_write(path: Path | str, replace: bool = False) -> str | None:
    """Why a file cannot be written at ``path``, as the OS says it (``Read-only file system``, ``Permission
    denied``, ``not a directory``), or None when it can. Its missing directories count as creatable when the
    nearest existing one takes a new file.

    Trying leaves nothing behind: an existing file is opened for appending, nothing written (its content and
    modification time are kept); a directory takes a temporary file, removed at once. ``replace``: the file is to
    be replaced by renaming a new one over it (an atomic write), so its directory must take a new file even when
    the file exists. Never raises."""
    path = Path(path)
    if "\0" in str(path):  # the OS takes no such name (Python raises ValueError before asking it)
        return "a NUL byte in the path"
    try:
        if path.is_file():
            with open(path, "ab"):
                pass
            if not replace:
                return None
            return _cannot_create_in(path.parent)
        if path.exists():
            return "not a regular file"
        parent = next((p for p in path.absolute().parents if p.exists()), None)
        if parent is None or not parent.is_dir():
            return f"{parent} is not a directory"
        return _cannot_create_in(parent)
    except OSError as e:
        return e.strerror or str(e)


def cannot_write_in(directory: Path | str) -> str | None:
    """Why files cannot be written in ``directory`` — created as needed, so the nearest existing one must take a
    new file — or None when they can; tried as :func:`cannot_write` does. Never raises."""
    directory = Path(directory)
    if "\0" in str(directory):
        return "a NUL byte in the path"
    if directory.exists() and not directory.is_dir():
        return "not a directory"
    parent = next((p for p in (directory.absolute(), *directory.absolute().parents) if p.exists()), None)
    if parent is None or not parent.is_dir():
        return f"cannot create it ({parent} is not a directory)"
    why = _cannot_create_in(parent)
    if why is None:
        return None
    return f"cannot write in it ({why})" if parent == directory.absolute() else f"cannot create it ({why})"


def make_out_dir(directory: Path | str, option: str = "--out") -> Path:
    """Create the output directory ``directory`` (and its parents), as a command does before its first run, and
    try a file in it; returns it. Raises InputError naming ``option`` for one it cannot create or write in (a
    read-only file system, a file in the way): bad input, not a failure of the rig."""
    directory = Path(directory)
    why = cannot_write_in(directory)
    if why is None:
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            why = f"cannot create it ({e.strerror or e})"
    if why is not None:
        raise InputError(f"{option} {directory}: {why}")
    return directory


def _cannot_create_in(directory: Path) -> str | None:
    try:
        fd, tmp = tempfile.mkstemp(prefix=".rig-write-probe.", dir=directory)
    except OSError as e:
        return e.strerror or str(e)
    os.close(fd)
    os.unlink(tmp)
    return None


def check_batch_dir(
    directory: Path | str, kind: str, marks: tuple[str, ...], resume: bool = False, replace: bool = False
) -> None:
    """The one guard of a batch command's output directory (campaign, tune, identify), before anything is written.

    A new ``kind`` needs a new or empty directory: one that holds an earlier ``kind`` (any of its ``marks`` files)
    is refused with how to continue it (``--resume DIR``) — or, with ``replace``, taken, its files to be written
    over (``rig identify`` again into its own directory) — and any other non-empty one with "choose a new
    directory". ``resume``: the directory must hold a ``kind``. Raises InputError naming ``--out`` or ``--resume``;
    nothing is created here (:func:`make_out_dir` does)."""
    directory = Path(directory)
    held = [m for m in marks if (directory / m).is_file()]
    listed = " or ".join(marks)
    if resume:
        if not directory.is_dir():
            raise InputError(f"--resume {directory}: no such directory")
        if not held:
            raise InputError(f"--resume {directory}: holds no {kind} ({listed})")
        return
    if not directory.exists():
        return
    if not directory.is_dir():
        raise InputError(f"--out {directory}: exists and is not a directory")
    if held:
        if replace:
            return
        raise InputError(
            f"--out {directory}: holds a {kind} already ({held[0]}); continue it with --resume {directory}"
        )
    if any(directory.iterdir()):
        raise InputError(f"--out {directory}: exists and is not empty; choose a new directory")
