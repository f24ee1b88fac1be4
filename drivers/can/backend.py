"""The ``can`` backend: the rig side of the DAQ protocol over any python-can interface (SocketCAN, PCAN, Vector,
python-can's ``virtual``, ...); ``socketcan``, its name before rig 0.2, is an alias.

Per tick: send SYNC, wait for the SENSOR frame that answers it, decode it into the same measurement the sim backend
gives; ``write`` sends VALVE_CMD. Every frame sent and received goes to ``bus.log`` (candump ``-L`` format,
python-can's writer; ``bus_log: bus.asc`` or ``bus.blf`` chooses Vector ASC or BLF by extension), stamped in
simulated time in lockstep and in wall-clock time in real time. Counted every tick: stale ticks (no fresh SENSOR
frame), counter jumps, checksum failures, error frames; ``staleness_ticks`` (3 × the DBC cycle time) without a fresh
frame trips the supervisor, as do a DAQ watchdog status bit and bus-off. ``--emulator`` runs
:class:`rig.drivers.can.emulator.DaqEmulator` on the same channel inside this process, so the whole CAN path runs
without hardware on python-can's ``virtual`` interface.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import can
import numpy as np

from rig.core.errors import BackendIOError, BackendStateError, BackendUnavailableError, InputError, SafetyTrip
from rig.drivers.base import IO_CMD_TX, IO_SENSOR_RX, IO_SYNC_TX, LIVE_STALE_TICKS, Backend, RunSetup
from rig.drivers.can import protocol
from rig.drivers.can.emulator import DaqEmulator, EmulatorProcess, parse_faults
from rig.drivers.can.options import (
    BUS_LOG,
    BUS_LOG_NAMES,
    LOG_FORMATS,
    OFFSET_KEYS,
    bus_log_name,
    open_log_writer,
    sensor_offsets,
    validate_options,
)
from rig.drivers.sim import SimBackend

__all__ = [
    "BUS_LOG",
    "BUS_LOG_NAMES",
    "CANBackend",
    "LOG_FORMATS",
    "bus_log_name",
    "open_log_writer",
    "validate_options",
]
_check_channels = itertools.count()
_private_channels = itertools.count()
CAN_ERR_BUSOFF = 0x40


class CANBackend(Backend):
    name = "can"
    disk_bytes_per_tick = 250  # bus.log: SYNC, SENSOR, VALVE_CMD and the heartbeats in candump -L lines
    injects_sensor_disturbance = False
    # Load forces are physical on a bench: only the in-process DAQ emulator (the simulated plant behind the bus)
    # can apply a profile's load; check_options refuses them for a real DAQ.
    applies_load_forces = True
    stamps_io = True

    def __init__(
        self,
        options: dict[str, Any],
        period_s: float,
        n_ticks: int,
        run_dir: Path | None = None,
        realtime: bool = False,
        emulator_factory=None,
    ) -> None:
        super().__init__()
        self.options = dict(options)
        self.cfg = self.validated(self.options, period_s)
        if self.options.get("emulator") == "process":
            # this run's emulator and no other node: a channel of the run's own, which the emulator's process
            # listens on before this backend connects (two runs on one machine never meet on it)
            self.cfg["channel"] = f"{self.cfg['channel']}.{os.getpid()}.{next(_private_channels)}"
        self.where = f"{self.cfg['interface']}/{self.cfg['channel']}"
        self.period_s = period_s
        self.n_ticks = n_ticks
        self.realtime = realtime
        self.run_dir = Path(run_dir) if run_dir else None
        self.codec = protocol.Codec.load()
        self.stale_limit = protocol.staleness_ticks(period_s)
        self.stale_rule = "3 × its DBC cycle time"
        default_timeout = 0.6 * period_s if realtime else 0.25
        timeout = self.options.get("sensor_timeout_s")
        self.timeout_s = float(default_timeout if timeout is None else timeout)
        self.bus_log = bus_log_name(self.options)
        self.offsets = sensor_offsets(self.options)
        self.emulator_factory = emulator_factory
        # a DaqEmulator or an EmulatorProcess (rig.drivers.can.emulator), or what a station's emulator_factory makes
        self.emulator: Any = None
        self.bus: can.BusABC | None = None
        self._log: can.Listener | None = None
        self._log_written = False
        self._meas = np.zeros(3)
        self._ever_fresh = False
        # a DAQ centres the valve and raises its watchdog bit after 10 ms without a command, and clears it on the
        # first one: before this backend has sent a command the bit says nothing about this run
        self._commanded = False
        self._cmd_counter = 0
        self._hb_counter = 0
        self._last_sensor_counter: int | None = None
        self._consecutive_stale = 0
        self._tick = 0
        self._t0_wall = 0.0
        self._t0_us = 0
        self._period_us = round(period_s * 1e6)
        self._seq = 0
        self.counts = {
            "stale_ticks": 0,
            "late_frames": 0,
            "counter_jumps": 0,
            "checksum_failures": 0,
            "error_frames": 0,
            "frames_rx": 0,
            "frames_tx": 0,
            "foreign_frames": 0,
        }
        self.daq_status: dict[str, Any] = {}
        self.last_sensor: dict[str, Any] = {}  # the last fresh SENSOR frame, decoded (status bits, counter)
        # A received frame's timestamp is the kernel's receive time on SocketCAN (SO_TIMESTAMP) and the time it went
        # on the bus on python-can's virtual one, both on the wall clock; other interfaces may stamp with their
        # device's clock, so there the instant is taken when recv() returns.
        self._bus_timestamps = self.cfg["interface"] in ("socketcan", "virtual")
        self.sensor_rx_clock = {
            "socketcan": "socket timestamp (the kernel's receive time)",
            "virtual": "bus timestamp (python-can's virtual bus: when the frame was sent)",
        }.get(self.cfg["interface"], "when recv() returned")
        self._wall_minus_perf_ns = 0

    @classmethod
    def validated(cls, options: dict[str, Any], period_s: float) -> dict[str, Any]:
        """The bus arguments from checked options (:func:`validate_options`); raises InputError."""
        return validate_options(options, period_s)

    @property
    def sample_what(self) -> str:
        """The frame that carries a tick's sample, in the words of an error."""
        return f"SENSOR frame (0x{self.codec.sensor.frame_id:03X})"

    @classmethod
    def create(cls, setup: RunSetup) -> CANBackend:
        options = dict(setup.options)
        factory = None
        if options.get("emulator"):
            kw = cls.emulator_kw(setup, parse_faults)
            own_process = options["emulator"] == "process"

            def factory(cfg):
                return EmulatorProcess(cfg, **kw) if own_process else DaqEmulator(cfg, **kw)
        elif options.get("faults"):
            raise InputError("--fault needs --emulator (faults are injected by the DAQ emulator)")
        return cls(options, setup.period_s, setup.n_ticks, setup.run_dir, setup.realtime, factory)

    @staticmethod
    def emulator_kw(setup: RunSetup, parse) -> dict[str, Any]:
        """An in-process emulator's arguments for the run ``setup`` describes: its plant, period, ticks (a few more
        than the run's), seed, start, load and faults (``parse``: the emulator's fault parser)."""
        return {
            "params": setup.plant, "period_s": setup.period_s, "n_ticks": setup.n_ticks + 16, "seed": setup.seed,
            "x0_m": setup.x0_m, "faults": parse(setup.options.get("faults") or []), "realtime": setup.realtime,
            "load_force_n": setup.load_force_n, "load_stiffness_n_m": setup.load_stiffness_n_m,
        }  # fmt: skip

    @staticmethod
    def check_emulated(setup: RunSetup, parse, whose: str = "the DAQ emulator") -> None:
        """What only an emulator can do: load forces (a bench's load is physical) and faults (``parse``: its fault
        parser); raises InputError for them without one."""
        emulated = bool(setup.options.get("emulator"))
        if setup.has_load and not emulated:
            raise InputError(
                "disturbances: load forces (force_step, force_sine, spring) act on a simulated piston only; on a "
                "bench the load is physical: remove them from the profile, or run --emulator"
            )
        if setup.options.get("faults"):
            if not emulated:
                raise InputError(f"--fault needs --emulator (faults are injected by {whose})")
            parse(setup.options["faults"])

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:
        cfg = validate_options(setup.options, setup.period_s)
        if setup.options.get("emulator") == "process" and cfg["interface"] != "rig_ipc":
            raise InputError(
                f"backend.emulator: process runs the DAQ emulator in a process of its own, which needs interface "
                f"rig_ipc (python-can's virtual bus lives in one process), got interface {cfg['interface']}"
            )
        cls.check_emulated(setup, parse_faults)

    @classmethod
    def real_plant(cls, options: dict[str, Any]) -> bool:
        """Every interface but python-can's ``virtual`` may carry a real DAQ (with ``--emulator`` too: a real DAQ
        on the same bus would act on the commands); on the virtual bus every node lives in this process, and on
        rig_ipc in a process of this machine (the rig's own emulator, or ``rig daq-emulator -i rig_ipc``)."""
        return validate_options(options, 1e-3)["interface"] not in ("virtual", "rig_ipc")

    @classmethod
    def external_plant(cls, options: dict[str, Any]) -> bool:
        """The DAQ (real, or ``rig daq-emulator``) outlives the run, unless it is the emulator in this process."""
        return not options.get("emulator")

    @classmethod
    def conformance_options(cls, work_dir: Path) -> dict[str, Any]:
        """python-can's in-process virtual bus with the DAQ emulator on it: the whole path, no hardware."""
        return {"interface": "virtual", "channel": f"rig-check-{next(_check_channels)}", "emulator": True}

    # lifecycle --------------------------------------------------------------------------------------------------
    def _open_bus(self) -> can.BusABC:
        if self.options.get("emulator") == "process":  # join the emulator's process, which listens already
            return protocol.open_bus({**self.cfg, "role": "connect"})
        return protocol.open_bus(self.cfg)

    def _open(self) -> None:
        # A failure part way (the emulator up, the bus refused) must release what was opened: the base class
        # only closes a backend that opened.
        try:
            if self.emulator_factory is not None:
                self.emulator = self.emulator_factory(self.cfg)
                self.emulator.start()
            self.bus = self._open_bus()
            if self.run_dir is not None:
                self.run_dir.mkdir(parents=True, exist_ok=True)
                self._log = open_log_writer(self.run_dir / self.bus_log, self.cfg["channel"])
                self._log_written = True
            self._t0_wall = time.time()
            self._t0_us = int(self._t0_wall * 1e6)
            # the wall clock's offset from perf_counter's, the clock of the loop's deadlines: the closest of a few
            # readings (a preemption between the two reads only ever widens one)
            self._wall_minus_perf_ns = min(time.time_ns() - time.perf_counter_ns() for _ in range(5))
            self._tick = -1  # frames before the first SYNC (the DAQ heartbeat awaited now) belong to tick -1
            self._await_daq()
        except BaseException:
            self._close()
            raise

    def _await_daq(self, timeout_s: float = 2.0) -> None:
        """Wait for the DAQ's heartbeat before the first SYNC: a clear error now instead of a stale trip later."""
        hb = self.codec.daq_hb.frame_id
        msg = self._await_frame(hb, timeout_s)
        if msg is None:
            raise BackendUnavailableError(
                f"{self.where}: no DAQ heartbeat (DAQ_HEARTBEAT 0x{hb:03X}) within "
                f"{timeout_s:g} s: is the DAQ powered and on this channel? (without "
                "hardware: --emulator)"
            )
        self.daq_status = cast(dict[str, Any], self.codec.daq_hb.decode(bytes(msg.data), decode_choices=False))

    def _await_frame(self, frame_id: int, timeout_s: float) -> can.Message | None:
        """The first frame ``frame_id`` within ``timeout_s`` (every frame before it stamped and logged), else None."""
        end = time.perf_counter() + timeout_s
        assert self.bus is not None, "called while open"
        while time.perf_counter() < end:
            try:
                msg = self.bus.recv(timeout=max(0.0, end - time.perf_counter()))
            except can.CanError as e:
                raise BackendIOError(f"{self.where}: receive failed: {e}") from e
            if msg is None:
                break
            if not self.realtime:
                self._stamp(msg)
            self._log_received(msg)
            if msg.arbitration_id == frame_id and not msg.is_error_frame:
                return msg
        return None

    @classmethod
    def warm_up(cls) -> None:
        SimBackend.warm_up()  # the in-process emulator's plant
        protocol.Codec.load()

    def _close(self) -> None:
        try:
            if self.bus is not None:
                self.bus.shutdown()
        finally:
            self.bus = None
            try:
                if self._log is not None:
                    self._log.stop()
                    self._log = None
            finally:
                if self.emulator is not None:
                    self.emulator.stop()  # idempotent; describe() still reports what it did

    # logging ------------------------------------------------------------------------------------------------------
    def _stamp(self, msg: can.Message) -> can.Message:
        """Lockstep runs log simulated time: t0 + tick·T + order·1 µs, every frame of the run, the heartbeat awaited
        before the first SYNC included (tick −1), so the log is in order and spans the run's duration. Real-time
        runs log the wall clock."""
        if self.realtime:
            if not msg.timestamp:
                msg.timestamp = time.time()
        else:
            # in whole microseconds, then to seconds once: the log's 6 decimals show every frame apart, in order
            self._seq += 1
            msg.timestamp = (self._t0_us + self._tick * self._period_us + self._seq) / 1e6
        return msg

    def _log_msg(self, msg: can.Message) -> None:
        if self._log is not None:
            self._log.on_message_received(msg)

    def _log_received(self, msg: can.Message) -> None:
        # "R" in bus.log: python-can's SocketCAN marks a frame from any socket of this host as sent (MSG_DONTROUTE),
        # so on a vcan every frame of an external emulator would read as the rig's own
        msg.is_rx = True
        self._log_msg(msg)

    def _send(self, msg: can.Message, io_slot: int | None = None) -> None:
        """Send ``msg``, count and log it; with ``io_slot``, stamp that slot of :attr:`io_ns` as it leaves (before
        the logging: the DAQ may answer meanwhile)."""
        msg.is_rx = False  # "T" in bus.log
        self._stamp(msg)  # before sending: the answers it provokes come later in the log
        assert self.bus is not None, "called while open"
        try:
            self.bus.send(msg)
        except can.CanError as e:
            raise BackendIOError(f"{self.where}: send of frame 0x{msg.arbitration_id:03X} failed: {e}") from e
        if io_slot is not None and self.io_ns is not None:
            self.io_ns[io_slot] = time.perf_counter_ns()
        self.counts["frames_tx"] += 1
        self._log_msg(msg)

    # per tick ----------------------------------------------------------------------------------------------------
    def _read(self, tick: int) -> np.ndarray:
        self._tick = tick
        self._seq = 0
        self._before_sync(tick)
        self._send(self.codec.sync_msg(tick), IO_SYNC_TX)
        self._after_sync(tick)
        fresh = self._receive_sensor(tick)
        if fresh is None:
            return self._hold_stale(tick)
        self._consecutive_stale = 0
        self._ever_fresh = True
        self.last_sensor = fresh
        if fresh["status_watchdog"] and self._commanded:
            raise SafetyTrip(
                f"DAQ watchdog: SENSOR (0x{self.codec.sensor.frame_id:03X}) on {self.where} reports the valve "
                f"centred after missing commands, at tick {tick}"
            )
        off = self.offsets
        self._meas[0] = fresh["position_mm"] * 1e-3 - off[0]
        self._meas[1] = fresh["pa_kpa"] * 1e3 - off[1]
        self._meas[2] = fresh["pb_kpa"] * 1e3 - off[2]
        return self._meas

    def _receive_until(self, on_frame: Callable[[can.Message], bool]) -> bool:
        """Receive for up to ``timeout_s``, each frame stamped, logged and counted, then handed to ``on_frame``
        until it returns True (this tick's sample is complete); False when none completed it in time. Raises
        BackendIOError for a failed receive."""
        deadline = time.perf_counter() + self.timeout_s
        # past the deadline, what is queued already is still read (up to a bound, in case of a flood): a stall of
        # this process, not of the DAQ, then costs no tick. A replay queues each tick's frames before this is
        # called, so under load it read a tick as stale whenever the process was descheduled longer than the
        # timeout (0.25 s in lockstep) and its verdict depended on the machine's load
        late_reads = 64
        assert self.bus is not None, "called while open"
        while late_reads > 0:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                remaining = 0.0
                late_reads -= 1
            try:
                msg = self.bus.recv(timeout=remaining)
            except can.CanError as e:
                raise BackendIOError(f"{self.where}: receive failed: {e}") from e
            if msg is None:
                return False
            self.counts["frames_rx"] += 1
            if not self.realtime:
                self._stamp(msg)
            self._log_received(msg)
            if on_frame(msg):
                return True
        return False

    def _drain(self, on_frame: Callable[[can.Message], object]) -> None:
        """Read what queued since the last tick without waiting (at most 256 frames: a flood is not a tick), each
        frame stamped, logged and counted, then handed to ``on_frame``. Raises BackendIOError for a failed
        receive."""
        assert self.bus is not None, "called while open"
        for _ in range(256):
            try:
                msg = self.bus.recv(timeout=0.0)
            except can.CanError as e:
                raise BackendIOError(f"{self.where}: receive failed: {e}") from e
            if msg is None:
                return
            self.counts["frames_rx"] += 1
            if not self.realtime:
                self._stamp(msg)
            self._log_received(msg)
            on_frame(msg)

    def _receive_sensor(self, tick: int) -> dict[str, Any] | None:
        """The decoded SENSOR frame that answers this tick's SYNC, or None if none came within ``timeout_s``. Every
        frame received is counted (error frames, late or corrupt SENSOR frames, heartbeats, foreign frames). Raises
        BackendIOError for a failed receive or bus-off."""
        sensor_id = self.codec.sensor.frame_id
        hb_id = self.codec.daq_hb.frame_id
        got: list[dict[str, Any]] = []

        def on_frame(msg: can.Message) -> bool:
            if msg.is_error_frame:
                self._on_error_frame(msg)
            elif msg.arbitration_id == sensor_id:
                fresh = self._decode_sensor(msg, tick)
                if fresh is not None:
                    if self.io_ns is not None:
                        self.io_ns[IO_SENSOR_RX] = self._rx_instant_ns(msg)
                    got.append(fresh)
                    return True
            elif msg.arbitration_id == hb_id:
                try:
                    self.daq_status = cast(
                        dict[str, Any], self.codec.daq_hb.decode(bytes(msg.data), decode_choices=False)
                    )
                except ValueError:
                    self.counts["foreign_frames"] += 1
            else:
                self.counts["foreign_frames"] += 1
            return False

        return got[0] if self._receive_until(on_frame) else None

    def _rx_instant_ns(self, msg: can.Message) -> int:
        """When ``msg`` was received, on perf_counter's clock (ns): its bus timestamp where the interface gives one
        on the wall clock (:attr:`sensor_rx_clock`), else now. A timestamp more than a second from now is not on
        the wall clock after all: now, and the bus's timestamps are not used again."""
        now = time.perf_counter_ns()
        if not (self._bus_timestamps and msg.timestamp):
            return now
        ns = round(msg.timestamp * 1e9) - self._wall_minus_perf_ns
        if abs(ns - now) > 1_000_000_000:
            self._bus_timestamps = False
            self.sensor_rx_clock = "when recv() returned (the bus's timestamps were not on the wall clock)"
            return now
        return ns

    def _on_error_frame(self, msg: can.Message) -> None:
        self.counts["error_frames"] += 1
        if msg.arbitration_id & CAN_ERR_BUSOFF:
            raise BackendIOError(f"{self.where}: bus-off (error frame 0x{msg.arbitration_id:X})")

    def _decode_sensor(self, msg: can.Message, tick: int) -> dict[str, Any] | None:
        """The SENSOR frame's signals if it is valid and answers ``tick`` (its counter is the tick's, mod 16); a
        corrupt, late or out-of-sequence frame is counted."""
        try:
            d = self.codec.decode_sensor(bytes(msg.data))
        except ValueError:
            d = {"checksum_ok": False}
        if not d["checksum_ok"]:
            self.counts["checksum_failures"] += 1
            return None
        c = d["counter"]
        if self._last_sensor_counter is not None and c != (self._last_sensor_counter + 1) & 0xF:
            self.counts["counter_jumps"] += 1
        self._last_sensor_counter = c
        if (tick - c) & 0xF == 0:
            return d
        self.counts["late_frames"] += 1
        return None

    def _hold_stale(self, tick: int) -> np.ndarray:
        """No fresh SENSOR frame this tick: the last good sample, for up to ``stale_limit`` ticks in a row; raises
        SafetyTrip beyond that, or when not even the first SYNC was answered."""
        if not self._ever_fresh:
            raise SafetyTrip(
                f"no {self.sample_what} on {self.where} answered the first SYNC "
                f"(tick {tick}) within {self.timeout_s * 1e3:.1f} ms: no measurement to start from"
            )
        self.counts["stale_ticks"] += 1
        if self.live_counters is not None:
            self.live_counters[LIVE_STALE_TICKS] = self.counts["stale_ticks"]
        self._consecutive_stale += 1
        if self._consecutive_stale >= self.stale_limit:
            raise SafetyTrip(
                f"stale sensor data: no fresh {self.sample_what} on {self.where} "
                f"for {self._consecutive_stale} ticks (limit {self.stale_limit}, {self.stale_rule}) at tick {tick}"
            )
        return self._meas

    def _before_sync(self, tick: int) -> None:
        """Hook for the replay backend, before this tick's SYNC goes out."""

    def _after_sync(self, tick: int) -> None:
        """Hook for the replay backend: release the recorded DAQ frames of this tick (after SYNC, as on the bus)."""

    def _write(self, u_v: float) -> None:
        self._cmd_counter = (self._cmd_counter + 1) & 0xF
        self._send(self.codec.cmd_msg(u_v, self._cmd_counter), IO_CMD_TX)
        self._commanded = True
        if self._tick % 100 == 0:
            self._hb_counter = (self._hb_counter + 1) & 0xF
            self._send(self.codec.rig_hb_msg(2 if self.state == "armed" else 1, self._hb_counter))

    def hold_disabled(self) -> None:
        """Send VALVE_CMD with the valve centred (5.0 V) and *disabled*, allowed while open and not armed: it keeps
        the DAQ's command watchdog satisfied while nothing may move (``rig daq ping``, ``rig daq zero``). The DAQ
        applies its safe centre, whatever the command's value."""
        if self.state == "closed":
            raise BackendStateError(f"{self.name}: hold_disabled() while closed")
        self._cmd_counter = (self._cmd_counter + 1) & 0xF
        self._send(self.codec.cmd_msg(self.safe_command(), self._cmd_counter, enable=False))
        self._commanded = True

    def ping_details(self) -> dict[str, Any] | None:
        """What ``rig daq ping`` shows of the device beyond the rig's protocol's heartbeat and SENSOR status (None
        here: the protocol's own words serve)."""
        return None

    def artifacts(self) -> list[str]:
        return [self.bus_log] if self._log_written else []

    def observed_command_v(self) -> float | None:
        """The command the in-process DAQ emulator applies (None with a real DAQ: the rig cannot see its valve)."""
        if self.emulator is None:
            return None
        return self.emulator.applied_command_v()

    def describe(self) -> dict[str, Any]:
        d = {
            "name": self.name,
            "interface": self.cfg.get("interface"),
            "channel": self.cfg.get("channel"),
            "bitrate": self.cfg.get("bitrate"),
            "bus_load": protocol.bus_load(int(self.cfg["bitrate"]))[0],
            "dbc": protocol.DBC_PATH.name,
            "clock": "rig sends SYNC every tick; the DAQ samples on SYNC",
            "staleness_ticks": self.stale_limit,
            "sensor_rx_clock": self.sensor_rx_clock,
            "sensor_timeout_s": self.timeout_s,
            "bus_log": self.bus_log if self.run_dir else None,
            "bus_log_format": LOG_FORMATS[Path(self.bus_log).suffix.lower()],
            "bus_log_time_base": "wall clock" if self.realtime else "simulated (t0 + tick·period)",
            "counts": dict(self.counts),
            "daq_status": dict(self.daq_status),
        }
        if any(self.offsets):
            d["sensor_offsets"] = dict(zip(OFFSET_KEYS, self.offsets, strict=True))
        if self.emulator is not None:
            d["emulator"] = self.emulator.describe()
        return d
