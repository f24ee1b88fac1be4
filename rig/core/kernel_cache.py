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
    "rig.core.physics",
    "rig.plant.kernels",
    "rig.plant.resim",
    "rig.controllers.td",
    "rig.controllers.baseline",
    "rig.controllers.backstepping.kernels",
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
