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

import configparser
import itertools
import math
import time
from pathlib import Path
from typing import Any

import can
import numpy as np

from rig.core.errors import BackendIOError, BackendStateError, BackendUnavailableError, InputError, SafetyTrip
from rig.drivers.base import LIVE_STALE_TICKS, Backend, RunSetup
from rig.drivers.can import protocol
from rig.drivers.can.emulator import DaqEmulator, parse_faults
from rig.drivers.sim import SimBackend

BUS_LOG = "bus.log"
#: bus.log formats by extension, as ``python -m can.logger -f`` chooses them (all read back by ``can.LogReader``)
LOG_FORMATS = {".log": "candump -L (can-utils)", ".asc": "Vector ASC", ".blf": "Vector BLF"}
BUS_LOG_NAMES = tuple(f"bus{ext}" for ext in LOG_FORMATS)
_check_channels = itertools.count()
CAN_ERR_BUSOFF = 0x40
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
    return name


def open_log_writer(path: Path, channel: Any) -> can.Listener:
    """python-can's writer for ``path``'s format (by extension, as ``can.Logger`` chooses)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".asc":
        return can.ASCWriter(path, channel=1)
    if suffix == ".blf":
        return can.BLFWriter(path, channel=1)
    return can.CanutilsLogWriter(path, channel=str(channel))


def validate_options(options: dict[str, Any], period_s: float) -> dict[str, Any]:
    """Check the CAN options before anything opens; returns the arguments for ``can.Bus`` (python-can's config
    lookup applied, the bitrate filled in). Raises InputError with the key named and what was expected."""
    _check_keys(options)
    _check_name_types(options)
    _check_rig_options(options)
    bus_log_name(options)
    cfg = bus_kwargs(options)
    _check_bus(cfg)
    if period_s != 0.001:
        raise InputError(f"the DAQ protocol's cycle times are 1 ms; period_s {period_s} is not supported")
    return cfg


def _check_keys(options: dict[str, Any]) -> None:
    bad_keys = [k for k in options if not isinstance(k, str)]
    if bad_keys:
        raise InputError(f"backend options: keys must be names, got {_shown(bad_keys[0])}")
    unknown = sorted(set(options) - set(OPTION_KEYS))
    if unknown:
        raise InputError(f"backend options: unknown {', '.join(unknown)}; valid: {', '.join(OPTION_KEYS)}")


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
    if "emulator" in options and not isinstance(options["emulator"], bool):
        raise InputError(f"backend.emulator: expected true or false, got {_shown(options['emulator'])}")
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


def _check_bus(cfg: dict[str, Any]) -> None:
    """The bus python-can's lookup resolved: an interface, a channel, a whole bitrate (default 1 Mbit/s, set in
    ``cfg``) at which the DBC's cyclic frames stay within the bus load limit."""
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
    load, per = protocol.bus_load(bitrate)
    if load > protocol.MAX_BUS_LOAD:
        detail = ", ".join(f"{k} {v / 1e3:.0f} kbit/s" for k, v in per.items())
        raise InputError(
            f"bus load {load:.0%} of {bitrate / 1e3:g} kbit/s exceeds {protocol.MAX_BUS_LOAD:.0%} "
            f"({detail}); use a faster bitrate (1 Mbit/s: {protocol.bus_load(1_000_000)[0]:.0%})"
        )
    cfg["bitrate"] = bitrate


class CANBackend(Backend):
    name = "can"
    disk_bytes_per_tick = 250  # bus.log: SYNC, SENSOR, VALVE_CMD and the heartbeats in candump -L lines
    injects_sensor_disturbance = False
    # Load forces are physical on a bench: only the in-process DAQ emulator (the simulated plant behind the bus)
    # can apply a profile's load; check_options refuses them for a real DAQ.
    applies_load_forces = True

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
        self.cfg = validate_options(self.options, period_s)
        self.where = f"{self.cfg['interface']}/{self.cfg['channel']}"
        self.period_s = period_s
        self.n_ticks = n_ticks
        self.realtime = realtime
        self.run_dir = Path(run_dir) if run_dir else None
        self.codec = protocol.Codec.load()
        self.stale_limit = protocol.staleness_ticks(period_s)
        default_timeout = 0.6 * period_s if realtime else 0.25
        timeout = self.options.get("sensor_timeout_s")
        self.timeout_s = float(default_timeout if timeout is None else timeout)
        self.bus_log = bus_log_name(self.options)
        self.offsets = sensor_offsets(self.options)
        self.emulator_factory = emulator_factory
        self.emulator = None
        self.bus: can.BusABC | None = None
        self._log = None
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

    @classmethod
    def create(cls, setup: RunSetup) -> CANBackend:
        options = dict(setup.options)
        factory = None
        if options.get("emulator"):
            faults = parse_faults(options.get("faults") or [])

            def factory(cfg):
                return DaqEmulator(
                    cfg,
                    setup.plant,
                    setup.period_s,
                    setup.n_ticks + 16,
                    setup.seed,
                    setup.x0_m,
                    faults,
                    realtime=setup.realtime,
                    load_force_n=setup.load_force_n,
                    load_stiffness_n_m=setup.load_stiffness_n_m,
                )
        elif options.get("faults"):
            raise InputError("--fault needs --emulator (faults are injected by the DAQ emulator)")
        return cls(options, setup.period_s, setup.n_ticks, setup.run_dir, setup.realtime, factory)

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:
        validate_options(setup.options, setup.period_s)
        if setup.has_load and not setup.options.get("emulator"):
            raise InputError(
                "disturbances: load forces (force_step, force_sine, spring) act on a simulated piston only; on a "
                "bench the load is physical: remove them from the profile, or run --emulator"
            )
        if setup.options.get("faults"):
            if not setup.options.get("emulator"):
                raise InputError("--fault needs --emulator (faults are injected by the DAQ emulator)")
            parse_faults(setup.options["faults"])

    @classmethod
    def real_plant(cls, options: dict[str, Any]) -> bool:
        """Every interface but python-can's ``virtual`` may carry a real DAQ (with ``--emulator`` too: a real DAQ
        on the same bus would act on the commands); on the virtual bus every node lives in this process."""
        return validate_options(options, 1e-3)["interface"] != "virtual"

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
            self._tick = -1  # frames before the first SYNC (the DAQ heartbeat awaited now) belong to tick -1
            self._await_daq()
        except BaseException:
            self._close()
            raise

    def _await_daq(self, timeout_s: float = 2.0) -> None:
        """Wait for the DAQ's heartbeat before the first SYNC: a clear error now instead of a stale trip later."""
        hb = self.codec.daq_hb.frame_id
        end = time.perf_counter() + timeout_s
        while time.perf_counter() < end:
            msg = self.bus.recv(timeout=max(0.0, end - time.perf_counter()))
            if msg is None:
                break
            if not self.realtime:
                self._stamp(msg)
            self._log_msg(msg)
            if msg.arbitration_id == hb and not msg.is_error_frame:
                self.daq_status = self.codec.daq_hb.decode(bytes(msg.data), decode_choices=False)
                return
        raise BackendUnavailableError(
            f"{self.where}: no DAQ heartbeat (DAQ_HEARTBEAT 0x{hb:03X}) within "
            f"{timeout_s:g} s: is the DAQ powered and on this channel? (without "
            "hardware: --emulator)"
        )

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

    def _send(self, msg: can.Message) -> None:
        msg.is_rx = False  # "T" in bus.log
        self._stamp(msg)  # before sending: the answers it provokes come later in the log
        try:
            self.bus.send(msg)
        except can.CanError as e:
            raise BackendIOError(f"{self.where}: send of frame 0x{msg.arbitration_id:03X} failed: {e}") from e
        self.counts["frames_tx"] += 1
        self._log_msg(msg)

    # per tick ----------------------------------------------------------------------------------------------------
    def _read(self, tick: int) -> np.ndarray:
        self._tick = tick
        self._seq = 0
        self._before_sync(tick)
        self._send(self.codec.sync_msg(tick))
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

    def _receive_sensor(self, tick: int) -> dict[str, Any] | None:
        """The decoded SENSOR frame that answers this tick's SYNC, or None if none came within ``timeout_s``. Every
        frame received is stamped, logged and counted (error frames, late or corrupt SENSOR frames, heartbeats,
        foreign frames). Raises BackendIOError for a failed receive or bus-off."""
        deadline = time.perf_counter() + self.timeout_s
        sensor_id = self.codec.sensor.frame_id
        hb_id = self.codec.daq_hb.frame_id
        while (remaining := deadline - time.perf_counter()) > 0:
            try:
                msg = self.bus.recv(timeout=remaining)
            except can.CanError as e:
                raise BackendIOError(f"{self.where}: receive failed: {e}") from e
            if msg is None:
                return None
            self.counts["frames_rx"] += 1
            if not self.realtime:
                self._stamp(msg)
            self._log_msg(msg)
            if msg.is_error_frame:
                self._on_error_frame(msg)
            elif msg.arbitration_id == sensor_id:
                fresh = self._decode_sensor(msg, tick)
                if fresh is not None:
                    return fresh
            elif msg.arbitration_id == hb_id:
                try:
                    self.daq_status = self.codec.daq_hb.decode(bytes(msg.data), decode_choices=False)
                except ValueError:
                    self.counts["foreign_frames"] += 1
            else:
                self.counts["foreign_frames"] += 1
        return None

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
        sensor_id = self.codec.sensor.frame_id
        if not self._ever_fresh:
            raise SafetyTrip(
                f"no SENSOR frame (0x{sensor_id:03X}) on {self.where} answered the first SYNC "
                f"(tick {tick}) within {self.timeout_s * 1e3:.1f} ms: no measurement to start from"
            )
        self.counts["stale_ticks"] += 1
        if self.live_counters is not None:
            self.live_counters[LIVE_STALE_TICKS] = self.counts["stale_ticks"]
        self._consecutive_stale += 1
        if self._consecutive_stale >= self.stale_limit:
            raise SafetyTrip(
                f"stale sensor data: no fresh SENSOR frame (0x{sensor_id:03X}) on {self.where} "
                f"for {self._consecutive_stale} ticks (limit {self.stale_limit}, 3 × its DBC "
                f"cycle time) at tick {tick}"
            )
        return self._meas

    def _before_sync(self, tick: int) -> None:
        """Hook for the replay backend, before this tick's SYNC goes out."""

    def _after_sync(self, tick: int) -> None:
        """Hook for the replay backend: release the recorded DAQ frames of this tick (after SYNC, as on the bus)."""

    def _write(self, u_v: float) -> None:
        self._cmd_counter = (self._cmd_counter + 1) & 0xF
        self._send(self.codec.cmd_msg(u_v, self._cmd_counter))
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
