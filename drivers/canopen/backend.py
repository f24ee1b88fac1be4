"""The ``canopen`` backend: the rig as CANopen master (CiA 301) of a CiA 401 analog I/O module, on the ``canopen``
package, over any python-can interface.

At open: wait for the node's heartbeat (else reset its communication and wait for its boot-up), put it in
PRE-OPERATIONAL, read its device type (0x1000) and identity (0x1018) and check them against the station's, set its
heartbeat (0x1017) and cycle period (0x1006), map the PDOs by SDO (``pdo: configure``: TPDO1 = the input channels'
objects on every SYNC, RPDO1 = the valve's; the others disabled) or read the node's own (``pdo: device``), set the
valve output's error value to the safe command (0x6443/0x6444, where the EDS has them: the module centres the valve
itself if it leaves OPERATIONAL), then NMT start and wait for a heartbeat that says OPERATIONAL.

Per tick the rig owns the clock: what queued since the last tick is read first (heartbeats, EMCY, NMT commands; a
TPDO there is late), then SYNC, then the TPDO(s) carrying this tick's inputs, decoded by the station's calibration.
Staleness, late frames and error frames are counted as on the ``can`` backend; 3 ticks without the inputs trip.
The node's heartbeat is the watchdog: one older than ``heartbeat_timeout_ms``, or one that says anything but
OPERATIONAL, ends the run ERROR, as do an EMCY (its error code and register named), an NMT command for the node
from another master, and an input at its raw limits (a sensor fault). On every end the valve gets its safe command
by RPDO, then the node the NMT command ``on_end`` declares (default pre-operational).
"""

from __future__ import annotations

import struct
import threading
from pathlib import Path
from typing import Any

import can
import canopen
import numpy as np
from canopen.nmt import NmtError
from canopen.sdo.exceptions import SdoError

from rig.core.errors import BackendIOError, BackendUnavailableError, InputError, SafetyTrip
from rig.drivers.base import IO_CMD_TX, IO_SENSOR_RX, IO_SYNC_TX, RunSetup
from rig.drivers.can.backend import CANBackend
from rig.drivers.can.options import validate_options
from rig.drivers.canopen import emulator as co_emulator
from rig.drivers.canopen.cia301 import NMT_COMMANDS, NMT_STATES, emcy_words
from rig.drivers.canopen.emulator import demo_channels
from rig.drivers.canopen.options import CANOPEN_KEYS, ON_END, CANopenConfig, canopen_config
from rig.drivers.canopen.setup import NodeSetup

__all__ = ["CANopenBackend", "demo_channels", "emcy_words"]


class _Network(canopen.Network):
    """What the ``canopen`` package needs of a network, with every frame the rig's: sent through the backend (logged,
    stamped), received through a notifier while the node is set up and through the loop's own reads after."""

    def __init__(self, backend: CANopenBackend) -> None:
        super().__init__(backend.bus)
        self.backend = backend

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        msg = can.Message(arbitration_id=can_id, data=bytes(data or b""), is_extended_id=can_id > 0x7FF,
                          is_remote_frame=remote)  # fmt: skip
        self.backend._send(msg)


class _Logged(can.Listener):
    """The set-up phase's received frames into bus.log (the notifier's thread)."""

    def __init__(self, backend: CANopenBackend) -> None:
        self.backend = backend

    def on_message_received(self, msg: can.Message) -> None:
        self.backend.counts["frames_rx"] += 1
        if not self.backend.realtime:
            self.backend._stamp(msg)
        self.backend._log_received(msg)


class CANopenBackend(NodeSetup, CANBackend):
    """The CANopen master of a CiA 401 DAQ (see the module's docstring)."""

    name = "canopen"
    disk_bytes_per_tick = 200  # bus.log: SYNC, TPDO, RPDO and the heartbeats in candump -L lines

    @classmethod
    def validated(cls, options: dict[str, Any], period_s: float) -> dict[str, Any]:
        co = canopen_config(options)
        return validate_options(options, period_s, CANOPEN_KEYS, co.bus_load)

    def __init__(self, options: dict[str, Any], period_s: float, n_ticks: int, run_dir: Path | None = None,
                 realtime: bool = False, emulator_factory=None) -> None:  # fmt: skip
        super().__init__(options, period_s, n_ticks, run_dir, realtime, emulator_factory)
        self.co: CANopenConfig = canopen_config(self.options)
        self.stale_rule = "3 SYNC periods"
        self.network: Any = None
        self.node: Any = None
        self._notifier: can.Notifier | None = None
        self._log_lock = threading.Lock()
        self.identity: dict[str, Any] = {}
        self.device_type: int | None = None
        self.device_name: str | None = None
        self.mapping: dict[str, Any] = {}
        self._tpdos: dict[int, tuple[struct.Struct, list[tuple[int, int]]]] = {}  # cob -> (struct, [(slot, pos)])
        self._pending: set[int] = set()
        self._raw = np.zeros(len(self.co.input_sources))
        self._rpdo: tuple[int, struct.Struct, list[Any], int] | None = None  # cob, struct, values, valve position
        self._hb_tick = -1
        self._hb_state: int | None = None
        self.watching = False  # the node watches the rig's heartbeat (0x1016)
        self._master_every = max(1, round(self.co.heartbeat_ms / 1e3 / period_s))
        self._started = False
        self._booted = False
        self._emcy: Any = None
        self._foreign_nmt: tuple[int, int] | None = None
        self.emcy_log: list[dict[str, Any]] = []
        self.end_state: str | None = None
        self.counts["heartbeats"] = 0
        self.counts["emcy_frames"] = 0
        self.counts["sdo_frames"] = 0
        self.counts["nmt_frames"] = 0

    @property
    def sample_what(self) -> str:
        ids = ", ".join(f"0x{c:03X}" for c in self._tpdos) or "none mapped yet"
        return f"TPDO ({ids}) of node {self.co.node_id}"

    @classmethod
    def create(cls, setup: RunSetup) -> CANopenBackend:
        options = dict(setup.options)
        factory = None
        if options.get("emulator"):
            kw = {**cls.emulator_kw(setup, co_emulator.parse_faults), "node_id": canopen_config(options).node_id}

            def factory(cfg):
                return co_emulator.CANopenEmulator(cfg, **kw)
        elif options.get("faults"):
            raise InputError("--fault needs --emulator (faults are injected by the CANopen emulator)")
        return cls(options, setup.period_s, setup.n_ticks, setup.run_dir, setup.realtime, factory)

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:
        cls.validated(setup.options, setup.period_s)
        if setup.options.get("emulator") == "process":
            raise InputError("backend.emulator: the CANopen emulator runs in the rig's process (true) or not (false)")
        cls.check_emulated(setup, co_emulator.parse_faults, "the CANopen emulator")

    @classmethod
    def real_plant(cls, options: dict[str, Any]) -> bool:
        return validate_options({k: v for k, v in options.items() if k not in CANOPEN_KEYS}, 1e-3)["interface"] not in (
            "virtual",
            "rig_ipc",
        )

    @classmethod
    def conformance_options(cls, work_dir: Path) -> dict[str, Any]:
        """python-can's in-process virtual bus with the CANopen emulator on it, its channels as the demo declares."""
        from rig.drivers.can.backend import _check_channels

        return {"interface": "virtual", "channel": f"rig-co-check-{next(_check_channels)}", "emulator": True,
                "node_id": co_emulator.DEFAULT_NODE_ID, "channels": demo_channels()}  # fmt: skip

    @classmethod
    def warm_up(cls) -> None:
        super().warm_up()

    # logging (two threads while the node is set up) ----------------------------------------------------------------
    def _stamp(self, msg: can.Message) -> can.Message:
        if self._notifier is None:
            return super()._stamp(msg)
        with self._log_lock:  # the notifier's thread stamps what it receives: one order for both
            return super()._stamp(msg)

    def _log_msg(self, msg: can.Message) -> None:
        if self._log is not None:
            if self._notifier is None:
                self._log.on_message_received(msg)
            else:
                with self._log_lock:
                    self._log.on_message_received(msg)

    # lifecycle --------------------------------------------------------------------------------------------------
    def _await_daq(self, timeout_s: float = 2.0) -> None:
        """The node set up (the CAN backend's open: emulator, bus, bus.log, then this)."""
        self._set_up_node()

    def _stop_notifier(self) -> None:
        if self._notifier is not None:
            self._notifier.stop(2.0)
            self._notifier = None

    def _set_up_node(self) -> None:
        co = self.co
        self.network = _Network(self)
        self.node = canopen.RemoteNode(co.node_id, co.od)
        self.node.sdo.RESPONSE_TIMEOUT = co.sdo_timeout_s
        self.network.add_node(self.node)
        self.node.nmt.add_heartbeat_callback(self._on_heartbeat)
        self.node.emcy.add_callback(self._on_emcy)
        assert self.bus is not None, "CANBackend._open opens the bus before it awaits the node"
        self._notifier = can.Notifier(self.bus, [self.network.listeners[0], _Logged(self)], timeout=0.02)
        where = f"node {co.node_id} on {self.where}"
        try:
            self._await_node(where, NmtError)
            self.node.nmt.state = "PRE-OPERATIONAL"
            self._read_identity(where)
            self._write_optional(0x1017, 0, co.heartbeat_ms)
            self._write_optional(0x1006, 0, round(self.period_s * 1e6))
            if co.pdo == "configure":
                self._configure_pdos()
            else:
                self.node.tpdo.read()
                self.node.rpdo.read()
            self._bind_pdos(where)
            self._set_error_value()
            # the valve's output at its safe value before the node drives it: a module powers up driving what its
            # output object holds (0: 0 V, the valve wide open), from its start until the first command
            out = co.channels.output.source
            self._write_optional(out.index, out.subindex, self._valve_raw(self.safe_command()))
            self._watch_master()
            self._hb_state = None
            self._started = True  # from here an end must take the node out of OPERATIONAL again
            self.node.nmt.state = "OPERATIONAL"
            self._await_operational(where)
        except SdoError as e:
            raise BackendUnavailableError(f"{where}: SDO failed while setting it up: {e}") from e
        finally:
            self._stop_notifier()
        self._hb_tick = -1

    def _close(self) -> None:
        self._stop_notifier()  # an open that failed part way through the node's set-up
        try:
            if self.bus is not None and self._started:
                code = ON_END[self.co.on_end]
                if code is not None:
                    try:
                        nmt = bytes((code, self.co.node_id))
                        self._send(can.Message(arbitration_id=0, data=nmt, is_extended_id=False))
                        self.end_state = self.co.on_end
                    except BackendIOError:
                        self.end_state = "NMT command not sent"
        finally:
            super()._close()

    # node events ------------------------------------------------------------------------------------------------
    def _on_heartbeat(self, state: int) -> None:
        self.counts["heartbeats"] += 1
        if state == 0x00:
            self._booted = True
        self._hb_tick = self._tick
        self._hb_state = state

    def _on_emcy(self, entry: Any) -> None:
        self.counts["emcy_frames"] += 1
        self.emcy_log.append({"tick": self._tick, "code": f"0x{entry.code:04X}", "register": f"0x{entry.register:02X}",
                              "description": emcy_words(entry.code, entry.register)[0]})  # fmt: skip
        if entry.code & 0xFF00 and self._emcy is None:
            self._emcy = entry

    def _on_tick_frame(self, msg: can.Message) -> bool:
        return self._on_frame(msg, before_sync=False)

    def _on_queued_frame(self, msg: can.Message) -> bool:
        return self._on_frame(msg, before_sync=True)

    def _on_frame(self, msg: can.Message, before_sync: bool) -> bool:
        """Dispatch one received frame (counted, stamped and logged already); True when it completed this tick's
        inputs."""
        if msg.is_error_frame:
            self._on_error_frame(msg)
            return False
        cob = msg.arbitration_id
        tpdo = self._tpdos.get(cob)
        if tpdo is not None:
            if before_sync or cob not in self._pending:
                self.counts["late_frames"] += 1
                return False
            codec, slots = tpdo
            try:
                values = codec.unpack(bytes(msg.data))
            except struct.error:
                self.counts["foreign_frames"] += 1
                return False
            for slot, pos in slots:
                self._raw[slot] = values[pos]
            self._pending.discard(cob)
            if not self._pending:
                if self.io_ns is not None:
                    self.io_ns[IO_SENSOR_RX] = self._rx_instant_ns(msg)
                return True
            return False
        if cob == 0 and len(msg.data) == 2 and msg.data[1] in (0, self.co.node_id):
            self.counts["nmt_frames"] += 1
            if self._foreign_nmt is None:
                self._foreign_nmt = (msg.data[0], self._tick)
            return False
        n = self.co.node_id
        if cob in self.network.subscribers and self._well_formed(cob, len(msg.data)):
            if cob == 0x580 + n:
                self.counts["sdo_frames"] += 1
            self.network.notify(cob, bytes(msg.data), msg.timestamp)
            return False
        self.counts["foreign_frames"] += 1
        return False

    def _well_formed(self, cob: int, dlc: int) -> bool:
        """A node frame of the length CiA 301 gives it (an EMCY 8 bytes, a heartbeat 1, an SDO answer 8): another is
        counted as foreign, never handed to the parser that would raise on it."""
        n = self.co.node_id
        need = {0x80 + n: 8, 0x700 + n: 1, 0x580 + n: 8}.get(cob)
        return need is None or dlc == need

    def _check_node(self, tick: int) -> None:
        """The node's events so far: an EMCY, a foreign NMT command, a heartbeat that is not OPERATIONAL or too
        old; raises SafetyTrip naming it."""
        n, where = self.co.node_id, self.where
        if self._emcy is not None:
            e = self._emcy
            what, bits = emcy_words(e.code, e.register)
            raise SafetyTrip(
                f"EMCY from node {n} on {where} at tick {tick}: error code 0x{e.code:04X} ({what}), error register "
                f"0x{e.register:02X} ({bits})"
            )
        if self._foreign_nmt is not None:
            code, at = self._foreign_nmt
            raise SafetyTrip(
                f"NMT command 0x{code:02X} ({NMT_COMMANDS.get(code, 'unknown')}) for node {n} from another master on "
                f"{where} at tick {at}"
            )
        if self._hb_state is not None and self._hb_state != 0x05:
            state = NMT_STATES.get(self._hb_state, f"0x{self._hb_state:02X}")
            raise SafetyTrip(f"node {n} on {where} left OPERATIONAL: its heartbeat says {state} at tick {tick}")
        age_ms = (tick - self._hb_tick) * self.period_s * 1e3
        if age_ms > self.co.heartbeat_timeout_ms:
            raise SafetyTrip(
                f"heartbeat lost: none from node {n} (0x{0x700 + n:03X}) on {where} for {age_ms:.0f} ms (limit "
                f"{self.co.heartbeat_timeout_ms:g} ms, producer time {self.co.heartbeat_ms} ms) at tick {tick}"
            )

    # per tick ----------------------------------------------------------------------------------------------------
    def _read(self, tick: int) -> np.ndarray:
        self._tick = tick
        self._seq = 0
        self._drain(self._on_queued_frame)
        self._pending = set(self._tpdos)
        self._send(self._sync_msg(tick), IO_SYNC_TX)
        fresh = self._receive_until(self._on_tick_frame)
        self._check_node(tick)
        if not fresh:
            return self._hold_stale(tick)
        self._consecutive_stale = 0
        self._ever_fresh = True
        ch = self.co.channels
        bad = ch.calibrate(self._raw, self._meas, self.offsets)
        if bad >= 0:
            raise SafetyTrip(ch.limit_fault(bad, self._raw[bad], f" of node {self.co.node_id}", tick))
        return self._meas

    def _sync_msg(self, tick: int) -> can.Message:
        return can.Message(arbitration_id=0x080, data=b"", is_extended_id=False)

    def _write(self, u_v: float) -> None:
        assert self._rpdo is not None, "an open backend has bound its RPDO (_bind_pdos raises otherwise)"
        cob, codec, values, pos = self._rpdo
        values[pos] = self._valve_raw(u_v)
        self._send(can.Message(arbitration_id=cob, data=codec.pack(*values), is_extended_id=False), IO_CMD_TX)
        self._commanded = True
        if self.watching and self._tick % self._master_every == 0:  # after the command: its timing comes first
            self._master_heartbeat()

    def _valve_raw(self, u_v: float) -> float:
        """The valve's object value for ``u_v``: a REAL32 object takes it unrounded, an integer one rounded."""
        out = self.co.channels.output
        return out.to_value(u_v) if out.source.data_type == 0x08 else out.to_raw(u_v)

    def hold_disabled(self) -> None:
        """The valve's safe command by RPDO, allowed while open and not armed (``rig daq ping``, ``rig daq zero``)."""
        if self._rpdo is not None and self.bus is not None:
            self._write(self.safe_command())

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        for key in ("dbc", "daq_status", "bus_load"):
            d.pop(key, None)
        co = self.co
        d.update(
            {
                "name": self.name,
                "bus_load": co.bus_load(int(self.cfg["bitrate"]))[0],
                "clock": "rig sends SYNC every tick; the node samples on SYNC and sends its TPDO(s)",
                "canopen": {
                    "node_id": co.node_id,
                    "eds": co.eds.name,
                    "device_type": None if self.device_type is None else f"0x{self.device_type:08X}",
                    "device_name": self.device_name,
                    "identity": {k: f"0x{v:08X}" for k, v in self.identity.items()},
                    "pdo": co.pdo,
                    "mapping": self.mapping,
                    "heartbeat_ms": co.heartbeat_ms,
                    "heartbeat_timeout_ms": co.heartbeat_timeout_ms,
                    "last_heartbeat_state": NMT_STATES.get(self._hb_state) if self._hb_state is not None else None,
                    "emcy": self.emcy_log[:20],
                    "on_end": co.on_end,
                    "watches_master": {"node_id": co.master_node_id, "timeout_ms": co.heartbeat_timeout_ms}
                    if self.watching
                    else None,
                    "end_state": self.end_state,
                },
                "channels": co.channels.describe(),
                "daq_identity": self.daq_identity(),
            }
        )
        extra = self.co.channels.extra
        if extra and self._ever_fresh:  # the recorded-only inputs (the supply) at the last fresh sample
            d["last_inputs"] = {c.name: c.to_si(self._raw[3 + i]) for i, c in enumerate(extra)}
        return d

    def ping_details(self) -> dict[str, Any]:
        """The node as ``rig daq ping`` shows it: identity, NMT state, heartbeat, the PDO mapping in use."""
        maps = [f"{kind.upper()}{n} 0x{m['cob_id']:03X} (type {m['trans_type']}): {', '.join(m['objects'])}"
                for kind in ("tpdo", "rpdo") for n, m in self.mapping.get(kind, {}).items()]  # fmt: skip
        return {
            "what": f"CANopen node {self.co.node_id} ({self.device_name or 'no name'}, device type "
            f"0x{self.device_type or 0:08X})",
            "nmt_state": NMT_STATES.get(self._hb_state) if self._hb_state is not None else None,
            "identity": {k: f"0x{v:08X}" for k, v in self.identity.items()},
            "heartbeat_ms": self.co.heartbeat_ms,
            "mapping": self.mapping,
            "lines": [f"heartbeat every {self.co.heartbeat_ms} ms ({self.counts['heartbeats']} heard), "
                      f"EMCYs {len(self.emcy_log)}", *maps],
            "command_frame": f"RPDO 0x{self._rpdo[0]:03X}" if self._rpdo else "RPDO",
        }  # fmt: skip

    def daq_identity(self) -> dict[str, Any]:
        """The DAQ as the record names it: what the node said of itself (0x1018, 0x1008)."""
        return {"protocol": "CANopen CiA 301/401", "node_id": self.co.node_id, "name": self.device_name,
                **{k: f"0x{v:08X}" for k, v in self.identity.items()}}  # fmt: skip
