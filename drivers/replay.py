"""The ``replay`` backend: a recorded CAN log played onto a virtual channel, tick by tick, open loop.

The log (candump ``.log``, ``.asc``, ``.blf`` — anything python-can's ``LogReader`` reads) is split into ticks by
its SYNC frames: tick numbers follow the SYNC counters, so a real-time log with missed ticks keeps its gaps. Each
tick, before the rig sends its SYNC, the DAQ-side frames recorded for that tick are released onto the virtual
channel — no per-frame sleeps — and the rig's normal CAN decoding reads them as if the DAQ were there. The
commands the controller computes now are compared with the VALVE_CMD frames recorded for the same tick, after the
same frame quantisation: ``ticks_compared``, ``mismatches``, ``max_abs_du_v``.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import can
import numpy as np

from rig.drivers import can_protocol as P
from rig.drivers.base import RunSetup
from rig.drivers.can_daq import BUS_LOG, CANBackend
from rig.drivers.plant_params import PlantParams
from rig.errors import InputError

_channels = itertools.count()


def load_log(path: Path) -> tuple[dict[int, list[can.Message]], dict[int, float], int]:
    """DAQ frames per tick, the recorded command per tick, and the number of ticks; raises InputError."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such CAN log")
    codec = P.Codec.load()
    sync_id, sensor_id, cmd_id = codec.sync.frame_id, codec.sensor.frame_id, codec.cmd.frame_id
    daq_ids = {sensor_id, codec.daq_hb.frame_id}
    frames: dict[int, list[can.Message]] = {}
    commands: dict[int, float] = {}
    tick = -1
    last_sync = None
    n_sensor = 0
    count = 0
    try:
        reader = can.LogReader(str(path))
        for msg in reader:
            count += 1
            if msg.is_error_frame:
                continue
            if msg.arbitration_id == sync_id:
                c = msg.data[0] if msg.data else 0
                tick = 0 if last_sync is None else tick + ((c - last_sync) & 0xFF)
                last_sync = c
            elif tick < 0:
                continue  # frames before the first SYNC belong to no tick
            elif msg.arbitration_id in daq_ids:
                if msg.arbitration_id == sensor_id:
                    n_sensor += 1
                frames.setdefault(tick, []).append(msg)
            elif msg.arbitration_id == cmd_id and tick not in commands:
                d = codec.decode_cmd(bytes(msg.data))
                if d["checksum_ok"]:
                    commands[tick] = d["u_v"]
        if hasattr(reader, "stop"):
            reader.stop()
    except InputError:
        raise
    except (ValueError, IndexError, KeyError, OSError, EOFError, can.CanError) as e:
        raise InputError(f"{path}: corrupt or truncated CAN log after frame {count}: {type(e).__name__}: {e}") from None
    except Exception as e:  # python-can's readers raise assorted types on garbage  # noqa: BLE001
        raise InputError(f"{path}: cannot read this CAN log: {type(e).__name__}: {e}") from None
    if last_sync is None:
        raise InputError(f"{path}: no SYNC frames (0x{sync_id:03X}): not a log of this rig's DAQ protocol")
    if n_sensor == 0:
        raise InputError(f"{path}: no DAQ frames (SENSOR 0x{sensor_id:03X}) to replay")
    return frames, commands, tick + 1


class ReplayBackend(CANBackend):
    name = "replay"
    # a recorded run's load, if it had one, is in the recorded frames: nothing to apply, nothing to refuse
    applies_load_forces = True

    def __init__(
        self, log_path: Path, period_s: float, n_ticks: int, run_dir: Path | None = None, options: dict | None = None
    ) -> None:
        self.log_path = Path(log_path)
        self.frames, self.recorded_u, self.log_ticks = load_log(self.log_path)
        if n_ticks > self.log_ticks:
            raise InputError(f"{self.log_path}: holds {self.log_ticks} ticks, the profile needs {n_ticks}")
        channel = f"rig-replay-{next(_channels)}"
        super().__init__(
            {"interface": "virtual", "channel": channel, **(options or {})}, period_s, n_ticks, run_dir, realtime=False
        )
        self._daq_bus: can.BusABC | None = None
        self._daq_side_u_v: float | None = None
        self.replay = {
            "log": str(self.log_path),
            "log_ticks": self.log_ticks,
            "ticks_compared": 0,
            "mismatches": 0,
            "max_abs_du_v": 0.0,
            "first_mismatch_tick": None,
        }

    @classmethod
    def create(cls, setup: RunSetup) -> ReplayBackend:
        options = dict(setup.options)
        log = options.pop("log", None)
        if not log:
            raise InputError("replay backend: no log; use rig replay RUN_DIR or rig replay LOG --profile P")
        if setup.realtime:
            raise InputError("replay is driven by the loop's ticks; --realtime does not apply")
        return cls(Path(log), setup.period_s, setup.n_ticks, setup.run_dir, options)

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:  # not the CAN backend's: a replay applies no load
        if not setup.options.get("log"):
            raise InputError("replay backend: no log; use rig replay RUN_DIR or rig replay LOG --profile P")
        load_log(Path(setup.options["log"]))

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
        super()._open()
        self._daq_bus = can.Bus(interface="virtual", channel=self.cfg["channel"])

    def _close(self) -> None:
        try:
            if self._daq_bus is not None:
                self._daq_bus.shutdown()
                self._daq_bus = None
        finally:
            super()._close()

    def _await_daq(self, timeout_s: float = 2.0) -> None:
        """No live DAQ to wait for: the log is the DAQ."""

    def _drain_daq_side(self) -> None:
        """Read what the rig sent onto the private channel (else the DAQ side's queue grows every tick) and keep
        the last command, as a DAQ would apply it."""
        cmd_id = self.codec.cmd.frame_id
        while (msg := self._daq_bus.recv(timeout=0.0)) is not None:
            if msg.arbitration_id == cmd_id:
                d = self.codec.decode_cmd(bytes(msg.data))
                if d["checksum_ok"]:
                    self._daq_side_u_v = d["u_v"] if d["enable"] else self.safe_command()

    def observed_command_v(self) -> float | None:
        """The last VALVE_CMD that reached the DAQ's side of the private channel."""
        if self._daq_bus is None:
            return None
        self._drain_daq_side()
        return self._daq_side_u_v

    def _before_sync(self, tick: int) -> None:
        self._drain_daq_side()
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
            if du > 0.0:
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
