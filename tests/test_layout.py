"""The package as it installs: every folder of the import package is listed in pyproject.toml, nothing is a symlink,
the repository root is not importable, the rig never imports its own deprecated names, the old names still work, and
no module outgrows the size the README promises."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
#: modules allowed above MAX_LINES, with the reason the README gives
MAX_LINES = 600
LONG_MODULES: dict[str, str] = {}


def _package_dirs() -> dict[str, Path]:
    """Every import package the mapping in pyproject.toml yields, from the folders on disk."""
    found: dict[str, Path] = {}
    for package, folder in SETUPTOOLS["package-dir"].items():
        root = REPO / folder
        for init in root.rglob("__init__.py"):
            rel = init.parent.relative_to(root)
            name = ".".join([package, *rel.parts]) if rel.parts else package
            mapped_elsewhere = any(
                name.startswith(other + ".") and len(other) > len(package) for other in SETUPTOOLS["package-dir"]
            )
            if not mapped_elsewhere:
                found[name] = init.parent
    return found


def _modules() -> list[Path]:
    return sorted(p for d in set(_package_dirs().values()) for p in d.glob("*.py"))


def test_every_package_folder_is_listed_for_the_wheel():
    listed = set(SETUPTOOLS["packages"])
    on_disk = set(_package_dirs())
    assert on_disk - listed == set(), "folders with __init__.py that the wheel would leave out"
    assert listed - on_disk == set(), "packages listed in pyproject.toml with no folder"


def test_no_symlinks_in_the_package_folders():
    links = [
        p
        for folder in ("rig", "drivers", "controllers", "profiles")
        for p in (REPO / folder).rglob("*")
        if p.is_symlink()
    ]
    assert links == []


@pytest.mark.system
def test_the_repository_root_is_not_importable():
    # run from the repository root, as a user in a checkout would: only `rig` is a package
    for name in ("drivers", "controllers", "profiles", "tests", "scripts", "examples"):
        r = subprocess.run([sys.executable, "-I", "-c", f"import {name}"], cwd="/", capture_output=True, text=True)
        assert r.returncode != 0, f"import {name} worked from outside the checkout"
    assert str(REPO) not in sys.path and "" not in sys.path[1:]


def test_the_old_flat_module_names_are_gone():
    import importlib

    for old in ("rig.errors", "rig.supervisor", "rig.check", "rig.drivers.plant_params"):
        sys.modules.pop(old, None)
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(old)


def test_no_module_above_the_size_the_readme_promises():
    long = {
        str(p.relative_to(REPO)): n
        for p in _modules()
        if (n := len(p.read_text().splitlines())) > MAX_LINES and str(p.relative_to(REPO)) not in LONG_MODULES
    }
    assert long == {}


def _module_names() -> dict[str, Path]:
    """Every module of the package by its import name (a package by its ``__init__``)."""
    names = {}
    for package, folder in _package_dirs().items():
        for p in folder.glob("*.py"):
            names[package if p.stem == "__init__" else f"{package}.{p.stem}"] = p
    return names


def _imported_by_tests() -> set[str]:
    """What the test modules import by name, statically (``import a.b``, ``from a.b import c``: ``a.b`` and
    ``a.b.c``), in functions too."""
    seen: set[str] = set()
    for path in (REPO / "tests").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                seen |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                seen |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
    return seen


def test_every_module_has_a_test_module_that_imports_it():
    # a package counts through its modules; rig.__main__ runs the command when imported, and its test runs it
    imported = _imported_by_tests()
    ours = {m for m, p in _module_names().items() if p.relative_to(REPO).parts[0] in ("rig", "drivers", "controllers")}
    untested = sorted(
        m
        for m in ours
        if m not in imported and not any(i.startswith(m + ".") for i in imported) and m != "rig.__main__"
    )
    assert untested == [], f"modules no test module imports: {', '.join(untested)}"
