"""Where the running rig comes from: its package version and, when it runs from a git checkout, the commit and
whether the checkout has uncommitted changes to tracked files (``dirty``).

Read once per process (a suite's runs share it); ``git`` missing, a checkout it refuses to read, or an installed
copy outside any checkout all give ``None`` — never an error: a record must not fail for want of provenance.
"""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path

#: the directory holding the ``rig`` package (the repository root when running from a checkout)
SOURCE_ROOT = Path(__file__).resolve().parents[2]


def rig_version() -> str:
    try:
        return metadata.version("rig")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            # --no-optional-locks: a status never rewrites the index (a run beside the user's own git commands, or in
            # make test-can's guest over 9p, once truncated it mid-commit)
            ["git", "--no-optional-locks", "-C", str(SOURCE_ROOT), *args],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def git_state() -> dict[str, object] | None:
    """``{"commit": sha, "dirty": bool}`` of the checkout the rig runs from, or None when it is not one."""
    if not (SOURCE_ROOT / ".git").exists():  # a directory in a clone, a file in a worktree
        return None
    top = _git("rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != SOURCE_ROOT:
        return None  # the package sits inside some other repository: not the rig's own history
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no")
    if not commit or status is None:
        return None
    return {"commit": commit, "dirty": bool(status)}


def version_line() -> str:
    """``rig 0.2.0`` and, from a checkout, ``(git 1a2b3c4d, dirty)``: what ``rig --version`` prints."""
    g = git_state()
    if g is None:
        return f"rig {rig_version()}"
    return f"rig {rig_version()} (git {str(g['commit'])[:12]}{', dirty' if g['dirty'] else ''})"
