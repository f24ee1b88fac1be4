"""``rig daq scan``: the CANopen nodes on a bus — who sends boot-up or heartbeat frames, who answers an SDO read of
the identity — without starting, stopping or configuring any of them (only SDO reads and listening).

On a station with ``emulator: true`` the CANopen emulator joins the bus first, so the scan finds it as it would
find a module on the bench.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from typing import Any

import can

from rig.core.errors import InputError
from rig.drivers import backend_class
from rig.drivers.can.backend import CANBackend
from rig.drivers.can.protocol import open_bus
from rig.tools.station.session import Bench, _setup

NMT_STATE_NAMES = {0x00: "BOOT-UP", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
IDENTITY = ("vendor_id", "product_code", "revision", "serial")


@contextlib.contextmanager
def _emulated(bench: Bench) -> Iterator[dict[str, Any]]:
    """The bus arguments of the bench, with its in-process emulator on the bus while the block runs."""
    cls = backend_class(bench.name)
    backend = cls.create(_setup(bench.options, bench.plant, 10))
    assert isinstance(backend, CANBackend), "scan() takes a CANopen bench, whose backend is a CAN backend"
    emulator = backend.emulator_factory(backend.cfg) if backend.emulator_factory is not None else None
    try:
        if emulator is not None:
            emulator.start()
        yield backend.cfg
    finally:
        if emulator is not None:
            emulator.stop()


def scan(bench: Bench, listen_s: float = 1.0, probe: bool = True, sdo_timeout_s: float = 0.05) -> dict[str, Any]:
    """Listen ``listen_s`` for boot-up and heartbeat frames; with ``probe``, read 0x1000 (the device type) by SDO of
    every node id 1..127; then read each found node's device type, identity and name by SDO. Raises InputError for
    a bench that is not CANopen's."""
    if bench.name != "canopen":
        raise InputError(f"rig daq scan: finds CANopen nodes; the station's backend is {bench.name}")
    if not 0.0 < listen_s <= 60.0:
        raise InputError(f"--listen-s: expected seconds in (0, 60], got {listen_s:g}")
    heard: dict[int, dict[str, Any]] = {}
    with _emulated(bench) as cfg:
        bus = open_bus(cfg)
        try:
            return _scan(bench, bus, heard, listen_s, probe, sdo_timeout_s)
        finally:
            bus.shutdown()


def _probe(bus: can.BusABC) -> None:
    """An SDO read of 0x1000 (the device type, which every node has) to each node id 1..127, paced by the
    interface: a frame the transmit queue has no room for is sent again a moment later (a SocketCAN queue holds
    ~10), never lost in a burst."""
    for node in range(1, 128):
        msg = can.Message(arbitration_id=0x600 + node, data=bytes((0x40, 0x00, 0x10, 0, 0, 0, 0, 0)),
                          is_extended_id=False)  # fmt: skip
        for _ in range(100):
            try:
                bus.send(msg, timeout=0.05)
                break
            except can.CanError:
                threading.Event().wait(0.005)  # the queue drains at the bus's pace


def _scan(bench: Bench, bus: can.BusABC, heard: dict[int, dict[str, Any]], listen_s: float, probe: bool,
          sdo_timeout_s: float) -> dict[str, Any]:  # fmt: skip
    import canopen
    from canopen.objectdictionary import ObjectDictionary

    network = canopen.Network(bus)

    def on_heartbeat(can_id: int, data: bytearray, timestamp: float) -> None:
        node = can_id - 0x700
        if 1 <= node <= 127 and data:
            entry = heard.setdefault(node, {"heartbeats": 0})
            entry["heartbeats"] += 1
            entry["nmt_state"] = NMT_STATE_NAMES.get(data[0] & 0x7F, f"0x{data[0]:02X}")

    for node in range(1, 128):
        network.subscribe(0x700 + node, on_heartbeat)
    notifier = can.Notifier(bus, network.listeners, timeout=0.02)
    try:
        if probe:
            _probe(bus)  # canopen's scanner collects the answers (0x580 + id) through the notifier
        time.sleep(listen_s)  # heartbeats at their period: listening is waiting
        found = sorted(set(heard) | set(network.scanner.nodes))
        nodes = []
        for node_id in found:
            remote = canopen.RemoteNode(node_id, ObjectDictionary())
            remote.sdo.RESPONSE_TIMEOUT = sdo_timeout_s * 10
            network.add_node(remote)
            nodes.append({"node_id": node_id, **heard.get(node_id, {"heartbeats": 0, "nmt_state": None}),
                          **_identity(remote)})  # fmt: skip
    finally:
        notifier.stop(2.0)
    return {"where": bench.plan.where, "station": bench.plan.station_name, "listened_s": listen_s,
        "probed": probe, "nodes": nodes}  # fmt: skip


def _identity(node: Any) -> dict[str, Any]:
    """A node's device type, identity and name by SDO reads (what it does not answer is None)."""

    def read(index: int, sub: int) -> bytes | None:
        try:
            return node.sdo.upload(index, sub)
        except Exception:  # noqa: BLE001 - SdoAbortedError, SdoCommunicationError: the node has no such object
            return None

    out: dict[str, Any] = {}
    raw = read(0x1000, 0)
    out["device_type"] = f"0x{int.from_bytes(raw, 'little'):08X}" if raw else None
    out["profile"] = f"CiA {int.from_bytes(raw[:2], 'little')}" if raw else None
    for sub, key in enumerate(IDENTITY, start=1):
        raw = read(0x1018, sub)
        out[key] = f"0x{int.from_bytes(raw, 'little'):08X}" if raw else None
    raw = read(0x1008, 0)
    out["name"] = raw.decode("ascii", "replace").rstrip("\0") if raw else None
    return out


def format_scan(r: dict[str, Any]) -> str:
    how = "heartbeats and boot-ups for {:g} s".format(r["listened_s"]) + (
        ", SDO probe of 1..127" if r["probed"] else ""
    )
    lines = [f"CANopen nodes on {r['where']} ({r['station']}; {how}): {len(r['nodes'])}"]
    for n in r["nodes"]:
        ident = ", ".join(f"{k.replace('_', ' ')} {n[k]}" for k in IDENTITY if n.get(k))
        lines.append(
            f"  node {n['node_id']:3d}  {n.get('nmt_state') or 'no heartbeat':16s} {n.get('profile') or '?'} "
            f"({n.get('device_type') or 'device type unread'})  {n.get('name') or ''}"
        )
        lines.append(f"            {ident or 'identity unread'}")
    return "\n".join(lines)
