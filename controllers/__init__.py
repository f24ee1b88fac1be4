"""Controllers by name: built in, installed plugins (entry-point group ``rig.controllers``) or
``package.module:Class``. See :mod:`rig.controllers.base` for the contract and :mod:`rig.core.registry` for the
lookup."""

from __future__ import annotations

from rig.controllers.base import Controller, ControllerParams, LearningController, Trajectory, sinusoid_trajectory
from rig.core.registry import Registry

#: what a controller's author and a script use: the contract, its parameters' base, and the controllers by name
__all__ = [
    "Controller",
    "ControllerParams",
    "LearningController",
    "REGISTRY",
    "Trajectory",
    "controller_class",
    "controller_names",
    "sinusoid_trajectory",
]

#: name -> (module, class, one-line description)
BUILTIN: dict[str, tuple[str, str, str]] = {
    "baseline": (
        "rig.controllers.baseline",
        "BaselineController",
        "PID with velocity/acceleration feed-forward and anti-windup, TD velocity",
    ),
    "drc": (
        "rig.controllers.backstepping.laws",
        "DRC",
        "deterministic robust backstepping control, θ̂ fixed (Chen et al. 2019)",
    ),
    "arc": (
        "rig.controllers.backstepping.laws",
        "ARC",
        "adaptive robust control, projection adaptation of θ (Chen et al. 2019)",
    ),
    "arnnc": (
        "rig.controllers.backstepping.laws",
        "ARNNC",
        "adaptive robust neural network control, ARC + two 48-neuron RBF nets (Chen et al. 2019)",
    ),
    "arnnc_plus": (
        "rig.controllers.backstepping.laws",
        "ARNNCPlus",
        "ARNNC plus practitioner's modifications (leakage, freeze on a cushion, ...), each a switch",
    ),
}

REGISTRY = Registry("controller", "rig.controllers", BUILTIN, Controller)


def controller_names() -> list[str]:
    """Built-in and installed controller names."""
    return REGISTRY.names()


def controller_class(name: str) -> type[Controller]:
    """The controller class for ``name`` (built-in, plugin or ``module:Class``); raises InputError if none."""
    return REGISTRY.get(name)
