"""The I/O layer: the backend contract (:mod:`drivers.base`) and a registry of backends by name.

Backends are imported only when asked for (python-can style), so a missing driver package fails only when its
backend is requested, with an error that lists the valid names.
"""

from __future__ import annotations

import importlib

from rig.errors import BackendUnavailableError, UnknownNameError

#: name -> (module, class, one-line description)
BACKENDS: dict[str, tuple[str, str, str]] = {
    "sim": ("drivers.sim", "SimBackend", "simulated cylinder and valve (spec §1), lockstep or --realtime"),
    "socketcan": ("drivers.can_daq", "CANBackend",
                  "the CAN DAQ through any python-can interface (-i socketcan -c can0; -i virtual --emulator)"),
    "replay": ("drivers.replay", "ReplayBackend", "a recorded bus.log played tick by tick, open loop (rig replay)"),
}


def backend_names() -> list[str]:
    return sorted(BACKENDS)


def backend_class(name: str):
    """The backend class registered as ``name``.

    Raises:
        UnknownNameError: no such backend (the message lists the valid ones).
        BackendUnavailableError: its driver cannot be imported on this machine.
    """
    if name not in BACKENDS:
        raise UnknownNameError(f"unknown backend {name!r}; valid backends: {', '.join(backend_names())}")
    module, cls, _ = BACKENDS[name]
    try:
        return getattr(importlib.import_module(module), cls)
    except ImportError as e:
        raise BackendUnavailableError(f"backend {name!r} is not available here: {e}") from e
