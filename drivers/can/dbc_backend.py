"""The ``dbc`` backend: a DAQ that speaks its own DBC (:mod:`rig.drivers.can.mapping`), over any python-can
interface.

Per tick, ``trigger: sync``: what queued since the last tick is read (an input frame there is late), the sync
message goes out (its counter the tick mod its range), and the rig waits for a fresh frame of every input message;
``trigger: free``: the newest frame of each input message since the last tick is taken, and the rig waits for the
ones that have none yet. Each input frame's checksum and counter are checked where the station names them (a bad
checksum, or a sync counter of another tick, is not fresh; an alive counter's jump is counted). ``max_age_ticks``
ticks without a fresh sample trip the run, as does any ``trip_on`` signal at its value once a command went out (a
device's watchdog bit). The command message carries the valve's value through the ``u_v`` channel, its fixed
signals, counter and checksum. ``daq.dbc`` (the rig's own protocol) is one such device: ``backend: can`` is its fast
path, ``profiles/stations/dbc_daq.yaml`` the same device through this backend, with byte-identical signals.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import can
import numpy as np

from rig.core.errors import BackendUnavailableError, InputError, SafetyTrip
from rig.drivers.base import IO_CMD_TX, IO_SENSOR_RX, IO_SYNC_TX, RunSetup
from rig.drivers.can import device_emulator
from rig.drivers.can.backend import CANBackend
from rig.drivers.can.emulator import DaqEmulator, parse_faults
from rig.drivers.can.mapping import DBC_KEYS, DbcMapping, checksum_of, dbc_mapping
from rig.drivers.can.options import validate_options
from rig.drivers.can.protocol import DBC_PATH

DBC_BACKEND_KEYS = (*DBC_KEYS, "trip_on")


def _trip_on(mapping: DbcMapping, spec: Any) -> list[tuple[int, str, float]]:
    """``trip_on: {MESSAGE.signal: value}`` of input messages; raises InputError."""
    if spec is None:
        return []
    if not isinstance(spec, dict):
        raise InputError(f"backend.trip_on: expected a mapping of MESSAGE.signal: value, got {spec!r}")
    out = []
    for key, value in spec.items():
        name, _, sig = str(key).partition(".")
        msgs = {m.name: m for m in mapping.input_messages}
        if name not in msgs or sig not in {s.name for s in msgs[name].signals}:
            raise InputError(f"backend.trip_on.{key}: not a signal of an input message ({', '.join(msgs)})")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise InputError(f"backend.trip_on.{key}: expected the value that trips, got {value!r}")
        out.append((msgs[name].frame_id, sig, float(value)))
    return out


class DbcBackend(CANBackend):
    """A DBC-mapped DAQ (see the module's docstring)."""

    name = "dbc"
    disk_bytes_per_tick = 250

    @classmethod
    def validated(cls, options: dict[str, Any], period_s: float) -> dict[str, Any]:
        mapping = dbc_mapping(options)
        _trip_on(mapping, options.get("trip_on"))
        return validate_options(options, period_s, DBC_BACKEND_KEYS, mapping.bus_load)

    def __init__(self, options: dict[str, Any], period_s: float, n_ticks: int, run_dir: Path | None = None,
                 realtime: bool = False, emulator_factory=None) -> None:  # fmt: skip
        super().__init__(options, period_s, n_ticks, run_dir, realtime, emulator_factory)
        m = self.mapping = dbc_mapping(self.options)
        self.trips = _trip_on(m, self.options.get("trip_on"))
        self.stale_limit = m.max_age_ticks
        self.stale_rule = "the station's max_age_ticks"
        chans = (*m.channels.inputs, *m.channels.extra)
        self._inputs = {msg.frame_id: msg for msg in m.input_messages}
        # per input message: (slot, signal) of the channels it carries
        self._slots = {
            msg.frame_id: [(i, c.source.signal.name) for i, c in enumerate(chans) if c.source.message is msg]
            for msg in m.input_messages
        }
        self._checks = {msg.frame_id: m.inputs[msg.name] for msg in m.input_messages}
        self._raw = np.zeros(len(chans))
        self._pending: set[int] = set()
        self._last_counter: dict[int, int] = {}
        self._cmd = m.command
        self._cmd_values = {s.name: 0.0 for s in m.command.message.signals} | dict(m.command.fixed)
        self._valve_signal = m.channels.output.source.signal.name
        self.last_status: dict[str, Any] = {}
        self.counts["repeated_frames"] = 0

    @property
    def sample_what(self) -> str:
        return " and ".join(f"{m.name} (0x{m.frame_id:03X})" for m in self.mapping.input_messages) + " frame"

    @classmethod
    def create(cls, setup: RunSetup) -> DbcBackend:
        options = dict(setup.options)
        factory = None
        if options.get("emulator"):
            mapping = dbc_mapping(options)
            if mapping.path == DBC_PATH:
                kw = cls.emulator_kw(setup, parse_faults)

                def factory(cfg):
                    return DaqEmulator(cfg, **kw)
            else:
                kw = {**cls.emulator_kw(setup, device_emulator.parse_faults), "trigger": mapping.trigger}

                def factory(cfg):
                    return device_emulator.DemoIoEmulator(cfg, **kw)
        elif options.get("faults"):
            raise InputError("--fault needs --emulator (faults are injected by the emulator)")
        return cls(options, setup.period_s, setup.n_ticks, setup.run_dir, setup.realtime, factory)

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:
        cls.validated(setup.options, setup.period_s)
        opts = setup.options
        if opts.get("emulator") == "process":
            raise InputError("backend.emulator: a DBC device's emulator runs in the rig's process (true) or not at all")
        parse = parse_faults
        if opts.get("emulator"):
            mapping = dbc_mapping(opts)
            if mapping.path not in (DBC_PATH, device_emulator.DEMO_DBC):
                raise InputError(
                    f"backend.emulator: the rig emulates the devices of {DBC_PATH.name} and "
                    f"{device_emulator.DEMO_DBC.name} only, not {mapping.path.name}'s"
                )
            parse = parse_faults if mapping.path == DBC_PATH else device_emulator.parse_faults
        cls.check_emulated(setup, parse, "the emulator")

    @classmethod
    def real_plant(cls, options: dict[str, Any]) -> bool:
        bus_only = {k: v for k, v in options.items() if k not in DBC_BACKEND_KEYS}
        return validate_options(bus_only, 1e-3)["interface"] not in ("virtual", "rig_ipc")

    @classmethod
    def conformance_options(cls, work_dir: Path) -> dict[str, Any]:
        from rig.drivers.can.backend import _check_channels

        return {"interface": "virtual", "channel": f"rig-dbc-check-{next(_check_channels)}", "emulator": True,
                **device_emulator.demo_options()}  # fmt: skip

    # lifecycle --------------------------------------------------------------------------------------------------
    def _await_daq(self, timeout_s: float = 2.0) -> None:
        """The device's heartbeat message before the first tick, where the station names one."""
        hb = self.mapping.heartbeat
        if hb is None:
            return
        msg = self._await_frame(hb.frame_id, timeout_s)
        if msg is None:
            raise BackendUnavailableError(
                f"{self.where}: no {hb.name} (0x{hb.frame_id:03X}) from the device within {timeout_s:g} s: is it "
                "powered and on this channel? (without hardware: --emulator)"
            )
        self._status(msg)

    def _status(self, msg: can.Message) -> None:
        hb = self.mapping.heartbeat
        assert hb is not None, "called for the heartbeat message's frames only"
        try:
            self.last_status = hb.decode(bytes(msg.data), decode_choices=False)
            self.daq_status = dict(self.last_status)
        except ValueError:
            self.counts["foreign_frames"] += 1

    # per tick ----------------------------------------------------------------------------------------------------
    def _on_input(self, msg: can.Message, tick: int) -> bool:
        """An input frame: checked, decoded into its channels' slots; True when it is this tick's."""
        cid = msg.arbitration_id
        check = self._checks[cid]
        data = bytes(msg.data)
        message = self._inputs[cid]
        if len(data) != message.length:
            self.counts["checksum_failures"] += 1
            return False
        if check.checksum is not None and data[check.checksum_byte] != checksum_of(
            check.checksum_rule, cid, data, check.checksum_byte
        ):
            self.counts["checksum_failures"] += 1
            return False
        values = message.decode(data, decode_choices=False)
        if check.counter is not None:
            c = int(values[check.counter])
            last = self._last_counter.get(cid)
            if check.counter_kind == "alive" and c == last:  # the frame taken before, again: not a new sample
                self.counts["repeated_frames"] += 1
                return False
            if check.counter_kind == "alive" and last is not None and c != (last + 1) % check.counter_modulo:
                self.counts["counter_jumps"] += 1
            self._last_counter[cid] = c
            if check.counter_kind == "sync" and c != tick % check.counter_modulo:
                if last is not None and c != (last + 1) % check.counter_modulo:
                    self.counts["counter_jumps"] += 1
                self.counts["late_frames"] += 1
                return False
        for slot, sig in self._slots[cid]:
            self._raw[slot] = values[sig]
        if self._commanded:
            for frame_id, sig, value in self.trips:
                if frame_id == cid and values.get(sig) == value:
                    raise SafetyTrip(
                        f"{message.name}.{sig} = {value:g} (trip_on) from the device on {self.where} at tick {tick}"
                    )
        return True

    def _on_tick_frame(self, msg: can.Message) -> bool:
        return self._on_frame(msg, self._tick, before=False)

    def _on_queued_frame(self, msg: can.Message) -> bool:
        return self._on_frame(msg, self._tick, before=True)

    def _on_frame(self, msg: can.Message, tick: int, before: bool) -> bool:
        """Dispatch one received frame; True when it completed this tick's sample."""
        if msg.is_error_frame:
            self._on_error_frame(msg)
            return False
        cid = msg.arbitration_id
        if cid in self._inputs:
            if before and self.mapping.trigger == "sync":
                self.counts["late_frames"] += 1  # queued before this tick's sync: it answers an earlier one
                return False
            if self._on_input(msg, tick):
                self._pending.discard(cid)
                if not self._pending:
                    if self.io_ns is not None and not before:
                        self.io_ns[IO_SENSOR_RX] = self._rx_instant_ns(msg)
                    return True
            return False
        hb = self.mapping.heartbeat
        if hb is not None and cid == hb.frame_id:
            self._status(msg)
        else:
            self.counts["foreign_frames"] += 1
        return False

    def _read(self, tick: int) -> np.ndarray:
        self._tick = tick
        self._seq = 0
        self._pending = set(self._inputs)
        self._drain(self._on_queued_frame)
        sync = self.mapping.sync
        if sync is not None:
            data = sync.encode({sync.signals[0].name: tick % self.mapping.sync_modulo}) if sync.signals else b""
            self._send(can.Message(arbitration_id=sync.frame_id, data=data, is_extended_id=sync.is_extended_frame),
                       IO_SYNC_TX)  # fmt: skip
        if self._pending and not self._receive_until(self._on_tick_frame):
            return self._hold_stale(tick)
        self._consecutive_stale = 0
        self._ever_fresh = True
        ch = self.mapping.channels
        bad = ch.calibrate(self._raw, self._meas, self.offsets)
        if bad >= 0:
            raise SafetyTrip(ch.limit_fault(bad, self._raw[bad], f" on {self.where}", tick))
        return self._meas

    def _command_msg(self, u_v: float) -> can.Message:
        cmd = self._cmd
        values = self._cmd_values
        values[self._valve_signal] = self.mapping.channels.output.to_value(u_v)
        if cmd.counter is not None:
            self._cmd_counter = (self._cmd_counter + 1) % cmd.counter_modulo
            values[cmd.counter] = self._cmd_counter
        data = bytearray(cmd.message.encode(values, strict=False))
        if cmd.checksum is not None:
            data[cmd.checksum_byte] = checksum_of(cmd.checksum_rule, cmd.message.frame_id, data, cmd.checksum_byte)
        return can.Message(arbitration_id=cmd.message.frame_id, data=data, is_extended_id=cmd.message.is_extended_frame)

    def _write(self, u_v: float) -> None:
        self._send(self._command_msg(u_v), IO_CMD_TX)
        self._commanded = True

    def hold_disabled(self) -> None:
        """The valve's safe command, allowed while open and not armed (``rig daq ping``, ``rig daq zero``)."""
        if self.bus is not None:
            self._send(self._command_msg(self.safe_command()))
            self._commanded = True

    def ping_details(self) -> dict[str, Any]:
        """The device as ``rig daq ping`` shows it: its DBC, trigger and last status frame."""
        m = self.mapping
        return {
            "what": f"DBC-mapped device ({m.path.name}, trigger {m.trigger})",
            "nmt_state": None,
            "identity": {},
            "lines": [f"status {m.heartbeat.name}: {self.last_status}" if m.heartbeat is not None else "no status "
                      "message declared", f"inputs {', '.join(m.inputs)}; command {m.command.message.name}"],
            "command_frame": m.command.message.name,
        }  # fmt: skip

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.pop("daq_status", None)
        d.update(
            {
                "name": self.name,
                "bus_load": self.mapping.bus_load(int(self.cfg["bitrate"]))[0],
                "dbc": self.mapping.path.name,
                "clock": "rig sends the sync message every tick; the device samples on it"
                if self.mapping.sync is not None
                else "the device sends on its own clock; the newest frame per tick is taken",
                "mapping": self.mapping.describe(),
                "channels": self.mapping.channels.describe(),
                "daq_identity": {
                    "protocol": f"DBC-mapped ({self.mapping.path.name})",
                    "name": None,
                    "status": dict(self.last_status) or None,
                },  # fmt: skip
            }
        )
        return d
