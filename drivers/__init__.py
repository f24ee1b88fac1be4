"""The I/O layer: the backend contract (:mod:`rig.drivers.base`) and backends by name — built in, installed
plugins (entry-point group ``rig.backends``) or ``package.module:Class`` (:mod:`rig.core.registry`).

Built-in backends are imported only when asked for (python-can style), so a missing driver package fails only when
its backend is requested, with an error that says so.
"""

from __future__ import annotations

from rig.core.errors import BackendUnavailableError
from rig.core.registry import Registry
from rig.drivers.base import Backend

#: name -> (module, class, one-line description)
BUILTIN: dict[str, tuple[str, str, str]] = {
    "sim": ("rig.drivers.sim", "SimBackend", "simulated cylinder and valve (docs/plant.md), lockstep or --realtime"),
    "socketcan": (
        "rig.drivers.can.backend",
        "CANBackend",
        "the CAN DAQ through any python-can interface (-i socketcan -c can0; -i virtual --emulator)",
    ),
    "replay": (
        "rig.drivers.can.replay",
        "ReplayBackend",
        "a recorded bus.log played tick by tick, open loop (rig replay)",
    ),
}

REGISTRY = Registry("backend", "rig.backends", BUILTIN, Backend)


def backend_names() -> list[str]:
    """Built-in and installed backend names."""
    return REGISTRY.names()


def backend_class(name: str) -> type[Backend]:
    """The backend class for ``name``.

    Raises:
        UnknownNameError / InputError: no such backend, or a plugin that cannot be loaded.
        BackendUnavailableError: a built-in whose driver cannot be imported on this machine.
    """
    try:
        return REGISTRY.get(name)
    except ImportError as e:
        raise BackendUnavailableError(f"backend {name!r} is not available here: {e}") from e
