"""The ``canopen`` backend's own options, checked before anything opens: the node, its EDS/DCF, the PDOs, the
heartbeat, what happens at the end, and the calibrated channels (:mod:`rig.drivers.channels`) whose sources are
objects of that EDS. Every problem is an InputError naming the key and what was expected."""

from __future__ import annotations

import logging
import math
import re
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from rig.core.errors import InputError
from rig.drivers.can import protocol
from rig.drivers.channels import Channels, parse_channels

CANOPEN_KEYS = (
    "node_id",
    "eds",
    "pdo",
    "heartbeat_ms",
    "heartbeat_timeout_ms",
    "boot_timeout_s",
    "sdo_timeout_s",
    "master_node_id",
    "watch_master",
    "channels",
    "identity",
    "on_end",
    "rpdo_transmission",
)
#: the EDS of the rig's CANopen DAQ emulator (a CiA 401 module), shipped beside this module
SHIPPED_EDS = Path(__file__).resolve().parent / "rig_daq401.eds"
PDO_MODES = ("configure", "device")
#: what the node is told at the end of a run, after the valve's safe command (NMT command specifiers)
ON_END = {"pre-operational": 0x80, "stopped": 0x02, "operational": None}
IDENTITY_KEYS = ("vendor_id", "product_code", "revision", "serial")
#: CiA 301 data types the rig reads from and writes to a channel: integers of up to 32 bits and REAL32
_NUMERIC_TYPES = {0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08}
_SOURCE_RE = re.compile(r"^(?:0x)?([0-9a-fA-F]{4})(?::|sub)(?:0x)?([0-9a-fA-F]{1,2})$")


def _shown(v: Any, limit: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= limit else r[: limit - 5] + "…" + r[-4:]


def _whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


@dataclass(frozen=True)
class Source:
    """A channel's object on the node: index, subindex, its CiA 301 data type and bit length."""

    index: int
    subindex: int
    data_type: int
    bits: int
    name: str

    def __str__(self) -> str:
        return f"0x{self.index:04X}:{self.subindex}"

    @property
    def raw_span(self) -> tuple[float, float]:
        """The values its data type holds."""
        return _SPANS.get(self.data_type, (-3.4e38, 3.4e38))


#: the range of each integer data type (REAL32: about ±3.4e38)
_SPANS = {0x02: (-128, 127), 0x03: (-32768, 32767), 0x04: (-(2**31), 2**31 - 1), 0x05: (0, 255), 0x06: (0, 65535),
          0x07: (0, 2**32 - 1)}  # fmt: skip


@dataclass(frozen=True)
class CANopenConfig:
    """The canopen options, validated."""

    node_id: int
    eds: Path
    od: Any  # canopen.ObjectDictionary
    pdo: str
    heartbeat_ms: int
    heartbeat_timeout_ms: float
    boot_timeout_s: float
    sdo_timeout_s: float
    master_node_id: int
    watch_master: bool
    channels: Channels
    identity: dict[str, int]
    on_end: str
    rpdo_transmission: int

    @property
    def input_sources(self) -> list[Source]:
        return [c.source for c in (*self.channels.inputs, *self.channels.extra)]

    def bus_load(self, bitrate: int) -> tuple[float, dict[str, float]]:
        """Fraction of ``bitrate`` the cyclic frames take (SYNC, the inputs' TPDO bytes, the valve's RPDO every
        tick; the heartbeat) and bits/s per frame, worst-case stuffing."""
        tpdo_bytes = sum(s.bits for s in self.input_sources) // 8
        per = {
            "SYNC": protocol.frame_bits(0) * 1000.0,
            "TPDO": protocol.frame_bits(min(8, tpdo_bytes)) * 1000.0 * math.ceil(max(tpdo_bytes, 1) / 8),
            "RPDO": protocol.frame_bits(max(1, self.channels.output.source.bits // 8)) * 1000.0,
            "heartbeat": protocol.frame_bits(1) * 1000.0 / max(self.heartbeat_ms, 1),
        }
        return sum(per.values()) / bitrate, per


@lru_cache(maxsize=16)
def load_eds(path: str, node_id: int, mtime_ns: int) -> Any:
    """The object dictionary of an EDS/DCF file (canopen's parser), cached per file version; raises InputError."""
    import canopen

    logging.getLogger("canopen").setLevel(logging.ERROR)  # its parser warns per odd entry; the rig says it in one line
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # canopen 2.4's parser calls logger.warn
            od = canopen.import_od(path, node_id)
    except Exception as e:  # noqa: BLE001 - configparser, KeyError, ValueError...: the file is not a usable EDS
        why = " ".join(str(e).split())[:160] or type(e).__name__
        raise InputError(f"backend.eds {path}: not a usable EDS/DCF file ({type(e).__name__}: {why})") from None
    if 0x1000 not in od or 0x1018 not in od:
        raise InputError(f"backend.eds {path}: no device type (0x1000) or identity (0x1018): not a CiA 301 EDS")
    return od


def eds_path(value: Any) -> Path:
    """The ``eds`` option as a file: a path, or the name of a shipped EDS (default: the emulator's); raises
    InputError for anything else or a file that does not exist."""
    if value is None:
        return SHIPPED_EDS
    if not isinstance(value, (str, Path)) or not str(value) or "\0" in str(value):
        raise InputError(f"backend.eds: expected an EDS or DCF file name, got {_shown(value)}")
    p = Path(str(value)).expanduser()
    if not p.is_file() and not p.is_absolute() and (SHIPPED_EDS.parent / p).is_file():
        p = SHIPPED_EDS.parent / p
    if not p.is_file():
        raise InputError(f"backend.eds {value}: no such file (an EDS or DCF of the node; shipped: {SHIPPED_EDS.name})")
    return p.resolve()


def _source(od: Any, eds: Path, value: Any, where: str, kind: str) -> Source:
    m = _SOURCE_RE.match(str(value).strip()) if isinstance(value, str) else None
    if m is None:
        raise InputError(f"{where}: expected an object as 0xINDEX:SUB (e.g. 0x6401:1), got {_shown(value)}")
    index, sub = int(m[1], 16), int(m[2], 16)
    try:
        obj = od[index]
        var = obj if not hasattr(obj, "subindices") else obj[sub]
    except (KeyError, IndexError):
        raise InputError(f"{where}: 0x{index:04X}:{sub} is not an object of {eds.name}") from None
    if not hasattr(obj, "subindices") and sub != 0:
        raise InputError(f"{where}: 0x{index:04X} of {eds.name} is a variable: its sub-index is 0, got {sub}")
    if hasattr(obj, "subindices") and sub == 0:
        raise InputError(f"{where}: 0x{index:04X}:0 of {eds.name} is its number of entries, not a channel")
    if getattr(var, "data_type", None) not in _NUMERIC_TYPES:
        raise InputError(f"{where}: 0x{index:04X}:{sub} ({var.name}) is not an integer or REAL32 in {eds.name}")
    if kind == "input" and not var.readable:
        raise InputError(f"{where}: 0x{index:04X}:{sub} ({var.name}) cannot be read (access {var.access_type})")
    if kind == "output" and not var.writable:
        raise InputError(f"{where}: 0x{index:04X}:{sub} ({var.name}) cannot be written (access {var.access_type})")
    return Source(index, sub, int(var.data_type), len(var), str(var.name))


def _int_option(options: dict[str, Any], key: str, default: int, lo: int, hi: int, what: str) -> int:
    v = options.get(key, default)
    if not _whole(v) or not lo <= v <= hi:
        raise InputError(f"backend.{key}: expected {what} ({lo}..{hi}), got {_shown(v)}")
    return int(v)


def canopen_config(options: dict[str, Any]) -> CANopenConfig:
    """The canopen options, validated against the EDS they name; raises InputError naming the key."""
    node_id = options.get("node_id")
    if node_id is None:
        raise InputError("backend.node_id: missing; expected the node's id (1..127)")
    node_id = _int_option(options, "node_id", 0, 1, 127, "a CANopen node id")
    eds = eds_path(options.get("eds"))
    od = load_eds(str(eds), node_id, eds.stat().st_mtime_ns)
    pdo = options.get("pdo", "configure")
    if not isinstance(pdo, str) or pdo not in PDO_MODES:
        raise InputError(
            f"backend.pdo: expected configure (the rig maps TPDO1/RPDO1 by SDO) or device (the node's own mapping), "
            f"got {_shown(pdo)}"
        )
    hb = _int_option(options, "heartbeat_ms", 100, 10, 10_000, "the node's heartbeat period in ms")
    hb_timeout = options.get("heartbeat_timeout_ms", 2.5 * hb)
    if not isinstance(hb_timeout, (int, float)) or isinstance(hb_timeout, bool) or not hb < hb_timeout <= 60_000:
        raise InputError(
            f"backend.heartbeat_timeout_ms: expected ms above heartbeat_ms ({hb}) and at most 60000 (a heartbeat "
            f"older than this ends the run), got {_shown(hb_timeout)}"
        )
    boot = options.get("boot_timeout_s", 2.0)
    if not isinstance(boot, (int, float)) or isinstance(boot, bool) or not 0 < boot <= 60:
        raise InputError(f"backend.boot_timeout_s: expected seconds in (0, 60], got {_shown(boot)}")
    sdo = options.get("sdo_timeout_s", 0.3)
    if not isinstance(sdo, (int, float)) or isinstance(sdo, bool) or not 0.001 <= sdo <= 60:
        raise InputError(f"backend.sdo_timeout_s: expected seconds in [0.001, 60] (an SDO answer's wait), got {sdo!r}")
    master = _int_option(options, "master_node_id", 127, 1, 127, "the node id of the rig's own heartbeat")
    if master == node_id:
        raise InputError(f"backend.master_node_id: {master} is the DAQ's node id; the rig's heartbeat needs another")
    watch = options.get("watch_master", True)
    if not isinstance(watch, bool):
        raise InputError(f"backend.watch_master: expected true or false, got {_shown(watch)}")
    on_end = options.get("on_end", "pre-operational")
    if not isinstance(on_end, str) or on_end not in ON_END:
        raise InputError(f"backend.on_end: expected one of {', '.join(ON_END)}, got {_shown(on_end)}")
    rpdo_tt = options.get("rpdo_transmission", 255)
    if rpdo_tt not in (1, 254, 255) or isinstance(rpdo_tt, bool):
        raise InputError(
            f"backend.rpdo_transmission: expected 255 or 254 (the valve's command applied on reception) or 1 (at the "
            f"next SYNC: one tick later), got {_shown(rpdo_tt)}"
        )
    identity = options.get("identity") or {}
    if (
        not isinstance(identity, dict)
        or set(identity) - set(IDENTITY_KEYS)
        or not all(_whole(v) and 0 <= v <= 0xFFFFFFFF for v in identity.values())
    ):
        raise InputError(
            f"backend.identity: expected a mapping of {', '.join(IDENTITY_KEYS)} to 32-bit numbers (what 0x1018 must "
            f"hold), got {_shown(identity)}"
        )
    if "channels" not in options:
        raise InputError(
            "backend.channels: missing; a CANopen station names each channel's object and calibration "
            "(profiles/stations/canopen_demo.yaml shows the emulator's)"
        )

    def check(value: Any, where: str, kind: str) -> Source:
        return _source(od, eds, value, where, kind)

    channels = parse_channels(options["channels"], "backend.channels", check)
    srcs = [c.source for c in (*channels.inputs, *channels.extra)]
    if len({(s.index, s.subindex) for s in srcs}) < len(srcs):
        raise InputError("backend.channels: two inputs name the same object")
    if options.get("pdo", "configure") == "configure" and sum(s.bits for s in srcs) > 64:
        raise InputError(f"backend.channels: the inputs take {sum(s.bits for s in srcs)} bits; one TPDO holds 64")
    return CANopenConfig(
        node_id=node_id, eds=eds, od=od, pdo=pdo, heartbeat_ms=hb, heartbeat_timeout_ms=float(hb_timeout),
        boot_timeout_s=float(boot), sdo_timeout_s=float(sdo), master_node_id=master, watch_master=watch,
        channels=channels, identity=dict(identity), on_end=on_end, rpdo_transmission=int(rpdo_tt),
    )  # fmt: skip
