"""The backend contract: one lifecycle and one read/write path for every I/O backend (sim, CAN DAQ, replay).

Lifecycle (ros2_control style): ``open()`` -> ``arm()`` -> ``disarm()`` -> ``close()``. Reads are allowed once
open; writes only while armed. ``disarm()`` writes :meth:`safe_command` (valve centred, 5.0 V); ``close()`` is
idempotent and disarms first. The public ``read``/``write`` check the state once here and call the private
hooks each backend overrides.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from rig.core.contract import MEASUREMENT_NAMES, SAFE_COMMAND_V, U_MAX_V, U_MIN_V
from rig.core.errors import BackendStateError
from rig.plant.params import PlantParams

__all__ = [
    "Backend",
    "BackendState",
    "IO_CMD_TX",
    "IO_INSTANT_NAMES",
    "IO_SENSOR_RX",
    "IO_SYNC_TX",
    "LIVE_STALE_TICKS",
    "MEASUREMENT_NAMES",
    "PlantKernel",
    "RunSetup",
    "SAFE_COMMAND_V",
    "U_MAX_V",
    "U_MIN_V",
]

#: the slots of :meth:`Backend.bind_live_counters`' array: ticks without a fresh measurement
LIVE_STALE_TICKS = 0
#: how many slots the array has
LIVE_COUNTERS = 4
#: the slots of :attr:`Backend.io_ns`: when this tick's SYNC went out, its sample was received, its command went out
IO_SYNC_TX, IO_SENSOR_RX, IO_CMD_TX = 0, 1, 2
IO_INSTANT_NAMES = ("sync_tx", "sensor_rx", "cmd_tx")


class BackendState(StrEnum):
    """Where a backend is in its lifecycle (``open()`` → ``arm()`` → ``disarm()`` → ``close()``); equal to its
    string, as records and messages name it."""

    CLOSED = "closed"
    OPEN = "open"
    ARMED = "armed"


@dataclass(frozen=True)
class PlantKernel:
    """A simulated backend's tick as :func:`rig.plant.kernels.advance_and_sample` and its arrays, for the compiled
    lockstep loop (:mod:`rig.run.compiled`) to call directly: the workspace ``W`` (state and measurement rows), the
    tick parameters ``P``, the drawn ``noise`` and the per-tick ``ext`` inputs, all the backend's own; ``tick`` is
    the tick the state is at and ``u_v`` the command (V) held since. The loop hands the state back with
    :meth:`Backend.kernel_ran`."""

    W: np.ndarray
    P: np.ndarray
    noise: np.ndarray
    ext: np.ndarray
    tick: int
    u_v: float


@dataclass(frozen=True)
class RunSetup:
    """Everything a backend needs to know about the run it serves (plain data, built by the supervisor)."""

    plant: PlantParams  # the profile's plant: the sim backend and the DAQ emulator simulate it
    period_s: float
    n_ticks: int  # ticks 0 .. n_ticks - 1
    seed: int
    x0_m: float  # the reference's initial position: where a simulated piston starts
    dist_x_m: np.ndarray  # sensor disturbance per tick (m), for backends that inject it themselves
    options: dict[str, Any] = field(default_factory=dict)  # backend options (profile, station file, CLI)
    run_dir: Path | None = None  # where the backend may write its own artefacts (bus.log)
    realtime: bool = False
    # The profile's load forces per tick (None: the profile has none). The load on the piston from tick k to k + 1
    # is load_force_n[k] - load_stiffness_n_m[k] * x (N, positive towards +x). Only a backend with
    # ``applies_load_forces`` gets a run with them; the supervisor refuses the others.
    load_force_n: np.ndarray | None = None
    load_stiffness_n_m: np.ndarray | None = None

    @property
    def has_load(self) -> bool:
        """Whether the profile puts load forces on the piston."""
        return self.load_force_n is not None or self.load_stiffness_n_m is not None


class Backend(ABC):
    """Base class of the I/O backends. Subclasses implement ``_open``, ``_read``, ``_write``, ``_close``."""

    name = "?"
    #: names of the columns of :meth:`truth` (empty when the backend cannot know the truth, as on hardware)
    truth_names: tuple[str, ...] = ()
    #: True if the backend adds sensor disturbances itself (before quantisation); else the supervisor adds them
    injects_sensor_disturbance = False
    #: what the backend writes into the run directory per tick at most (bytes; the supervisor's disk estimate)
    disk_bytes_per_tick: int = 0
    #: True if the backend stamps :attr:`io_ns` itself (a socket's receive timestamp, none on a tick without a fresh
    #: sample; a frame's send, not the logging after it); else :meth:`read` and :meth:`write` stamp the sample and
    #: the command when ``_read`` and ``_write`` return
    stamps_io = False
    #: what the sensor instant of :attr:`io_ns` is, in the record's words
    sensor_rx_clock = "when read() returned"
    #: True if the backend can put the profile's load forces (``RunSetup.load_force_n``) on the piston: a simulated
    #: plant can, hardware cannot (its load is physical); the supervisor refuses a run with loads on the others
    applies_load_forces = False

    @classmethod
    def real_plant(cls, options: dict[str, Any]) -> bool:
        """Whether, with these options, the backend may drive a real cylinder: such a run is refused without
        ``--realtime`` and asks to be armed (a station file may declare its plant simulated). Default False: a
        backend of real hardware says so. Raises InputError for options it cannot judge."""
        return False

    @classmethod
    def external_plant(cls, options: dict[str, Any]) -> bool:
        """Whether the plant (real or simulated) lives outside the run — it is where the last run left it, and one
        run at a time may drive it: such runs start from the station's declared start and a batch serialises
        them. Default False (each run builds its own plant, as the sim backend does)."""
        return False

    def __init__(self) -> None:
        self.state = BackendState.CLOSED
        self.last_command_v = SAFE_COMMAND_V
        self._safe_pending = False  # a disarm began but its safe command may not have gone out
        #: whether the safe command went out through ``_write`` when the backend was last disarmed
        self.safe_command_sent = False
        #: counters another process reads while the run goes (the live readout), :meth:`bind_live_counters`
        self.live_counters: np.ndarray | None = None
        #: this tick's I/O instants (``time.perf_counter_ns``, −1: none), slots :data:`IO_SYNC_TX`,
        #: :data:`IO_SENSOR_RX`, :data:`IO_CMD_TX`; None (nothing stamped) unless :meth:`enable_io_instants`
        self.io_ns: np.ndarray | None = None

    def enable_io_instants(self) -> None:
        """Stamp each tick's I/O instants into :attr:`io_ns` from now on (a real-time run: the loop copies them into
        its rows; lockstep runs have no wall clock to stamp)."""
        self.io_ns = np.full(len(IO_INSTANT_NAMES), -1, dtype=np.int64)

    def bind_live_counters(self, counters: np.ndarray) -> None:
        """An int64 array in shared memory that the backend keeps up to date with its counters while the run goes:
        slot :data:`LIVE_STALE_TICKS` the ticks without a fresh measurement. Backends that count nothing ignore
        it."""
        self.live_counters = counters

    # lifecycle -------------------------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the device; reads are allowed from here on, writes are refused until :meth:`arm`."""
        if self.state != BackendState.CLOSED:
            raise BackendStateError(f"{self.name}: open() while {self.state}")
        self._open()
        self.state = BackendState.OPEN

    def arm(self) -> None:
        """Allow writes. Raises BackendStateError unless open."""
        if self.state != BackendState.OPEN:
            raise BackendStateError(f"{self.name}: arm() while {self.state}")
        self.state = BackendState.ARMED
        self.safe_command_sent = False

    def disarm(self) -> None:
        """Write the safe command and refuse further writes. A no-op unless armed."""
        if self.state != BackendState.ARMED:
            return
        self.state = BackendState.OPEN  # first: nothing may command the valve after the safe command
        self._safe_pending = True
        self._write(self.safe_command())
        self._safe_pending = False
        self.safe_command_sent = True
        self.last_command_v = self.safe_command()

    def close(self) -> None:
        """Disarm (safe command) and release the device. Idempotent; safe to call from any state."""
        if self.state == BackendState.CLOSED:
            return
        try:
            self.disarm()
            if self._safe_pending:  # a disarm cut short (an exception inside _write, a second Ctrl-C): again
                self._write(self.safe_command())
                self._safe_pending = False
                self.safe_command_sent = True
                self.last_command_v = self.safe_command()
        finally:
            self.state = BackendState.CLOSED
            self._close()

    def safe_command(self) -> float:
        """The valve command that holds the cylinder safely: centred, 5.0 V."""
        return SAFE_COMMAND_V

    # per tick ----------------------------------------------------------------------------------------------------
    def read(self, tick: int) -> np.ndarray:
        """Measurement at control tick ``tick``: ``[y_x_m, y_pa_pa, y_pb_pa]`` (a view reused every tick)."""
        if self.state == BackendState.CLOSED:
            raise BackendStateError(f"{self.name}: read() while closed")
        io = self.io_ns
        if io is None:
            return self._read(tick)
        io.fill(-1)
        meas = self._read(tick)
        if not self.stamps_io:
            io[IO_SENSOR_RX] = time.perf_counter_ns()
        return meas

    def write(self, u_v: float) -> None:
        """Apply valve command ``u_v`` (V) until the next write. Raises BackendStateError unless armed."""
        if self.state != BackendState.ARMED:
            raise BackendStateError(f"{self.name}: write() while {self.state}; arm() first")
        self._write(u_v)
        if self.io_ns is not None and not self.stamps_io:
            self.io_ns[IO_CMD_TX] = time.perf_counter_ns()  # the command is out: applied to the plant, or sent
        self.last_command_v = u_v

    @classmethod
    @abstractmethod
    def create(cls, setup: RunSetup) -> Backend:
        """The supervisor's factory: the backend for one run. Raises InputError for unusable options."""

    @classmethod  # noqa: B027 - an optional hook
    def check_options(cls, setup: RunSetup) -> None:
        """Validate ``setup.options`` before anything opens or any run directory exists; raises InputError."""

    @classmethod
    def conformance_options(cls, work_dir: Path) -> dict[str, Any]:
        """Options under which :func:`rig.tools.check.check_backend` can exercise this backend on this machine, with no
        hardware (``work_dir`` may hold files it needs); none by default."""
        return {}

    @classmethod  # noqa: B027 - an optional hook
    def warm_up(cls) -> None:
        """Compile or load any kernels before a timed loop starts."""

    def truth(self) -> np.ndarray | None:
        """The true plant state after the last read, named by :attr:`truth_names` (None on hardware)."""
        return None

    @classmethod
    def offers_plant_kernel(cls) -> bool:
        """Whether :meth:`plant_kernel` gives a kernel (False, the default: hardware, replays and plug-ins run on
        the Python loop)."""
        return False

    def plant_kernel(self) -> PlantKernel | None:
        """This backend's tick as a plant kernel the compiled lockstep loop calls, or None
        (:meth:`offers_plant_kernel`)."""
        return None

    def kernel_ran(self, tick: int, u_v: float) -> None:
        """After the compiled loop: it read tick ``tick`` last and last wrote ``u_v`` (V), through the arrays of
        :meth:`plant_kernel`; the backend takes up its state from there, as if :meth:`read` and :meth:`write` had
        run. Raises NotImplementedError unless :meth:`plant_kernel` gives a kernel."""
        raise NotImplementedError(f"{self.name}: no plant kernel")

    def describe(self) -> dict[str, Any]:
        """Backend name, parameters and counters for the run record's ``backend`` section."""
        return {"name": self.name}

    def record_sections(self) -> dict[str, Any]:
        """Further top-level sections for record.json (the replay's comparison, say); none by default."""
        return {}

    def measurements(self) -> list[dict[str, Any]]:
        """Pass/fail measurements the backend makes itself (the replay's command comparison): each a dict with
        ``name``, ``value``, ``min``, ``max``, ``outcome`` (PASS, FAIL or UNSET) and optionally ``detail`` (the
        reason's words). They decide the outcome together with the profile's criteria; none by default."""
        return []

    def artifacts(self) -> list[str]:
        """Files this backend wrote into ``setup.run_dir`` during this run (``bus.log``)."""
        return []

    def observed_command_v(self) -> float | None:
        """The command the device applies now, read back from the device's side rather than from what was sent
        (the conformance check uses it to see the safe command arrive); None if the backend cannot observe it."""
        return None

    # hooks -------------------------------------------------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None: ...

    @abstractmethod
    def _read(self, tick: int) -> np.ndarray: ...

    @abstractmethod
    def _write(self, u_v: float) -> None: ...

    def _close(self) -> None:
        return None

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
