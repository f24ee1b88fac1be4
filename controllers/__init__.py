"""Controllers by name, imported only when asked for. See :mod:`controllers.base` for the contract."""

from __future__ import annotations

import importlib

from rig.errors import UnknownNameError

#: name -> (module, class, one-line description)
CONTROLLERS: dict[str, tuple[str, str, str]] = {
    "baseline": ("controllers.baseline", "BaselineController",
                 "PID with velocity/acceleration feed-forward and anti-windup, TD velocity"),
    "drc": ("controllers.backstepping", "DRC",
            "deterministic robust backstepping control, θ̂ fixed (Chen et al. 2019)"),
    "arc": ("controllers.backstepping", "ARC",
            "adaptive robust control, projection adaptation of θ (Chen et al. 2019)"),
    "arnnc": ("controllers.backstepping", "ARNNC",
              "adaptive robust neural network control, ARC + two 48-neuron RBF nets (Chen et al. 2019)"),
}


def controller_names() -> list[str]:
    return sorted(CONTROLLERS)


def controller_class(name: str):
    """The controller class registered as ``name``; raises UnknownNameError listing the valid names."""
    if name not in CONTROLLERS:
        raise UnknownNameError(f"unknown controller {name!r}; valid controllers: {', '.join(controller_names())}")
    module, cls, _ = CONTROLLERS[name]
    return getattr(importlib.import_module(module), cls)
