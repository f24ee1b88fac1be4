"""The DAQ protocol, defined by ``drivers/can/daq.dbc`` and coded with cantools: frames, checksums, counters, bus load.

Who owns the clock: the rig. Every tick it sends SYNC (CANopen style, counter = tick mod 256); the DAQ samples its
three sensors on SYNC and answers with SENSOR (counter = SYNC counter mod 16); the rig decodes it, runs the
controller and sends VALVE_CMD. The loop's latency is therefore one SYNC → SENSOR round trip plus the controller,
inside the tick: the command computed from tick k's samples is applied during tick k (as on the sim backend).
"""

from __future__ import annotations

import contextlib
import logging
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, cast

import can
import cantools

from rig.core.errors import BackendUnavailableError

DBC_PATH = Path(__file__).resolve().parent / "daq.dbc"
MAX_BUS_LOAD = 0.60
DEFAULT_BITRATE = 1_000_000

SYNC = "SYNC"
SENSOR = "SENSOR"
VALVE_CMD = "VALVE_CMD"
RIG_HEARTBEAT = "RIG_HEARTBEAT"
DAQ_HEARTBEAT = "DAQ_HEARTBEAT"


@lru_cache(maxsize=1)
def database() -> cantools.database.can.Database:
    """The shipped DBC (loaded once per process)."""
    # a .dbc file loads as a CAN database (cantools types its loader for diagnostics files too)
    return cast(cantools.database.can.Database, cantools.database.load_file(str(DBC_PATH)))


def checksum(can_id: int, data: bytes | bytearray) -> int:
    """0xFF XOR (sum of bytes 0..6 + both ID bytes) mod 256 — the rule stated in the DBC's comments."""
    return 0xFF ^ ((sum(data[:7]) + (can_id & 0xFF) + (can_id >> 8)) & 0xFF)


@dataclass(frozen=True)
class Codec:
    """Encoders and decoders for the frames of the 1 kHz path (cantools underneath)."""

    sync: cantools.database.can.Message
    sensor: cantools.database.can.Message
    cmd: cantools.database.can.Message
    rig_hb: cantools.database.can.Message
    daq_hb: cantools.database.can.Message

    @classmethod
    def load(cls) -> Codec:
        db = database()
        return cls(*(db.get_message_by_name(n) for n in (SYNC, SENSOR, VALVE_CMD, RIG_HEARTBEAT, DAQ_HEARTBEAT)))

    # SYNC --------------------------------------------------------------------------------------------------------
    def sync_msg(self, tick: int) -> can.Message:
        return can.Message(
            arbitration_id=self.sync.frame_id,
            is_extended_id=False,
            data=self.sync.encode({"sync_counter": tick & 0xFF}, strict=False),
        )

    # SENSOR ------------------------------------------------------------------------------------------------------
    def sensor_msg(
        self,
        x_m: float,
        pa_pa: float,
        pb_pa: float,
        counter: int,
        watchdog: bool = False,
        valve_enabled: bool = True,
        sensor_fault: bool = False,
        corrupt: bool = False,
    ) -> can.Message:
        """A SENSOR frame (m and Pa in, mm and kPa on the wire); ``corrupt`` spoils the checksum (fault tests)."""
        values = {
            "position_mm": x_m * 1e3,
            "pa_kpa": pa_pa / 1e3,
            "pb_kpa": pb_pa / 1e3,
            "counter": counter & 0xF,
            "status_watchdog": int(watchdog),
            "status_sensor_fault": int(sensor_fault),
            "status_valve_enabled": int(valve_enabled),
            "status_spare": 0,
            "checksum": 0,
        }
        # strict=False: no range check per frame in the 1 kHz path (values are in range by construction)
        data = bytearray(self.sensor.encode(values, strict=False))
        data[7] = checksum(self.sensor.frame_id, data) ^ (0x5A if corrupt else 0)
        return can.Message(arbitration_id=self.sensor.frame_id, is_extended_id=False, data=data)

    def decode_sensor(self, data: bytes) -> dict:
        """Decoded SENSOR signals plus ``checksum_ok``; raises ValueError on a frame of the wrong length."""
        if len(data) != self.sensor.length:
            raise ValueError(f"SENSOR frame of {len(data)} bytes, expected {self.sensor.length}")
        d = cast(dict[str, Any], self.sensor.decode(data, decode_choices=False))  # not a container: one dict
        d["checksum_ok"] = data[7] == checksum(self.sensor.frame_id, data)
        return d

    # VALVE_CMD ---------------------------------------------------------------------------------------------------
    def cmd_msg(self, u_v: float, counter: int, enable: bool = True) -> can.Message:
        data = bytearray(
            self.cmd.encode(
                {"u_v": min(10.0, max(0.0, u_v)), "enable": int(enable), "counter": counter & 0xF, "checksum": 0},
                strict=False,
            )
        )
        data[7] = checksum(self.cmd.frame_id, data)
        return can.Message(arbitration_id=self.cmd.frame_id, is_extended_id=False, data=data)

    def decode_cmd(self, data: bytes) -> dict:
        if len(data) != self.cmd.length:
            raise ValueError(f"VALVE_CMD frame of {len(data)} bytes, expected {self.cmd.length}")
        d = cast(dict[str, Any], self.cmd.decode(data, decode_choices=False))  # not a container: one dict
        d["checksum_ok"] = data[7] == checksum(self.cmd.frame_id, data)
        return d

    def quantise_u(self, u_v: float) -> float:
        """The command as the DAQ will see it after the round trip through the frame."""
        return self.decode_cmd(bytes(self.cmd_msg(u_v, 0).data))["u_v"]

    # heartbeats --------------------------------------------------------------------------------------------------
    def rig_hb_msg(self, state: int, counter: int) -> can.Message:
        return can.Message(
            arbitration_id=self.rig_hb.frame_id,
            is_extended_id=False,
            data=self.rig_hb.encode({"state": state, "counter": counter & 0xF}, strict=False),
        )

    def daq_hb_msg(self, state: int, counter: int, watchdog_trips: int, rx_errors: int) -> can.Message:
        return can.Message(
            arbitration_id=self.daq_hb.frame_id,
            is_extended_id=False,
            data=self.daq_hb.encode(
                {
                    "state": state,
                    "counter": counter & 0xF,
                    "watchdog_trips": min(255, watchdog_trips),
                    "rx_errors": min(65535, rx_errors),
                },
                strict=False,
            ),
        )


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Worst-case bits of a classic CAN data frame on the wire, bit stuffing and interframe space included."""
    overhead = 67 if extended else 47  # SOF, ID, control, CRC, ACK, EOF and the 3-bit interframe space
    stuffable = (54 if extended else 34) + 8 * dlc  # SOF .. CRC: where stuff bits can appear
    return overhead + 8 * dlc + (stuffable - 1) // 4


def bus_load(bitrate: int) -> tuple[float, dict[str, float]]:
    """Fraction of ``bitrate`` the DBC's cyclic frames take, and bits/s per frame (from GenMsgCycleTime)."""
    per = {}
    for m in database().messages:
        if m.cycle_time:
            per[m.name] = frame_bits(m.length, m.is_extended_frame) * 1000.0 / m.cycle_time
    return sum(per.values()) / bitrate, per


def staleness_ticks(period_s: float, cycles: int = 3) -> int:
    """Ticks without a fresh SENSOR frame that trip the rig: ``cycles`` × its DBC cycle time."""
    cycle_ms = database().get_message_by_name(SENSOR).cycle_time
    assert cycle_ms is not None, "the shipped DBC gives SENSOR a GenMsgCycleTime"
    cycle_s = cycle_ms / 1000.0
    return max(1, round(cycles * cycle_s / period_s))


#: the receive buffer the rig asks for on a SocketCAN socket (bytes): the kernel's default (~212 kB, ~277 frames)
#: drops frames silently while a socket is not read (a heartbeat awaited, a bench utility between samples)
RCVBUF_BYTES = 8 << 20
_SO_RCVBUFFORCE = 33  # Linux: SO_RCVBUF beyond net.core.rmem_max, for a process with CAP_NET_ADMIN


class _Captured(logging.Handler):
    """python-can's log records while a bus opens: they say why it failed, and belong in the rig's one line."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno >= logging.WARNING:
            self.lines.append(" ".join(record.getMessage().split()))


@contextlib.contextmanager
def _python_can_log() -> Iterator[_Captured]:
    """Hold python-can's own log lines (``can`` logger) back from stderr within the block."""
    logger = logging.getLogger("can")
    handler = _Captured()
    old = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield handler
    finally:
        logger.removeHandler(handler)
        logger.propagate = old


def _enlarge_receive_buffer(bus: can.BusABC) -> None:
    """Ask for :data:`RCVBUF_BYTES` on a SocketCAN socket (forced where permitted, else up to rmem_max); never
    raises — a smaller buffer only matters while nothing reads the socket."""
    sock = getattr(bus, "socket", None)
    if sock is None or not hasattr(sock, "setsockopt"):
        return
    for opt in (_SO_RCVBUFFORCE, socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, RCVBUF_BYTES)
            return
        except OSError:
            continue


def open_bus(cfg: dict[str, Any]) -> can.BusABC:
    """A python-can bus from validated CAN options (``interface``, ``channel`` and python-can's keywords).

    Raises BackendUnavailableError naming the interface and channel when it cannot be opened here (no such
    interface, no AF_CAN in the kernel, no such channel, options the interface refuses); what python-can logged
    about it is part of that one line, never a line of its own before it.
    """
    where = f"{cfg['interface']}/{cfg['channel']}"
    kw = {k: v for k, v in cfg.items() if k not in ("interface", "channel")}
    with _python_can_log() as logged:
        try:
            bus = can.Bus(interface=cfg["interface"], channel=cfg["channel"], **kw)
        except can.CanInterfaceNotImplementedError as e:
            raise BackendUnavailableError(f"{where}: interface not available here: {_with(e, logged)}") from e
        except (can.CanError, OSError, ValueError, TypeError) as e:
            raise BackendUnavailableError(f"{where}: cannot open the bus: {_with(e, logged)}") from e
    _enlarge_receive_buffer(bus)
    return bus


def _with(error: BaseException, logged: _Captured) -> str:
    """The exception's text and what python-can logged that it does not already say, in one line."""
    text = " ".join(str(error).split())
    extra = [ln for ln in logged.lines if ln and ln not in text]
    return "; ".join([text, *extra[:2]])
