"""The CANopen master's set-up of its node (:class:`NodeSetup`, a part of
:class:`rig.drivers.canopen.backend.CANopenBackend`): the node awaited or reset, its identity read, its PDOs mapped
and bound, its valve output made safe and told to watch the rig, its start awaited. Every SDO goes through the
``canopen`` package's client of the backend's node."""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from typing import Any

import can

from rig.core.errors import BackendUnavailableError
from rig.drivers.canopen import emulator as co_emulator
from rig.drivers.canopen.cia301 import NMT_STATES
from rig.drivers.canopen.options import Source

#: struct codes of the CiA 301 data types a channel may have
STRUCT_CODES = {0x02: "b", 0x03: "h", 0x04: "i", 0x05: "B", 0x06: "H", 0x07: "I", 0x08: "f"}


class NodeSetup:
    """The set-up steps of the CANopen backend (they use its ``node``, ``co``, ``_send`` and counters)."""

    node: Any
    co: Any
    period_s: float
    # what the steps set, and what the backend keeps of them (CANopenBackend.__init__ gives the starting values)
    identity: dict[str, Any]
    device_type: int | None
    device_name: str | None
    mapping: dict[str, Any]
    watching: bool
    _booted: bool
    _hb_state: int | None  # the node's last heartbeat state (CANopenBackend._on_heartbeat)
    _tpdos: dict[int, tuple[struct.Struct, list[tuple[int, int]]]]  # cob -> (struct, [(slot, pos)])
    _rpdo: tuple[int, struct.Struct, list[Any], int] | None  # cob, struct, values, valve position
    # the backend's own (annotations only: NodeSetup comes first in CANopenBackend's bases and must not shadow them)
    _send: Callable[..., None]
    _valve_raw: Callable[[float], float]
    safe_command: Callable[[], float]

    def _await_node(self, where: str, nmt_error: type[BaseException]) -> None:
        """A heartbeat within 1.5 heartbeat periods, else reset the node's communication and wait for its boot-up."""
        try:
            self.node.nmt.wait_for_heartbeat(min(self.co.boot_timeout_s, 1.5 * self.co.heartbeat_ms / 1e3))
            return
        except nmt_error:
            pass
        nmt = self.node.nmt
        end = time.monotonic() + self.co.boot_timeout_s
        with nmt.state_update:  # held while the reset goes out: a boot-up that answers at once is not missed
            self._booted = False
            nmt.send_command(0x82)
            while not self._booted and time.monotonic() < end:
                nmt.state_update.wait(max(0.0, end - time.monotonic()))
        if not self._booted:
            raise BackendUnavailableError(
                f"{where}: no heartbeat and no boot-up after an NMT reset within {self.co.boot_timeout_s:g} s: is the "
                f"DAQ powered, on this channel, at this node id? (without hardware: --emulator)"
            )

    def _read_identity(self, where: str) -> None:
        sdo = self.node.sdo
        self.device_type = int.from_bytes(sdo.upload(0x1000, 0), "little")
        ident = {}
        for sub, key in enumerate(("vendor_id", "product_code", "revision", "serial"), start=1):
            try:
                ident[key] = int.from_bytes(sdo.upload(0x1018, sub), "little")
            except Exception:  # noqa: BLE001 - sub 2..4 are optional in CiA 301
                if sub == 1:
                    raise
        self.identity = ident
        try:
            self.device_name = sdo.upload(0x1008, 0).decode("ascii", "replace").rstrip("\0")
        except Exception:  # noqa: BLE001 - optional object
            self.device_name = None
        for key, want in self.co.identity.items():
            if ident.get(key) != want:
                got = "absent" if key not in ident else f"0x{ident[key]:08X}"
                raise BackendUnavailableError(
                    f"{where}: identity 0x1018 {key} is {got}, the station expects 0x{want:08X}: another device?"
                )

    def _write_optional(self, index: int, sub: int, value: float) -> None:
        """Write an object the EDS may not have (skipped then); a REAL32 object takes a float."""
        od = self.co.od
        if index not in od:
            return
        var = od[index] if not hasattr(od[index], "subindices") else od[index][sub]
        if var.writable:
            self.node.sdo.download(index, sub, var.encode_raw(value))

    def _configure_pdos(self) -> None:
        co = self.co
        self.node.tpdo.read(from_od=True)
        self.node.rpdo.read(from_od=True)
        for pdo in (*self.node.tpdo.map.values(), *self.node.rpdo.map.values()):
            # neither a synchronous TPDO nor an RPDO uses these: left as the node has them (not every node has them)
            pdo.inhibit_time = pdo.event_timer = pdo.sync_start_value = None
        for num, pdo in self.node.tpdo.map.items():
            pdo.clear()
            if num == 1:
                for s in co.input_sources:
                    pdo.add_variable(s.index, s.subindex)
                pdo.trans_type = 1
                pdo.enabled = True
                pdo.cob_id = 0x180 + co.node_id
            else:
                pdo.enabled = False
            pdo.save()
        for num, pdo in self.node.rpdo.map.items():
            pdo.clear()
            if num == 1:
                out = co.channels.output.source
                pdo.add_variable(out.index, out.subindex)
                pdo.trans_type = co.rpdo_transmission
                pdo.enabled = True
                pdo.cob_id = 0x200 + co.node_id
            else:
                pdo.enabled = False
            pdo.save()

    def _bind_pdos(self, where: str) -> None:
        """The decoders of the TPDOs that carry the inputs and the encoder of the RPDO with the valve, from the
        mapping now on the node; raises BackendUnavailableError when a channel's object is in no enabled PDO."""
        want = {(s.index, s.subindex): slot for slot, s in enumerate(self.co.input_sources)}
        found: set[tuple[int, int]] = set()
        self._tpdos, self.mapping = {}, {"tpdo": {}, "rpdo": {}}
        for num, pdo in self.node.tpdo.map.items():
            if not pdo.enabled or not len(pdo.map):
                continue
            fmt, slots = "<", []
            for pos, var in enumerate(pdo.map):
                if var.length % 8:
                    raise BackendUnavailableError(
                        f"{where}: TPDO{num} maps 0x{var.index:04X}:{var.subindex} of {var.length} bits; the rig "
                        "decodes whole bytes only (map it otherwise, or pdo: configure)"
                    )
                # one value per entry, a type the rig does not read as bytes: the positions stay the entries'
                fmt += STRUCT_CODES.get(var.od.data_type, f"{var.length // 8}s")
                key = (var.index, var.subindex)
                if key in want:
                    slots.append((want[key], pos))
                    found.add(key)
            if slots and pdo.trans_type != 1:
                raise BackendUnavailableError(
                    f"{where}: TPDO{num} carries inputs but is transmission type {pdo.trans_type}; the rig needs 1 "
                    "(sent on every SYNC): set it on the node, or pdo: configure"
                )
            self.mapping["tpdo"][num] = {"cob_id": pdo.cob_id, "trans_type": pdo.trans_type,
                                         "objects": [f"0x{v.index:04X}:{v.subindex}" for v in pdo.map]}  # fmt: skip
            if slots:
                self._tpdos[pdo.cob_id] = (struct.Struct(fmt), slots)
        missing = [str(s) for s in self.co.input_sources if (s.index, s.subindex) not in found]
        if missing:
            raise BackendUnavailableError(f"{where}: no enabled TPDO carries {', '.join(missing)} (pdo: device)")
        out: Source = self.co.channels.output.source
        for num, pdo in self.node.rpdo.map.items():
            if not pdo.enabled or not len(pdo.map):
                continue
            self.mapping["rpdo"][num] = {"cob_id": pdo.cob_id, "trans_type": pdo.trans_type,
                                         "objects": [f"0x{v.index:04X}:{v.subindex}" for v in pdo.map]}  # fmt: skip
            keys = [(v.index, v.subindex) for v in pdo.map]
            if (out.index, out.subindex) in keys and self._rpdo is None:
                odd = [f"0x{v.index:04X}:{v.subindex}" for v in pdo.map if v.od.data_type not in STRUCT_CODES]
                if odd:
                    raise BackendUnavailableError(
                        f"{where}: RPDO{num} with the valve also maps {', '.join(odd)}, of a type the rig cannot "
                        "send (map the valve alone, or pdo: configure)"
                    )
                fmt = "<" + "".join(STRUCT_CODES[v.od.data_type] for v in pdo.map)
                values = [self._current(v) for v in pdo.map]
                self._rpdo = (pdo.cob_id, struct.Struct(fmt), values, keys.index((out.index, out.subindex)))
        if self._rpdo is None:
            raise BackendUnavailableError(f"{where}: no enabled RPDO carries the valve's {out} (pdo: device)")

    def _current(self, var: Any) -> Any:
        """An RPDO entry's present value on the node (the entries beside the valve's keep theirs)."""
        try:
            return var.od.decode_raw(self.node.sdo.upload(var.index, var.subindex))
        except Exception:  # noqa: BLE001 - unreadable output objects are sent as 0
            return 0

    def _watch_master(self) -> None:
        """The node told to watch the rig's heartbeat (0x1016: the rig's node id and ``heartbeat_timeout_ms``;
        0x1029: pre-operational on a communication error, where the EDS has them): once the run's heartbeats begin,
        if the rig dies, is killed or loses the bus, the module leaves OPERATIONAL by itself and its valve output
        takes its error value (the safe command)."""
        co = self.co
        if not co.watch_master or 0x1016 not in co.od:
            self.watching = False
            return
        self._write_optional(0x1016, 1, (co.master_node_id << 16) | min(0xFFFF, round(co.heartbeat_timeout_ms)))
        if 0x1029 in co.od:
            self._write_optional(0x1029, 1, 0)
        # the first heartbeat goes out with the first command (tick 0): the node's watch starts with the run, not
        # with the set-up, however long the run takes to start after it
        self.watching = True

    def _master_heartbeat(self) -> None:
        """The rig's heartbeat (0x700 + master_node_id, OPERATIONAL)."""
        cob = 0x700 + self.co.master_node_id
        self._send(can.Message(arbitration_id=cob, data=b"\x05", is_extended_id=False))

    def _set_error_value(self) -> None:
        """The module's own safe state: its valve output's error value the safe command, error mode on."""
        out = self.co.channels.output
        sub = out.source.subindex
        if out.source.index == co_emulator.AO_INDEX and 0x6444 in self.co.od and 0x6443 in self.co.od:
            self._write_optional(0x6444, sub, self._valve_raw(self.safe_command()))
            self._write_optional(0x6443, sub, 1)

    def _await_operational(self, where: str) -> None:
        end = time.monotonic() + self.co.heartbeat_timeout_ms / 1e3
        update = self.node.nmt.state_update  # notified by canopen on every heartbeat
        with update:
            while self._hb_state != 0x05 and time.monotonic() < end:
                update.wait(max(0.0, end - time.monotonic()))
        if self._hb_state == 0x05:
            return
        state = NMT_STATES.get(self._hb_state, "none") if self._hb_state is not None else "no heartbeat"
        raise BackendUnavailableError(
            f"{where}: not OPERATIONAL within {self.co.heartbeat_timeout_ms:g} ms of the NMT start (heartbeat: {state})"
        )
