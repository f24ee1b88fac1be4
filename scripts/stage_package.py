"""Copy the `rig` import package as it installs (pyproject's package-dir mapping) to a directory, for static tools.

import-linter (grimp) and mypy find modules by walking folders, and no static tool follows setuptools' package-dir
mapping of drivers/, controllers/ and profiles/ into `rig`; `make lint` runs them on this copy instead, so they see
exactly the package users get. Usage: python scripts/stage_package.py DEST (DEST is emptied first).
"""

from __future__ import annotations

import shutil
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def stage(dest: Path) -> None:
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapping: dict[str, str] = setuptools["package-dir"]
    if dest.exists():
        shutil.rmtree(dest)
    # parents first, so a mapped subpackage (rig.drivers) lands inside its parent's copy
    for package in sorted(mapping, key=lambda p: p.count(".")):
        src = ROOT / mapping[package]
        target = dest.joinpath(*package.split("."))
        shutil.copytree(src, target, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"), dirs_exist_ok=True)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__.strip().splitlines()[-1])
    stage(Path(sys.argv[1]))
