"""The I/O layer: the backend contract (:mod:`rig.drivers.base`) and backends by name — built in, installed
plugins (entry-point group ``rig.backends``) or ``package.module:Class`` (:mod:`rig.core.registry`).

Built-in backends are imported only when asked for (python-can style), so a missing driver package fails only when
its backend is requested, with an error that says so.
"""

from __future__ import annotations

from rig.core.errors import BackendUnavailableError
from rig.core.registry import Registry
from rig.drivers.base import SAFE_COMMAND_V, Backend, BackendState, RunSetup

#: what a backend's author and a script use: the contract, its set-up data, and the backends by name
__all__ = ["Backend", "BackendState", "REGISTRY", "RunSetup", "SAFE_COMMAND_V", "backend_class", "backend_names"]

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


#: the built-in backends that talk to a CAN bus: whether their plant is real, and lives outside the run, follows
#: from the interface and the emulator option alone (what :func:`plant_judge` answers without importing python-can)
CAN_BACKENDS = ("can", "canopen", "dbc")
#: python-can's in-process bus and the rig's own two-process one: every node on them is this machine's
LOCAL_INTERFACES = ("virtual", "rig_ipc")


class _CanPlant:
    """The built-in CAN backends' judgement of their plant from options that name the interface outright (not
    through a python-can config file): the same answer as their classes' ``real_plant`` and ``external_plant``."""

    @classmethod
    def real_plant(cls, options: dict) -> bool:
        return options["interface"] not in LOCAL_INTERFACES

    @classmethod
    def external_plant(cls, options: dict) -> bool:
        return not options.get("emulator")


def plant_judge(name: str, options: dict) -> type:
    """What answers ``real_plant(options)`` and ``external_plant(options)`` for the backend ``name``: for a
    built-in CAN backend whose options name the interface outright, a judge that imports nothing (``rig list``
    stays light); else the backend's class. Raises as :func:`backend_class` does."""
    named = isinstance(options.get("interface"), str) and not ({"config", "context"} & set(options))
    if ALIASES.get(name, name) in CAN_BACKENDS and named:
        return _CanPlant
    return backend_class(name)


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
