"""A DBC mapping: a device that speaks its own DBC, its channels named as ``MESSAGE.signal`` with a calibration from
the signal's value (the DBC's physical value: counts, volts, whatever the device sends) to SI.

The options of the ``dbc`` backend (a station's ``backend:`` section)::

    dbc: demo_io.dbc                 # the device's DBC: beside the station, in the working directory, or shipped
    trigger: sync                    # sync: the rig sends sync_message every tick and the device answers it;
                                     # free: the device sends on its own, the newest frame per tick is taken
    sync_message: IO_TRIGGER         # (trigger sync) its first signal, if it has one, carries tick mod its range
    heartbeat_message: IO_STATUS     # optional: awaited before the first tick (is the device there?)
    max_age_ticks: 3                 # ticks without a fresh sample that trip the run (staleness)
    inputs:                          # optional, per input message: a counter and a checksum to check
      IO_ANALOG_IN: {counter: alive, counter_kind: alive, checksum: crc, checksum_rule: xor8}
    command:                         # the valve's message: constant signals, a counter and a checksum to fill in
      message: IO_ANALOG_OUT
      fixed: {enable: 1}
      counter: alive
      checksum: crc
      checksum_rule: xor8
    channels:                        # rig.drivers.channels: x_m, pa_pa, pb_pa (ps_pa), u_v
      x_m: {source: IO_ANALOG_IN.pot_counts, calibration: {gain: 3.0518e-06, offset: -0.1}}
      u_v: {source: IO_ANALOG_OUT.valve_volts, range: ±10V, raw: [-10, 10]}

Checksum rules (over the frame's bytes other than the checksum's own byte, which must be one whole byte): ``xor8``
(XOR of the bytes), ``sum8`` (their sum mod 256), ``rig`` (``daq.dbc``'s: 0xFF XOR (sum + both ID bytes) mod 256).
Counter kinds: ``alive`` (one more per frame: a jump is counted) and ``sync`` (the sync counter mod the counter's
range: a frame that answers another tick is late, as ``daq.dbc``'s SENSOR counter). Every problem is an InputError
naming the key, the message or the signal and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import cantools

from rig.core.errors import InputError
from rig.drivers.channels import Channels, parse_channels

DBC_KEYS = ("dbc", "trigger", "sync_message", "heartbeat_message", "max_age_ticks", "inputs", "command", "channels")
SHIPPED_DIR = Path(__file__).resolve().parent
TRIGGERS = ("sync", "free")
CHECKSUM_RULES = ("xor8", "sum8", "rig")
COUNTER_KINDS = ("alive", "sync")
_INPUT_KEYS = ("counter", "counter_kind", "checksum", "checksum_rule")
_COMMAND_KEYS = ("message", "fixed", "counter", "checksum", "checksum_rule")


def _shown(v: Any, limit: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= limit else r[: limit - 5] + "…" + r[-4:]


def checksum_of(rule: str, can_id: int, data: bytes | bytearray, byte: int) -> int:
    """The checksum by ``rule`` over ``data`` without its byte ``byte`` (where the checksum sits)."""
    others = [b for i, b in enumerate(data) if i != byte]
    if rule == "xor8":
        out = 0
        for b in others:
            out ^= b
        return out
    if rule == "sum8":
        return sum(others) & 0xFF
    return 0xFF ^ ((sum(others) + (can_id & 0xFF) + (can_id >> 8 & 0xFF)) & 0xFF)


@dataclass(frozen=True)
class SignalSource:
    """A channel's signal: its message and the signal within it."""

    message: Any  # cantools Message
    signal: Any  # cantools Signal

    def __str__(self) -> str:
        return f"{self.message.name}.{self.signal.name}"

    @property
    def raw_span(self) -> tuple[float, float]:
        """The physical values the signal holds: its DBC minimum and maximum, else what its bits hold scaled."""
        sig = self.signal
        if sig.minimum is not None and sig.maximum is not None:
            return float(sig.minimum), float(sig.maximum)
        lo, hi = (-(2 ** (sig.length - 1)), 2 ** (sig.length - 1) - 1) if sig.is_signed else (0, 2**sig.length - 1)
        ends = sorted((lo * sig.scale + sig.offset, hi * sig.scale + sig.offset))
        return ends[0], ends[1]


@dataclass(frozen=True)
class Checked:
    """An input message's counter and checksum, as the device fills them in."""

    counter: str | None = None
    counter_kind: str = "alive"
    counter_modulo: int = 16
    checksum: str | None = None
    checksum_rule: str = "xor8"
    checksum_byte: int = -1


@dataclass(frozen=True)
class CommandSpec:
    message: Any
    fixed: dict[str, float] = field(default_factory=dict)
    counter: str | None = None
    counter_modulo: int = 16
    checksum: str | None = None
    checksum_rule: str = "xor8"
    checksum_byte: int = -1


@dataclass(frozen=True)
class DbcMapping:
    """The ``dbc`` backend's options, validated against the DBC they name."""

    path: Path
    db: Any
    trigger: str
    sync: Any | None  # cantools Message (trigger sync)
    sync_modulo: int
    heartbeat: Any | None
    max_age_ticks: int
    inputs: dict[str, Checked]  # input message name -> what to check
    command: CommandSpec
    channels: Channels

    @property
    def input_messages(self) -> list[Any]:
        return [self.db.get_message_by_name(n) for n in self.inputs]

    def bus_load(self, bitrate: int) -> tuple[float, dict[str, float]]:
        """Fraction of ``bitrate`` the per-tick frames take (sync, inputs, command) and the heartbeat (its DBC cycle
        time, else 100 ms); worst-case stuffing."""
        from rig.drivers.can.protocol import frame_bits

        per = {m.name: frame_bits(m.length, m.is_extended_frame) * 1000.0 for m in self.input_messages}
        per[self.command.message.name] = frame_bits(self.command.message.length) * 1000.0
        if self.sync is not None:
            per[self.sync.name] = frame_bits(self.sync.length) * 1000.0
        if self.heartbeat is not None:
            per[self.heartbeat.name] = frame_bits(self.heartbeat.length) * 1000.0 / (self.heartbeat.cycle_time or 100)
        return sum(per.values()) / bitrate, per

    def describe(self) -> dict[str, Any]:
        return {
            "dbc": self.path.name,
            "trigger": self.trigger,
            "sync_message": self.sync.name if self.sync is not None else None,
            "heartbeat_message": self.heartbeat.name if self.heartbeat is not None else None,
            "max_age_ticks": self.max_age_ticks,
            "inputs": {n: {k: v for k, v in c.__dict__.items() if v is not None} for n, c in self.inputs.items()},
            "command": self.command.message.name,
        }


def dbc_path(value: Any) -> Path:
    """The ``dbc`` option as a file (a path, or a DBC the rig ships); raises InputError."""
    if not isinstance(value, (str, Path)) or not str(value) or "\0" in str(value):
        raise InputError(f"backend.dbc: expected the device's DBC file, got {_shown(value)}")
    p = Path(str(value)).expanduser()
    if not p.is_file() and not p.is_absolute() and (SHIPPED_DIR / p).is_file():
        p = SHIPPED_DIR / p
    if not p.is_file():
        shipped = ", ".join(sorted(f.name for f in SHIPPED_DIR.glob("*.dbc")))
        raise InputError(f"backend.dbc {value}: no such file (the device's DBC; shipped: {shipped})")
    return p.resolve()


@lru_cache(maxsize=16)
def load_dbc(path: str, mtime_ns: int) -> Any:
    """A DBC file through cantools (strict: overlapping signals refused), cached per file version; raises
    InputError naming the file."""
    try:
        return cantools.database.load_file(path, database_format="dbc")
    except Exception as e:  # noqa: BLE001 - cantools raises ParseError, UnicodeDecodeError, ...: not a usable DBC
        why = " ".join(str(e).split())[:160] or type(e).__name__
        raise InputError(f"backend.dbc {path}: not a usable DBC file ({type(e).__name__}: {why})") from None


def _message(db: Any, path: Path, name: Any, where: str) -> Any:
    if not isinstance(name, str):
        raise InputError(f"{where}: expected a message name of {path.name}, got {_shown(name)}")
    try:
        return db.get_message_by_name(name)
    except KeyError:
        names = ", ".join(m.name for m in db.messages)
        raise InputError(f"{where}: no message {name} in {path.name} (its messages: {names})") from None


def _signal(msg: Any, path: Path, name: Any, where: str) -> Any:
    if not isinstance(name, str):
        raise InputError(f"{where}: expected a signal name of {msg.name}, got {_shown(name)}")
    try:
        sig = msg.get_signal_by_name(name)
    except KeyError:
        names = ", ".join(s.name for s in msg.signals)
        raise InputError(f"{where}: no signal {name} in {msg.name} of {path.name} (its signals: {names})") from None
    if sig.multiplexer_ids or sig.is_multiplexer:
        raise InputError(f"{where}: {msg.name}.{name} of {path.name} is multiplexed: the rig maps plain signals only")
    return sig


def _byte_signal(msg: Any, sig: Any, where: str) -> int:
    """The byte a checksum signal fills: one whole byte, little-endian bit numbering."""
    if sig.length != 8 or sig.start % 8 or sig.byte_order != "little_endian":
        raise InputError(f"{where}: {msg.name}.{sig.name} must be one whole byte (8 bits at a multiple of 8)")
    return sig.start // 8


def _counter_modulo(msg: Any, sig: Any, where: str) -> int:
    if sig.is_float or sig.scale != 1 or sig.offset != 0 or sig.is_signed or sig.length > 16:
        raise InputError(f"{where}: {msg.name}.{sig.name} is not an unsigned integer counter (scale 1, offset 0)")
    return 1 << sig.length


def _checked(msg: Any, spec: Any, path: Path, where: str) -> Checked:
    if spec is None:
        return Checked()
    if not isinstance(spec, dict) or set(map(str, spec)) - set(_INPUT_KEYS):
        raise InputError(f"{where}: expected a mapping of {', '.join(_INPUT_KEYS)}, got {_shown(spec)}")
    kind = spec.get("counter_kind", "alive")
    if kind not in COUNTER_KINDS:
        raise InputError(f"{where}.counter_kind: expected one of {', '.join(COUNTER_KINDS)}, got {_shown(kind)}")
    rule = spec.get("checksum_rule", "xor8")
    if rule not in CHECKSUM_RULES:
        raise InputError(f"{where}.checksum_rule: expected one of {', '.join(CHECKSUM_RULES)}, got {_shown(rule)}")
    counter = modulo = None
    if spec.get("counter") is not None:
        sig = _signal(msg, path, spec["counter"], f"{where}.counter")
        counter, modulo = sig.name, _counter_modulo(msg, sig, f"{where}.counter")
    checksum, byte = None, -1
    if spec.get("checksum") is not None:
        sig = _signal(msg, path, spec["checksum"], f"{where}.checksum")
        checksum, byte = sig.name, _byte_signal(msg, sig, f"{where}.checksum")
    return Checked(counter, kind, modulo or 16, checksum, rule, byte)


def _command(db: Any, path: Path, spec: Any, channels: Channels) -> CommandSpec:
    where = "backend.command"
    if spec is None:
        spec = {"message": channels.output.source.message.name}
    if not isinstance(spec, dict) or set(map(str, spec)) - set(_COMMAND_KEYS):
        raise InputError(f"{where}: expected a mapping of {', '.join(_COMMAND_KEYS)}, got {_shown(spec)}")
    msg = _message(db, path, spec.get("message"), f"{where}.message")
    if msg is not channels.output.source.message:
        raise InputError(f"{where}.message: {msg.name}, but channels.u_v is a signal of {channels.output.source}")
    fixed = spec.get("fixed") or {}
    if not isinstance(fixed, dict):
        raise InputError(f"{where}.fixed: expected a mapping of signal: value, got {_shown(fixed)}")
    for name, value in fixed.items():
        _signal(msg, path, name, f"{where}.fixed")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise InputError(f"{where}.fixed.{name}: expected a number, got {_shown(value)}")
    c = _checked(msg, {k: spec[k] for k in ("counter", "checksum", "checksum_rule") if k in spec}, path, where)
    named = [channels.output.source.signal.name, *fixed, *(n for n in (c.counter, c.checksum) if n)]
    if len(set(named)) < len(named):
        raise InputError(
            f"{where}: the valve's signal, the fixed signals, the counter and the checksum must be different signals "
            f"of {msg.name}, got {', '.join(named)}"
        )
    return CommandSpec(msg, {str(k): float(v) for k, v in fixed.items()}, c.counter, c.counter_modulo, c.checksum,
                       c.checksum_rule, c.checksum_byte)  # fmt: skip


def _trigger(db: Any, path: Path, options: dict[str, Any]) -> tuple[str, Any, int]:
    """The trigger, its sync message and the range of its counter."""
    trigger = options.get("trigger", "sync")
    if trigger not in TRIGGERS:
        raise InputError(
            f"backend.trigger: expected sync (the rig's message triggers each sample) or free (the device sends on "
            f"its own), got {_shown(trigger)}"
        )
    if trigger == "free":
        if options.get("sync_message") is not None:
            raise InputError("backend.sync_message: only with trigger sync (a free-running device needs none)")
        return trigger, None, 256
    if options.get("sync_message") is None:
        raise InputError("backend.sync_message: missing; trigger sync needs the message the rig sends every tick")
    sync = _message(db, path, options["sync_message"], "backend.sync_message")
    if len(sync.signals) > 1:
        raise InputError(
            f"backend.sync_message: {sync.name} has {len(sync.signals)} signals; the rig's sync message is empty or "
            "one counter"
        )
    modulo = _counter_modulo(sync, sync.signals[0], "backend.sync_message") if sync.signals else 256
    return trigger, sync, modulo


def dbc_mapping(options: dict[str, Any]) -> DbcMapping:
    """The ``dbc`` backend's options, validated against the DBC; raises InputError naming the key."""
    if "dbc" not in options:
        raise InputError("backend.dbc: missing; expected the device's DBC file")
    path = dbc_path(options["dbc"])
    db = load_dbc(str(path), path.stat().st_mtime_ns)
    trigger, sync, sync_modulo = _trigger(db, path, options)
    heartbeat = None
    if options.get("heartbeat_message") is not None:
        heartbeat = _message(db, path, options["heartbeat_message"], "backend.heartbeat_message")
    age = options.get("max_age_ticks", 3)
    if not isinstance(age, int) or isinstance(age, bool) or not 1 <= age <= 1000:
        raise InputError(f"backend.max_age_ticks: expected ticks (1..1000), got {_shown(age)}")
    if "channels" not in options:
        raise InputError("backend.channels: missing; a DBC-mapped station names each channel's MESSAGE.signal")

    def check(value: Any, where: str, kind: str) -> SignalSource:
        if not isinstance(value, str) or value.count(".") != 1:
            raise InputError(f"{where}: expected MESSAGE.signal of {path.name}, got {_shown(value)}")
        m_name, s_name = value.split(".")
        msg = _message(db, path, m_name, where)
        return SignalSource(msg, _signal(msg, path, s_name, where))

    channels = parse_channels(options["channels"], "backend.channels", check)
    names = list(dict.fromkeys(c.source.message.name for c in (*channels.inputs, *channels.extra)))
    given = options.get("inputs") or {}
    if not isinstance(given, dict):
        raise InputError(f"backend.inputs: expected a mapping of input message: checks, got {_shown(given)}")
    for name in given:
        if name not in names:
            raise InputError(f"backend.inputs.{name}: no channel is a signal of it (inputs: {', '.join(names)})")
    inputs = {n: _checked(db.get_message_by_name(n), given.get(n), path, f"backend.inputs.{n}") for n in names}
    if any(c.counter_kind == "sync" and c.counter for c in inputs.values()) and trigger != "sync":
        raise InputError("backend.inputs: counter_kind sync needs trigger sync")
    command = _command(db, path, options.get("command"), channels)
    return DbcMapping(path, db, trigger, sync, sync_modulo, heartbeat, age, inputs, command, channels)
