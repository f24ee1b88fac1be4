"""Whether the kernels are in numba's cache (rig/core/kernel_cache.py), found without importing them."""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

from rig.core import kernel_cache


def _tag() -> str:
    return f"py{sys.version_info.major}{sys.version_info.minor}"


def test_an_empty_cache_misses_every_kernel_module_and_an_index_per_module_completes_it(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert kernel_cache.missing() == list(kernel_cache.KERNEL_MODULES)

    # numba keeps one index per function, MODULE.FUNC-LINE.pyXY.nbi, in a folder named by the source's folder and the
    # SHA-1 of its path (two modules named kernels.py in two packages are apart)
    def index(name: str, tag: str = _tag()) -> None:
        src = Path(importlib.util.find_spec(name).origin).absolute()
        d = tmp_path / f"{src.parent.name}_{hashlib.sha1(str(src.parent).encode()).hexdigest()}"
        d.mkdir(exist_ok=True)
        (d / f"{src.stem}.some_kernel-12.{tag}.nbi").write_bytes(b"")

    *first, last = kernel_cache.KERNEL_MODULES
    for name in first:
        index(name)
    assert kernel_cache.missing() == [last]
    index(last, "py27")  # an index of another Python is not this one's
    assert kernel_cache.missing() == [last]
    index(last)
    assert kernel_cache.missing() == []


def test_a_module_that_cannot_be_found_counts_as_missing(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert kernel_cache.missing(("rig.no_such_module", "nosuchpackage.kernels")) == [
        "rig.no_such_module",
        "nosuchpackage.kernels",
    ]


def test_without_a_cache_dir_the_index_beside_the_source_counts(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # numba's user-wide fallback: empty here
    src = Path(__import__("rig.plant.kernels", fromlist=["x"]).__file__)
    beside = list((src.parent / "__pycache__").glob(f"kernels.*.{_tag()}.nbi"))
    # this checkout's kernels were compiled by make install (python -m rig.run.warm)
    assert beside and "rig.plant.kernels" not in kernel_cache.missing()
