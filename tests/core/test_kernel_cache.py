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


def test_a_cache_compiled_against_other_sources_of_its_callees_is_dropped(tmp_path, monkeypatch):
    """numba keys a cache on its own file: the compiled loop's must go when a kernel it calls changes."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    pkg = tmp_path / "src" / "pk"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text("# calls callee's kernels\n")
    (pkg / "callee.py").write_text("K = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    src = (pkg / "caller.py").absolute()
    d = tmp_path / f"{src.parent.name}_{hashlib.sha1(str(src.parent).encode()).hexdigest()}"
    d.mkdir()
    files = [d / f"caller._chunk-9.{_tag()}.nbi", d / f"caller._chunk-9.{_tag()}.1.nbc"]
    other = d / f"callee.k-1.{_tag()}.nbi"
    for f in (*files, other):
        f.write_bytes(b"x")
    deps = ("pk.callee",)
    # cached with no note of what it was compiled with: not trusted
    assert kernel_cache.drop_if_stale("pk.caller", deps) is True
    assert not any(f.exists() for f in files) and other.exists()
    for f in files:
        f.write_bytes(b"x")
    kernel_cache.stamp_depends("pk.caller", deps)  # compiled now, with the callee as it is
    assert kernel_cache.drop_if_stale("pk.caller", deps) is False and all(f.exists() for f in files)
    (pkg / "callee.py").write_text("K = 2\n")  # the callee changed: the caller's cache is stale
    assert kernel_cache.drop_if_stale("pk.caller", deps) is True and not any(f.exists() for f in files)
    assert kernel_cache.drop_if_stale("pk.caller", deps) is False  # nothing left to drop
    # a callee edited after this process imported the caller: the stamp is of the sources it compiled with
    for f in files:
        f.write_bytes(b"x")
    (pkg / "callee.py").write_text("K = 3\n")
    kernel_cache.stamp_depends("pk.caller", deps)
    assert kernel_cache.drop_if_stale("pk.caller", deps) is True  # so the next process compiles afresh
    assert kernel_cache.drop_if_stale("pk.nowhere", deps) is False  # a module that cannot be found: left to numba


def test_the_compiled_loop_names_every_module_whose_kernels_it_takes_in():
    import ast

    from rig.run import compiled

    tree = ast.parse(Path(compiled.__file__).read_text())
    # the module's own imports (a warm-up's, inside its function, build objects and compile nothing in)
    imported = {n.module for n in tree.body if isinstance(n, ast.ImportFrom) and n.module}
    kernels = {m for m in imported if m.startswith(("rig.plant", "rig.controllers"))}
    assert kernels <= set(compiled.DEPENDS_ON), kernels - set(compiled.DEPENDS_ON)
    assert "rig.run.compiled" in kernel_cache.KERNEL_MODULES
