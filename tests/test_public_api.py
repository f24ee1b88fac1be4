"""Each package's public face (docs/api.md): every name in ``__all__`` resolves, the page lists them all, importing a
package root loads nothing heavy, and the page's example script runs."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys

import pytest
from helpers import REPO

PACKAGES = ("rig.profile", "rig.run", "rig.record", "rig.controllers", "rig.drivers")
PAGE = (REPO / "docs" / "api.md").read_text()


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves_and_the_page_lists_it(package):
    mod = importlib.import_module(package)
    assert len(set(mod.__all__)) == len(mod.__all__)
    row = next(line for line in PAGE.splitlines() if line.startswith(f"| `{package}` |"))
    for name in mod.__all__:
        assert getattr(mod, name) is not None, name
        assert f"`{name}`" in row, f"docs/api.md does not list {package}.{name}"
    assert set(re.findall(r"`(\w+)`", row.split("|")[2])) == set(mod.__all__)
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        mod.nope  # noqa: B018


def test_a_package_root_imports_nothing_heavy():
    code = (
        "import sys, rig.run, rig.profile, rig.record\n"
        "print(sorted(m for m in ('numba', 'rig.run.supervisor', 'rig.run.session', 'pyarrow', 'scipy') "
        "if m in sys.modules))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stdout + p.stderr


def test_the_pages_example_runs():
    (block,) = re.findall(r"```python\n(.*?)```", PAGE, re.S)
    p = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert p.returncode == 0, p.stderr
    outcome, value, unit, engine = p.stdout.split()
    assert outcome in ("PASS", "FAIL") and float(value) > 0 and unit == "mm" and engine == "compiled"
