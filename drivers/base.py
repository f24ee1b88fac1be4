"""The backend contract: one lifecycle and one read/write path for every I/O backend (sim, CAN DAQ, replay).

Lifecycle (ros2_control style): ``open()`` -> ``arm()`` -> ``disarm()`` -> ``close()``. Reads are allowed once
open; writes only while armed. ``disarm()`` writes :meth:`safe_command` (valve centred, 5.0 V); ``close()`` is
idempotent and disarms first. The public ``read``/``write`` check the state once here and call the private
hooks each backend overrides.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from rig.errors import BackendStateError

SAFE_COMMAND_V = 5.0
U_MIN_V = 0.0
U_MAX_V = 10.0

#: the measurement every backend delivers, in this order
MEASUREMENT_NAMES = ("y_x_m", "y_pa_pa", "y_pb_pa")


class Backend(ABC):
    """Base class of the I/O backends. Subclasses implement ``_open``, ``_read``, ``_write``, ``_close``."""

    name = "?"
    #: names of the columns of :meth:`truth` (empty when the backend cannot know the truth, as on hardware)
    truth_names: tuple[str, ...] = ()
    #: True if the backend adds sensor disturbances itself (before quantisation); else the supervisor adds them
    injects_sensor_disturbance = False

    def __init__(self) -> None:
        self.state = "closed"
        self.last_command_v = SAFE_COMMAND_V

    # lifecycle -------------------------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the device; reads are allowed from here on, writes are refused until :meth:`arm`."""
        if self.state != "closed":
            raise BackendStateError(f"{self.name}: open() while {self.state}")
        self._open()
        self.state = "open"

    def arm(self) -> None:
        """Allow writes. Raises BackendStateError unless open."""
        if self.state != "open":
            raise BackendStateError(f"{self.name}: arm() while {self.state}")
        self.state = "armed"

    def disarm(self) -> None:
        """Write the safe command and refuse further writes. A no-op unless armed."""
        if self.state != "armed":
            return
        self.state = "open"  # first: nothing may command the valve after the safe command
        self._write(self.safe_command())
        self.last_command_v = self.safe_command()

    def close(self) -> None:
        """Disarm (safe command) and release the device. Idempotent; safe to call from any state."""
        if self.state == "closed":
            return
        try:
            self.disarm()
        finally:
            self.state = "closed"
            self._close()

    def safe_command(self) -> float:
        """The valve command that holds the cylinder safely: centred, 5.0 V."""
        return SAFE_COMMAND_V

    # per tick ----------------------------------------------------------------------------------------------------
    def read(self, tick: int) -> np.ndarray:
        """Measurement at control tick ``tick``: ``[y_x_m, y_pa_pa, y_pb_pa]`` (a view reused every tick)."""
        if self.state == "closed":
            raise BackendStateError(f"{self.name}: read() while closed")
        return self._read(tick)

    def write(self, u_v: float) -> None:
        """Apply valve command ``u_v`` (V) until the next write. Raises BackendStateError unless armed."""
        if self.state != "armed":
            raise BackendStateError(f"{self.name}: write() while {self.state}; arm() first")
        self._write(u_v)
        self.last_command_v = u_v

    @classmethod
    def create(cls, profile, *, seed: int, n_ticks: int, dist_x_m, x0_m: float, options: dict | None = None,
               run_dir=None, realtime: bool = False) -> "Backend":
        """The supervisor's factory: the backend for one run of ``profile``."""
        raise NotImplementedError

    @classmethod
    def check_options(cls, profile, options: dict) -> None:
        """Validate backend options before anything opens; raises InputError."""

    @classmethod
    def warm_up(cls) -> None:
        """Compile or load any kernels before a timed loop starts."""

    def truth(self) -> np.ndarray | None:
        """The true plant state after the last read, named by :attr:`truth_names` (None on hardware)."""
        return None

    def describe(self) -> dict[str, Any]:
        """Backend name and parameters for the run record."""
        return {"name": self.name}

    # hooks -------------------------------------------------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None: ...

    @abstractmethod
    def _read(self, tick: int) -> np.ndarray: ...

    @abstractmethod
    def _write(self, u_v: float) -> None: ...

    def _close(self) -> None:
        return None

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
