"""The CAN backend's options, checked before anything opens: python-can's keys (through its own config lookup:
files, environment, contexts) and the rig's own (emulator, faults, sensor timeout, bus log, sensor offsets). Every
problem is an InputError naming the key and what was expected."""

from __future__ import annotations

import configparser
import math
from pathlib import Path
from typing import Any

import can

from rig.core.errors import InputError
from rig.drivers.can import protocol

BUS_LOG = "bus.log"
#: bus.log formats by extension, as ``python -m can.logger -f`` chooses them (all read back by ``can.LogReader``)
LOG_FORMATS = {
    ".log": "candump -L (can-utils)",
    ".asc": "Vector ASC",
    ".blf": "Vector BLF",
    ".mf4": "ASAM MDF 4 (python-can's MF4Writer, needs asammdf: pip install 'rig[mdf]')",
}
BUS_LOG_NAMES = tuple(f"bus{ext}" for ext in LOG_FORMATS)
# python-can keys a profile's or station file's backend section may carry besides ours
BUS_KEYS = ("interface", "channel", "bitrate", "context", "fd", "data_bitrate", "receive_own_messages")
OPTION_KEYS = BUS_KEYS + ("emulator", "faults", "sensor_timeout_s", "config", "bus_log", "sensor_offsets")
MAX_SENSOR_TIMEOUT_S = 10.0
#: the sensor offsets a station's zero gives (``rig daq zero``): subtracted from the decoded readings (m, Pa, Pa)
OFFSET_KEYS = ("position_m", "pa_pa", "pb_pa")
#: bounds of each offset: beyond them the sensor needs a calibration, not an offset
OFFSET_LIMITS = {"position_m": 0.05, "pa_pa": 1e5, "pb_pa": 1e5}
#: Linux's limit on an interface name (IFNAMSIZ, 16 bytes with the terminating NUL)
IFNAME_MAX = 15
_WHOLE_BPS = "expected a whole number of bit/s > 0"
_NO_INTERFACE = (
    "can backend: no interface; give -i/--interface (e.g. socketcan, virtual), a station file or a python-can config"
)


def _shown(v: Any, limit: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= limit else r[: limit - 5] + "…" + r[-4:]


def _config_sections(path: Any) -> tuple[list[str], set[str]]:
    """The python-can config files that exist (the given one, else python-can's default places) and their
    sections; raises InputError for a file that is missing or does not parse."""
    parser = configparser.ConfigParser()
    if path is not None:
        p = Path(str(path)).expanduser()
        if not p.is_file():
            raise InputError(f"--can-config {path}: no such file (a python-can config file, e.g. ~/.canrc)")
        files = [str(p)]
    else:
        files = [str(Path(f).expanduser()) for f in can.util.CONFIG_FILES if Path(f).expanduser().is_file()]
    try:
        parser.read(files)
    except (configparser.Error, UnicodeDecodeError, OSError) as e:
        where = files[0] if len(files) == 1 else ", ".join(files)
        why = " ".join(str(e).split())[:160]
        raise InputError(f"--can-config {where}: not a python-can config file ({why})") from None
    return files, set(parser.sections())


def bus_kwargs(options: dict[str, Any]) -> dict[str, Any]:
    """Arguments for ``can.Bus`` from the options, through python-can's own config lookup (files, env, context);
    raises InputError for a config file that is missing or does not parse, or a context it does not hold."""
    given = {k: v for k, v in options.items() if k in BUS_KEYS and v is not None}
    given.pop("receive_own_messages", None)
    path = options.get("config")
    if path is not None and not isinstance(path, (str, Path)):
        raise InputError(f"--can-config (backend.config): expected a file name, got {_shown(path)}")
    files, sections = _config_sections(path)
    context = given.get("context")
    if context is not None:
        if not isinstance(context, str) or not context:
            raise InputError(f"--can-context (backend.context): expected a section name, got {_shown(context)}")
        if not files:
            raise InputError(
                f"--can-context {context}: no python-can config file to find it in (give --can-config FILE; "
                f"python-can looks in {', '.join(can.util.CONFIG_FILES)})"
            )
        if context not in sections:
            held = f"its sections: {', '.join(sorted(sections))}" if sections else "it has no sections"
            raise InputError(f"--can-context {context}: no [{context}] section in {', '.join(files)}; {held}")
    try:
        cfg = can.util.load_config(path=path, config=given, context=context)
    except can.CanInterfaceNotImplementedError as e:
        if not given.get("interface"):
            raise InputError(_NO_INTERFACE) from None
        raise InputError(f"-i/--interface {_shown(given['interface'])}: {e}") from None
    except (ValueError, TypeError, OSError) as e:
        raise InputError(f"CAN configuration: {e}") from None
    cfg.pop("context", None)
    return cfg


def bus_log_name(options: dict[str, Any]) -> str:
    """The bus log's file name in the run directory (``bus_log`` option, default ``bus.log``): ``bus.`` and the
    extension that chooses the format (:data:`LOG_FORMATS`) — fixed names, so that replay, ``rig recover`` and
    ``--overwrite`` know a run's log. Raises InputError for any other name."""
    name = options.get("bus_log", BUS_LOG)
    if not isinstance(name, str) or name not in BUS_LOG_NAMES:
        formats = ", ".join(f"bus{k} ({v})" for k, v in LOG_FORMATS.items())
        raise InputError(f"--bus-log (backend.bus_log): expected one of {formats}, got {_shown(name)}")
    if name.endswith(".mf4"):
        try:
            import asammdf  # noqa: F401 - python-can's MF4Writer is built on it
        except ImportError:
            raise InputError("--bus-log bus.mf4 needs asammdf: pip install 'rig[mdf]'") from None
    return name


def open_log_writer(path: Path, channel: Any) -> can.Listener:
    """python-can's writer for ``path``'s format (by extension, as ``can.Logger`` chooses)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".mf4":
        return can.MF4Writer(path)
    if suffix == ".asc":
        return can.ASCWriter(path, channel=1)
    if suffix == ".blf":
        return can.BLFWriter(path, channel=1)
    return can.CanutilsLogWriter(path, channel=str(channel))


def validate_options(
    options: dict[str, Any], period_s: float, extra_keys: tuple[str, ...] = (), bus_load=None
) -> dict[str, Any]:
    """Check the CAN options before anything opens; returns the arguments for ``can.Bus`` (python-can's config
    lookup applied, the bitrate filled in). ``extra_keys``: a protocol's own keys on top (checked by it);
    ``bus_load(bitrate) -> (fraction, bits/s per frame)``: its cyclic traffic (default the DAQ protocol's). Raises
    InputError with the key named and what was expected."""
    _check_keys(options, extra_keys)
    _check_name_types(options)
    _check_rig_options(options)
    bus_log_name(options)
    cfg = bus_kwargs(options)
    _check_bus(cfg, bus_load or protocol.bus_load)
    if period_s != 0.001:
        raise InputError(f"the DAQ protocol's cycle times are 1 ms; period_s {period_s} is not supported")
    return cfg


def _check_keys(options: dict[str, Any], extra_keys: tuple[str, ...] = ()) -> None:
    bad_keys = [k for k in options if not isinstance(k, str)]
    if bad_keys:
        raise InputError(f"backend options: keys must be names, got {_shown(bad_keys[0])}")
    valid = OPTION_KEYS + tuple(extra_keys)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise InputError(f"backend options: unknown {', '.join(unknown)}; valid: {', '.join(valid)}")


def _check_name_types(options: dict[str, Any]) -> None:
    """interface, channel, bitrate and data_bitrate as the command line would give them: never a collection, a
    float or a boolean (python-can's lookup checks the rest)."""
    for key in ("interface", "channel", "bitrate", "data_bitrate"):
        v = options.get(key)
        if not isinstance(v, (list, dict, tuple, set, float, bool)):
            continue
        if key == "bitrate":
            raise InputError(f"-b/--bitrate (backend.bitrate): {_WHOLE_BPS}, got {_shown(v)}")
        if key == "data_bitrate":
            raise InputError(f"backend.data_bitrate: {_WHOLE_BPS}, got {_shown(v)}")
        raise InputError(
            f"-{key[0]}/--{key} (backend.{key}): expected a name "
            f"({'socketcan, virtual, pcan, …' if key == 'interface' else 'can0, vcan0, a virtual bus name'}), "
            f"got {_shown(v)}"
        )


def sensor_offsets(options: dict[str, Any]) -> tuple[float, float, float]:
    """The ``sensor_offsets`` option as (position m, pa Pa, pb Pa), zeros when absent; raises InputError for one
    that is not a mapping of those keys to numbers within their bounds."""
    raw = options.get("sensor_offsets")
    if raw is None:
        return 0.0, 0.0, 0.0
    if not isinstance(raw, dict) or set(raw) - set(OFFSET_KEYS) - {"measured_utc", "note"}:
        raise InputError(
            f"backend.sensor_offsets: expected a mapping of {', '.join(OFFSET_KEYS)} (rig daq zero writes it), got "
            f"{_shown(raw)}"
        )
    out = []
    for key in OFFSET_KEYS:
        v = raw.get(key, 0.0)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if not ok or abs(v) > OFFSET_LIMITS[key]:
            raise InputError(
                f"backend.sensor_offsets.{key}: expected a number within ±{OFFSET_LIMITS[key]:g}, got {_shown(v)}"
            )
        out.append(float(v))
    return out[0], out[1], out[2]


def _check_rig_options(options: dict[str, Any]) -> None:
    """The rig's own keys: emulator, faults, sensor_timeout_s, sensor_offsets."""
    sensor_offsets(options)
    if "emulator" in options and not (isinstance(options["emulator"], bool) or options["emulator"] == "process"):
        raise InputError(
            f"backend.emulator: expected true (in the rig's process), process (a process of its own) or false, got "
            f"{_shown(options['emulator'])}"
        )
    faults = options.get("faults")
    if faults is not None and (not isinstance(faults, list) or not all(isinstance(f, str) for f in faults)):
        raise InputError(f"backend.faults: expected a list of KIND@TICK[:N], got {_shown(faults)}")
    if "sensor_timeout_s" in options:
        t = options["sensor_timeout_s"]
        ok = isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)
        if not ok or not 0.0 < t <= MAX_SENSOR_TIMEOUT_S:
            raise InputError(
                f"backend.sensor_timeout_s: expected seconds > 0 and <= {MAX_SENSOR_TIMEOUT_S:g} (how long a tick "
                f"waits for its SENSOR frame), got {_shown(t)}"
            )


def _check_ifname(name: str) -> None:
    """A SocketCAN channel is a Linux network interface: at most 15 characters, none of them ``/``, ``:`` or white
    space (the kernel refuses the rest, and python-can would only log why)."""
    if len(name) > IFNAME_MAX:
        raise InputError(
            f"-c/--channel {_shown(name)} (backend.channel): {len(name)} characters; a Linux interface name has at "
            f"most {IFNAME_MAX}"
        )
    if not name or any(c in name for c in "/:") or any(c.isspace() for c in name):
        raise InputError(
            f"-c/--channel {_shown(name)} (backend.channel): not a Linux interface name (no '/', ':' or spaces)"
        )


def _check_bus(cfg: dict[str, Any], bus_load) -> None:
    """The bus python-can's lookup resolved: an interface, a channel, a whole bitrate (default 1 Mbit/s, set in
    ``cfg``) at which the protocol's cyclic frames (``bus_load``) stay within the bus load limit."""
    if not cfg.get("interface"):
        raise InputError(_NO_INTERFACE)
    channel = cfg.get("channel")
    if channel is None or channel == "":
        raise InputError("can backend: no channel; give -c/--channel (e.g. can0, vcan0)")
    if not isinstance(channel, (str, int)) or isinstance(channel, bool):
        shown = _shown(channel)
        raise InputError(f"-c/--channel (backend.channel): expected a name such as can0 or vcan0, got {shown}")
    if cfg["interface"] == "socketcan":
        _check_ifname(str(channel))
    bitrate = cfg.get("bitrate")
    if bitrate is None:
        bitrate = protocol.DEFAULT_BITRATE
    if isinstance(bitrate, bool) or not isinstance(bitrate, int) or bitrate <= 0:
        raise InputError(f"-b/--bitrate (backend.bitrate): {_WHOLE_BPS}, got {_shown(bitrate)}")
    load, per = bus_load(bitrate)
    if load > protocol.MAX_BUS_LOAD:
        detail = ", ".join(f"{k} {v / 1e3:.0f} kbit/s" for k, v in per.items())
        raise InputError(
            f"bus load {load:.0%} of {bitrate / 1e3:g} kbit/s exceeds {protocol.MAX_BUS_LOAD:.0%} "
            f"({detail}); use a faster bitrate (1 Mbit/s: {bus_load(1_000_000)[0]:.0%})"
        )
    cfg["bitrate"] = bitrate
