"""A package's public names, imported when first used (PEP 562): ``from rig.run import RunRequest, run`` works, and
``import rig.run`` alone — which the command line does for its signal handling — imports none of the run's machinery
(numba, the plant, the writers)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(
    package: str, modules: dict[str, tuple[str, ...]]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` whose public names live in the ``modules`` given (a module ->
    its names map); raises AttributeError, as a module does, for any other name."""
    names = {name: module for module, group in modules.items() for name in group}

    def __getattr__(name: str) -> Any:
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(module), name)

    def __dir__() -> list[str]:
        return sorted(names)

    return __getattr__, __dir__
