"""Whether the rig's numba kernels are compiled into numba's cache yet.

Every kernel is ``@njit(cache=True)``: the first process that calls it compiles it (seconds idle, a minute on a loaded
machine) and writes it to the cache, where every later process loads it. ``make install`` compiles them
(``python -m rig.tools.warm``); a run that finds them missing (a wheel installed by pip, a new numba) says in one line
that it compiles them now and how long it took, instead of a silent first run.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

#: the modules that hold the built-in kernels
KERNEL_MODULES = (
    "rig.plant.kernels",
    "rig.plant.resim",
    "rig.controllers.td",
    "rig.controllers.baseline",
    "rig.controllers.backstepping.kernels",
    "rig.run.compiled",
)


def _subpath(source: Path) -> str:
    """numba's folder for a source file's cache under a cache directory: the source folder's name and the SHA-1 of
    its absolute path (numba.core.caching's ``get_suitable_cache_subpath``)."""
    folder = source.absolute().parent
    return f"{folder.name}_{hashlib.sha1(str(folder).encode()).hexdigest()}"


def _index_dirs(source: Path) -> list[Path]:
    """Where numba keeps a module's cache index: under ``NUMBA_CACHE_DIR`` when set, else ``__pycache__`` beside the
    source, or numba's user-wide fallback when it cannot write there."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return [Path(os.environ["NUMBA_CACHE_DIR"]) / _subpath(source)]
    cache_home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return [source.parent / "__pycache__", cache_home / "numba" / _subpath(source)]


def missing(modules: tuple[str, ...] = KERNEL_MODULES) -> list[str]:
    """The kernel modules with no cache index for this Python (``MODULE.FUNC-LINE.pyXY.nbi``), found without
    importing them. Never raises: a module that cannot be found counts as missing."""
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    out = []
    for name in modules:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is None or not spec.origin:
            out.append(name)
            continue
        source = Path(spec.origin)
        stem = source.stem
        found = any(next(d.glob(f"{stem}.*.{tag}.nbi"), None) for d in _index_dirs(source) if d.is_dir())
        if not found:
            out.append(name)
    return out


def _source_of(name: str) -> Path | None:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    return Path(spec.origin) if spec is not None and spec.origin else None


def _depends(module: str, depends_on: tuple[str, ...]) -> tuple[Path | None, str]:
    """The module's source and the hash of the sources it depends on."""
    h = hashlib.sha1()
    for name in depends_on:
        dep = _source_of(name)
        try:
            h.update(dep.read_bytes() if dep is not None else name.encode())
        except OSError:
            h.update(name.encode())
    return _source_of(module), h.hexdigest()


def _cache_files(d: Path, stem: str) -> list[Path]:
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    return [*d.glob(f"{stem}.*.{tag}.nbi"), *d.glob(f"{stem}.*.{tag}.*.nbc")]


def _stamp(d: Path, stem: str) -> Path:
    return d / f"{stem}.depends.py{sys.version_info.major}{sys.version_info.minor}.sha1"


#: per module, the hash of its callees' sources as drop_if_stale saw them when the module was imported
_SEEN: dict[str, str] = {}


def drop_if_stale(module: str, depends_on: tuple[str, ...]) -> bool:
    """Remove ``module``'s cached kernels unless they were cached with the modules they call into as they are now.

    numba keys a cached kernel on its own source file only: a kernel that calls kernels of other modules (the
    compiled loop calls the plant's and the controllers') would keep running their old code after an edit or an
    upgrade that left its own file alone. :func:`stamp_depends` keeps the hash of ``depends_on``'s sources beside
    the cache; cache files with another hash, or none, go, and numba compiles afresh. Returns True when it removed
    any. Never raises: a cache it cannot read or remove is left to numba.
    """
    source, digest = _depends(module, depends_on)
    if source is None:
        return False
    _SEEN[module] = digest  # the sources this process compiles with: what stamp_depends notes, edits since aside
    removed = False
    for d in _index_dirs(source):
        try:
            stamp = _stamp(d, source.stem)
            if not d.is_dir() or (stamp.is_file() and stamp.read_text() == digest):
                continue
            for f in _cache_files(d, source.stem):
                f.unlink(missing_ok=True)
                removed = True
            stamp.unlink(missing_ok=True)
        except OSError:
            continue
    return removed


def stamp_depends(module: str, depends_on: tuple[str, ...]) -> None:
    """Note, beside ``module``'s cached kernels, the sources they were compiled with (:func:`drop_if_stale`); call it
    once they are compiled. Never raises."""
    source, digest = _depends(module, depends_on)
    if source is None:
        return
    digest = _SEEN.get(module, digest)
    for d in _index_dirs(source):
        try:
            if d.is_dir() and _cache_files(d, source.stem):
                _stamp(d, source.stem).write_text(digest)
        except OSError:
            continue
