"""The ``replay`` backend: a recorded CAN log played onto a channel, tick by tick, open loop — and a gate.

The log (candump ``.log``, ``.asc``, ``.blf`` — anything python-can's ``LogReader`` reads) is split into ticks by
its SYNC frames, which must count up by one per tick: a gap (a real-time run that missed ticks), a repeated or
foreign SYNC, or a log shorter than the profile is bad input, refused before the run starts. Each tick, after the
rig's SYNC, the DAQ-side frames recorded for that tick are released onto the channel — no per-frame sleeps — and
the rig's normal CAN decoding reads them as if the DAQ were there.

The channel is a private virtual one by default. ``-i socketcan -c vcan0`` (any python-can interface and channel)
plays the DAQ's frames onto that channel from a second handle, so the rig's own SocketCAN path and the kernel
driver are exercised and ``candump`` / ``cantools monitor`` on the channel see the replay. A channel with a live DAQ
on it (its heartbeat or SENSOR frames) is refused: the replay would command its valve.

The gate: the commands the controller computes now are compared with the VALVE_CMD frames recorded for the same
tick, after the same frame quantisation (0.2 mV). A tick whose command differs by more than ``tolerance_v``
(default 0: the same controller reproduces every command exactly) is a mismatch, and any mismatch fails the run
(measurement ``replay_mismatches``, limit 0, beside the profile's own criteria). A log without a single recorded
command cannot be judged and fails too.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np

from rig.core.errors import BackendUnavailableError, InputError
from rig.drivers.base import RunSetup
from rig.drivers.can import protocol
from rig.drivers.can.backend import BUS_LOG, CANBackend, validate_options
from rig.plant.params import PlantParams

_channels = itertools.count()
#: options of the replay itself; the rest are the CAN options of the channel it plays onto
REPLAY_KEYS = ("log", "tolerance_v")
#: how long the replay listens for a live DAQ before it plays onto a channel the user named (its heartbeat: 100 ms)
LIVE_DAQ_LISTEN_S = 0.35
MAX_TOLERANCE_V = 10.0
#: two decoded commands are k·0.2 mV apart; this absorbs the float rounding of the difference
_DU_EPS_V = 1e-9


@dataclass(frozen=True)
class ReplayLog:
    """A log split into ticks: the DAQ's frames of each tick, the command recorded for each tick, the tick count."""

    frames: dict[int, list[can.Message]]
    commands: dict[int, float]
    ticks: int
    bad_commands: int = 0


_cache: dict[tuple, ReplayLog] = {}


def _why(e: BaseException) -> str:
    """What went wrong, in words (no Python exception names: they mean nothing to a test engineer)."""
    if isinstance(e, UnicodeDecodeError):
        return f"byte 0x{e.object[e.start]:02X} at offset {e.start} of a line is not text (a binary file?)"
    if isinstance(e, EOFError):
        return "the file ends in the middle of a record"
    text = " ".join(str(e).split())
    return (text[:160] + "…") if len(text) > 160 else (text or "unreadable")


def load_log(path: Path) -> ReplayLog:
    """DAQ frames per tick, the recorded command per tick, and the number of ticks; raises InputError naming the
    file and the frame. The result is cached per file (path, size, modification time)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: a directory, not a CAN log (rig replay RUN_DIR finds the run's bus log)")
    if not path.is_file():
        raise InputError(f"{path}: no such CAN log")
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key in _cache:
        return _cache[key]
    ticks = _TickSplitter(path, protocol.Codec.load())
    reader = _open_reader(path)
    try:
        for msg in reader:
            ticks.add(msg)
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - python-can's readers raise assorted types on garbage
        where = f"after frame {ticks.count}" if ticks.count else "at its start"
        raise InputError(f"{path}: corrupt or truncated CAN log {where}: {_why(e)}") from None
    finally:
        _stop_reader(reader)
    log = ticks.log()
    _cache.clear()  # one log at a time: check_options and create read the same file
    _cache[key] = log
    return log


def _open_reader(path: Path) -> can.io.generic.MessageReader:
    """python-can's reader for ``path`` (by its extension); raises InputError for a format or file it cannot open."""
    try:
        return can.LogReader(str(path))
    except ValueError as e:
        if "unknown log format" in str(e):
            raise InputError(
                f"{path}: unknown CAN log format {path.suffix!r}; python-can reads .log (candump -L), .asc, .blf, "
                ".csv, .trc, .db (and each .gz)"
            ) from None
        raise InputError(f"{path}: cannot read this file as a CAN log: {_why(e)}") from None
    except OSError as e:
        raise InputError(f"{path}: cannot open: {e.strerror or _why(e)}") from None


def _stop_reader(reader: can.io.generic.MessageReader) -> None:
    stop = getattr(reader, "stop", None)
    if stop is not None:
        try:
            stop()
        except Exception:  # noqa: BLE001 - closing a reader of a corrupt file
            pass


class _TickSplitter:
    """A log's frames, as they are read, split into ticks at the rig's SYNC frames (which must count up by one):
    the DAQ's frames of each tick and the first valid VALVE_CMD of each tick."""

    def __init__(self, path: Path, codec: protocol.Codec) -> None:
        self.path = path
        self.codec = codec
        self.sync_id, self.sensor_id, self.cmd_id = codec.sync.frame_id, codec.sensor.frame_id, codec.cmd.frame_id
        self.daq_ids = {self.sensor_id, codec.daq_hb.frame_id}
        self.frames: dict[int, list[can.Message]] = {}
        self.commands: dict[int, float] = {}
        self.tick = -1  # frames before the first SYNC belong to no tick
        self.last_sync: int | None = None
        self.n_sensor = 0
        self.bad_commands = 0
        self.count = 0  # frames read, error frames included (the position named in messages)

    def add(self, msg: can.Message) -> None:
        """File one frame; raises InputError for a SYNC that breaks the one-per-tick sequence."""
        self.count += 1
        if msg.is_error_frame:
            return
        if msg.arbitration_id == self.sync_id and not msg.is_extended_id:
            self._sync(msg)
        elif self.tick < 0:
            return
        elif msg.arbitration_id in self.daq_ids:
            if msg.arbitration_id == self.sensor_id:
                self.n_sensor += 1
            self.frames.setdefault(self.tick, []).append(msg)
        elif msg.arbitration_id == self.cmd_id and self.tick not in self.commands:
            self._command(msg)

    def _sync(self, msg: can.Message) -> None:
        path, count, tick = self.path, self.count, self.tick
        if len(msg.data) != 1:
            raise InputError(
                f"{path}: frame {count}: a SYNC (0x{self.sync_id:03X}) with {len(msg.data)} data bytes, expected "
                "1: a foreign frame, not this rig's SYNC"
            )
        c = msg.data[0]
        if self.last_sync is not None:
            step = (c - self.last_sync) & 0xFF
            if step == 0:
                raise InputError(
                    f"{path}: frame {count}: SYNC counter {c} repeats after tick {tick}: a foreign SYNC or "
                    "two logs merged; replay needs exactly one SYNC per tick"
                )
            if step > 0x80:  # an 8-bit counter: a step back reads as a long jump ahead
                raise InputError(
                    f"{path}: frame {count}: SYNC counter goes back from {self.last_sync} to {c} after tick {tick}: "
                    f"a repeated or reordered block of the log (or {step - 1} ticks missing); replay needs one SYNC "
                    "per tick"
                )
            if step != 1:
                raise InputError(
                    f"{path}: frame {count}: SYNC counter jumps from {self.last_sync} to {c} after tick {tick}: "
                    f"{step - 1} ticks missing (a real-time run that missed ticks, or a foreign SYNC); "
                    "replay needs one SYNC per tick"
                )
        self.tick += 1
        self.last_sync = c

    def _command(self, msg: can.Message) -> None:
        try:
            d = self.codec.decode_cmd(bytes(msg.data))
        except ValueError:
            self.bad_commands += 1
            return
        if d["checksum_ok"]:
            self.commands[self.tick] = d["u_v"]
        else:
            self.bad_commands += 1

    def log(self) -> ReplayLog:
        """The log split into ticks; raises InputError for one with no SYNC or no DAQ frame to replay."""
        if self.last_sync is None:
            raise InputError(
                f"{self.path}: no SYNC frames (0x{self.sync_id:03X}): not a log of this rig's DAQ protocol"
            )
        if self.n_sensor == 0:
            raise InputError(f"{self.path}: no DAQ frames (SENSOR 0x{self.sensor_id:03X}) to replay")
        return ReplayLog(self.frames, self.commands, self.tick + 1, self.bad_commands)


def _replay_options(options: dict[str, Any]) -> tuple[Path, float, dict[str, Any], bool]:
    """(log, tolerance_v, the CAN options of the channel, whether that channel is the private default)."""
    opts = dict(options)
    log = opts.pop("log", None)
    if not log or not isinstance(log, (str, Path)):
        raise InputError("replay backend: no log; use rig replay RUN_DIR or rig replay LOG --profile P")
    tol = opts.pop("tolerance_v", 0.0)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol):
        raise InputError(f"--tolerance-v: expected volts >= 0, got {tol!r}")
    if not 0.0 <= tol <= MAX_TOLERANCE_V:
        raise InputError(f"--tolerance-v: expected volts >= 0 and <= {MAX_TOLERANCE_V:g}, got {tol:g}")
    for key in ("emulator", "faults"):
        if opts.get(key):
            raise InputError(
                f"replay: {'--emulator' if key == 'emulator' else '--fault'} does not apply (the log is the DAQ)"
            )
        opts.pop(key, None)
    opts.setdefault("interface", "virtual")
    private = opts["interface"] == "virtual" and not opts.get("channel")
    if private:
        opts["channel"] = f"rig-replay-{next(_channels)}"
    return Path(log), float(tol), opts, private


class ReplayBackend(CANBackend):
    name = "replay"
    # a recorded run's load, if it had one, is in the recorded frames: nothing to apply, nothing to refuse
    applies_load_forces = True

    def __init__(
        self,
        log_path: Path,
        period_s: float,
        n_ticks: int,
        run_dir: Path | None = None,
        options: dict | None = None,
        tolerance_v: float = 0.0,
        private: bool = True,
    ) -> None:
        self.log_path = Path(log_path)
        log = load_log(self.log_path)
        self.frames, self.recorded_u, self.log_ticks = log.frames, log.commands, log.ticks
        if n_ticks > self.log_ticks:
            raise InputError(_too_short(self.log_path, self.log_ticks, n_ticks, period_s))
        if options is None:
            _, _, options, private = _replay_options({"log": str(log_path)})
        super().__init__(options, period_s, n_ticks, run_dir, realtime=False)
        self.tolerance_v = float(tolerance_v)
        self.private = private
        self._daq_bus: can.BusABC | None = None
        self._daq_side_u_v: float | None = None
        self.replay: dict[str, Any] = {
            "log": str(self.log_path),
            "log_ticks": self.log_ticks,
            "channel": self.where + (" (private)" if private else ""),
            "tolerance_v": self.tolerance_v,
            "ticks_compared": 0,
            "mismatches": 0,
            "max_abs_du_v": 0.0,
            "first_mismatch_tick": None,
            "unusable_recorded_commands": log.bad_commands,
        }

    @classmethod
    def create(cls, setup: RunSetup) -> ReplayBackend:
        log, tol, opts, private = _replay_options(setup.options)
        if setup.realtime:
            raise InputError("replay is driven by the loop's ticks; --realtime does not apply")
        return cls(log, setup.period_s, setup.n_ticks, setup.run_dir, opts, tol, private)

    @classmethod
    def real_plant(cls, options: dict[str, Any]) -> bool:
        """A replay drives no plant: it plays a log, and refuses a channel with a live DAQ on it."""
        return False

    @classmethod
    def external_plant(cls, options: dict[str, Any]) -> bool:
        return False

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:  # not the CAN backend's: a replay applies no load
        log_path, _, opts, _ = _replay_options(setup.options)
        if setup.realtime:
            raise InputError("replay is driven by the loop's ticks; --realtime does not apply")
        validate_options(opts, setup.period_s)
        log = load_log(log_path)
        if setup.n_ticks > log.ticks:
            raise InputError(_too_short(log_path, log.ticks, setup.n_ticks, setup.period_s))

    @classmethod
    def conformance_options(cls, work_dir: Path) -> dict[str, Any]:
        """A log recorded here and now: the CAN backend and the DAQ emulator on a virtual bus, 400 ticks."""
        work_dir = Path(work_dir) / "replay-source"
        work_dir.mkdir(parents=True, exist_ok=True)
        setup = RunSetup(
            plant=PlantParams(),
            period_s=1e-3,
            n_ticks=400,
            seed=0,
            x0_m=-0.05,
            dist_x_m=np.zeros(400),
            options=CANBackend.conformance_options(work_dir),
            run_dir=work_dir,
        )
        CANBackend.warm_up()
        with CANBackend.create(setup) as b:
            b.open()
            b.arm()
            for k in range(setup.n_ticks):
                b.read(k)
                b.write(5.0 + 0.5 * np.sin(k / 40.0))
        return {"log": str(work_dir / BUS_LOG)}

    def _open(self) -> None:
        super()._open()  # the rig's side (and _await_daq: no live DAQ on a named channel)
        try:
            self._daq_bus = self._open_bus()  # the log's side: a second handle on the same channel
        except BaseException:
            super()._close()
            raise

    def _close(self) -> None:
        try:
            if self._daq_bus is not None:
                self._daq_bus.shutdown()
                self._daq_bus = None
        finally:
            super()._close()

    def _await_daq(self, timeout_s: float = 2.0) -> None:
        """No DAQ to wait for: the log is the DAQ. On a channel the user named, make sure no live DAQ is there."""
        if self.private:
            return
        assert self.bus is not None
        watch = {self.codec.daq_hb.frame_id, self.codec.sensor.frame_id}
        end = time.perf_counter() + LIVE_DAQ_LISTEN_S
        while (left := end - time.perf_counter()) > 0:
            msg = self.bus.recv(timeout=left)
            if msg is None:
                break
            if msg.arbitration_id in watch and not msg.is_error_frame:
                raise BackendUnavailableError(
                    f"{self.where}: a live DAQ is on this channel (frame 0x{msg.arbitration_id:03X} seen before the "
                    "replay began): replaying here would command its valve; stop it, or replay onto a vcan channel "
                    "or the default private one"
                )

    def _drain_daq_side(self) -> None:
        """Read what the rig sent onto the channel (else the DAQ side's queue grows every tick) and keep the last
        command, as a DAQ would apply it."""
        assert self._daq_bus is not None
        cmd_id = self.codec.cmd.frame_id
        while (msg := self._daq_bus.recv(timeout=0.0)) is not None:
            if msg.arbitration_id == cmd_id:
                try:
                    d = self.codec.decode_cmd(bytes(msg.data))
                except ValueError:
                    continue
                if d["checksum_ok"]:
                    self._daq_side_u_v = d["u_v"] if d["enable"] else self.safe_command()

    def observed_command_v(self) -> float | None:
        """The last VALVE_CMD that reached the DAQ's side of the channel."""
        if self._daq_bus is None:
            return None
        self._drain_daq_side()
        return self._daq_side_u_v

    def _before_sync(self, tick: int) -> None:
        self._drain_daq_side()

    def _after_sync(self, tick: int) -> None:
        assert self._daq_bus is not None
        for msg in self.frames.get(tick, ()):
            self._daq_bus.send(
                can.Message(
                    arbitration_id=msg.arbitration_id,
                    data=bytes(msg.data),
                    is_extended_id=msg.is_extended_id,
                    timestamp=msg.timestamp,
                )
            )

    def _write(self, u_v: float) -> None:
        rec = self.recorded_u.get(self._tick)
        if rec is not None and self.state == "armed":
            du = abs(self.codec.quantise_u(u_v) - rec)
            self.replay["ticks_compared"] += 1
            if du > self.tolerance_v + _DU_EPS_V:
                self.replay["mismatches"] += 1
                if self.replay["first_mismatch_tick"] is None:
                    self.replay["first_mismatch_tick"] = self._tick
            self.replay["max_abs_du_v"] = max(self.replay["max_abs_du_v"], du)
        super()._write(u_v)

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["replay"] = dict(self.replay)
        return d

    def record_sections(self) -> dict[str, Any]:
        """``replay``: how the commands computed now compare with the recorded ones."""
        return {"replay": dict(self.replay)}

    def measurements(self) -> list[dict[str, Any]]:
        """The gate: ``replay_mismatches`` must be 0 (commands beyond ``tolerance_v`` of the recorded ones)."""
        r = self.replay
        n, bad = r["ticks_compared"], r["mismatches"]
        if n == 0:
            return [
                {
                    "name": "replay_mismatches",
                    "value": None,
                    "min": None,
                    "max": 0,
                    "outcome": "UNSET",
                    "detail": "replay: no recorded VALVE_CMD frame to compare a command with",
                }
            ]
        detail = (
            f"replay: {bad} of {n} commands differ from the recorded ones by more than {self.tolerance_v:g} V "
            f"(first at tick {r['first_mismatch_tick']}, max |du| {r['max_abs_du_v']:.4g} V)"
            if bad
            else f"replay: all {n} commands within {self.tolerance_v:g} V of the recorded ones"
        )
        return [
            {
                "name": "replay_mismatches",
                "value": bad,
                "min": None,
                "max": 0,
                "outcome": "PASS" if bad == 0 else "FAIL",
                "detail": detail,
            }
        ]


def _too_short(path: Path, have: int, need: int, period_s: float) -> str:
    return (
        f"{path}: holds {have} ticks ({(have - 1) * period_s:g} s), the profile needs {need} "
        f"({(need - 1) * period_s:g} s); replay a shorter run with --set duration_s={(have - 1) * period_s:g}"
    )
