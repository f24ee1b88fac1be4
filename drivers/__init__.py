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
    "can": (
        "rig.drivers.can.backend",
        "CANBackend",
        "the CAN DAQ through any python-can interface (-i socketcan -c can0; -i virtual --emulator)",
    ),
    "canopen": (
        "rig.drivers.canopen.backend",
        "CANopenBackend",
        "a CANopen (CiA 301/401) DAQ node through any python-can interface; the station names its channels",
    ),
    "dbc": (
        "rig.drivers.can.dbc_backend",
        "DbcBackend",
        "a DAQ that speaks its own DBC (any python-can interface); the station maps its signals to channels",
    ),
    "replay": (
        "rig.drivers.can.replay",
        "ReplayBackend",
        "a recorded bus.log played tick by tick, open loop (rig replay)",
    ),
}

#: other names of built-in backends, kept working: ``socketcan`` was the CAN backend's name before 0.2, though it runs
#: over any python-can interface (SocketCAN is one)
ALIASES: dict[str, str] = {"socketcan": "can"}

REGISTRY = Registry("backend", "rig.backends", BUILTIN, Backend, ALIASES)


def backend_names() -> list[str]:
    """Built-in and installed backend names (without the aliases)."""
    return REGISTRY.names()


def backend_class(name: str) -> type[Backend]:
    """The backend class for ``name`` (a name from :func:`backend_names`, an alias, a plugin or ``module:Class``).

    Raises:
        UnknownNameError / InputError: no such backend, or a plugin that cannot be loaded.
        BackendUnavailableError: a built-in whose driver cannot be imported on this machine.
    """
    try:
        return REGISTRY.get(name)
    except ImportError as e:
        raise BackendUnavailableError(f"backend {name!r} is not available here: {e}") from e
