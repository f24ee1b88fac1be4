"""The DBC-mapped demo device: a made-up third-party analog I/O box (``demo_io.dbc``) with the simulated plant wired
to it, so that the ``dbc`` backend runs end to end without hardware.

Its wiring, as a lab's box would have it: a potentiometer across the cylinder's stroke on a 16-bit input
(``pot_counts`` 0..65535), the chamber pressures on two 0–10 bar absolute transducers read in volts (``pa_volts``,
``pb_volts``, 0–10 V, 0.5 mV steps), the valve on a ±10 V output (``valve_volts``: −10 V is the rig's 0 V, 0 V its
centred 5 V). ``trigger: sync`` samples on each ``IO_TRIGGER``; ``trigger: free`` sends its starting sample every
20 ms until the first output frame, then one sample after each (its own 1 kHz, clocked by the commands so that a
lockstep run stays deterministic). Every input
frame carries an ``alive`` counter and an XOR ``crc``; the output drives 0 V (centred) after 10 ms without a valid
frame. ``IO_STATUS`` every 100 samples (every 100 ms while nothing triggers it).

Faults (``KIND@TICK[:N]``): ``drop`` (no input frame for N samples), ``silence`` (nothing from TICK on),
``checksum`` (a bad crc at TICK), ``counter`` (an alive counter that jumps at TICK), ``rail`` (the potentiometer at
its upper rail from TICK on).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, cast

import can
import cantools

from rig.drivers.can import protocol
from rig.drivers.can.emulator import Fault, ThreadedEmulator, as_a_device, parse_fault_specs
from rig.drivers.can.mapping import checksum_of
from rig.drivers.sim import SimBackend
from rig.plant.params import PlantParams

DEMO_DBC = Path(__file__).resolve().parent / "demo_io.dbc"
FAULT_KINDS = ("drop", "silence", "checksum", "counter", "rail")
POT_FULL = 65535
PA_PER_V = 1e5  # 0–10 bar absolute over 0–10 V
WATCHDOG_TICKS = 10


def parse_faults(specs: list[str]) -> list[Fault]:
    """Parse ``KIND@TICK[:N]`` fault specs of this emulator; raises InputError naming the bad one and the kinds."""
    return parse_fault_specs(specs, FAULT_KINDS, " (the demo device's)")


def demo_options(stroke_m: float = 0.2, trigger: str = "sync") -> dict[str, Any]:
    """The ``dbc`` backend's options for this device, as ``profiles/stations/dbc_demo.yaml`` declares them."""
    pa = {"gain": PA_PER_V, "offset": 0.0}
    return {
        "dbc": DEMO_DBC.name, "trigger": trigger, "heartbeat_message": "IO_STATUS",
        **({"sync_message": "IO_TRIGGER"} if trigger == "sync" else {}),
        "inputs": {"IO_ANALOG_IN": {"counter": "alive", "checksum": "crc", "checksum_rule": "xor8"}},
        "command": {"message": "IO_ANALOG_OUT", "fixed": {"enable": 1}, "counter": "alive", "checksum": "crc"},
        "channels": {
            "x_m": {"source": "IO_ANALOG_IN.pot_counts", "calibration": {"gain": stroke_m / POT_FULL,
                    "offset": -stroke_m / 2}, "limits_raw": [1, POT_FULL - 1]},
            "pa_pa": {"source": "IO_ANALOG_IN.pa_volts", "calibration": pa},
            "pb_pa": {"source": "IO_ANALOG_IN.pb_volts", "calibration": pa},
            "u_v": {"source": "IO_ANALOG_OUT.valve_volts", "range": "±10V", "raw": [-10, 10]},
        },
    }  # fmt: skip


class DemoIoEmulator(ThreadedEmulator):
    """The demo I/O box on a bus; the same face as the rig's DAQ emulator (:meth:`start`, :meth:`stop`,
    :meth:`describe`, :meth:`applied_command_v`)."""

    def __init__(self, cfg: dict[str, Any], params: PlantParams, period_s: float, n_ticks: int, seed: int,
                 x0_m: float, faults: list[Fault] | None = None, realtime: bool = False, load_force_n=None,
                 load_stiffness_n_m=None, trigger: str = "sync") -> None:  # fmt: skip
        self.cfg = dict(cfg)
        self.realtime = realtime
        self.trigger = trigger
        # a .dbc file loads as a CAN database (cantools types its loader for diagnostics files too)
        self.db = cast(cantools.database.can.Database, cantools.database.load_file(str(DEMO_DBC)))
        self.trig = self.db.get_message_by_name("IO_TRIGGER")
        self.ain = self.db.get_message_by_name("IO_ANALOG_IN")
        self.aout = self.db.get_message_by_name("IO_ANALOG_OUT")
        self.status = self.db.get_message_by_name("IO_STATUS")
        self.stroke_m = float(params.stroke_m)
        self.sim = SimBackend(params, period_s, n_ticks, seed, x0_m, force_n=load_force_n,
                              stiffness_n_m=load_stiffness_n_m)  # fmt: skip
        self.sim.open()
        self.sim.arm()
        self.faults = list(faults or [])
        self.bus: can.BusABC | None = None
        self.tick = -1
        self.alive = 0
        self.u_v = self.sim.safe_command()
        self.valve_volts = 0.0
        self._last_cmd_tick = 0
        self.timed_out = False
        self.rx_errors = 0
        self.frames_sent = 0
        self._last_frame: can.Message | None = None
        self._init_thread()

    def _active(self, kind: str, tick: int) -> bool:
        for f in self.faults:
            if f.kind == kind:
                if kind in ("silence", "rail") and tick >= f.tick:
                    return True
                if kind == "drop" and f.tick <= tick < f.tick + f.n:
                    return True
                if kind in ("checksum", "counter") and tick == f.tick:
                    return True
        return False

    def _send(self, msg: can.Message) -> None:
        if self._active("silence", max(self.tick, 0)):
            return
        self.frames_sent += 1
        assert self.bus is not None, "the emulator sends from its thread, which start() starts on an open bus"
        self.bus.send(msg)

    def _repeat(self) -> None:
        """A free-running box before anything commands it: its starting sample, the same frame again (alive counter
        and all: a rig that took it once sees a repeat, not a new sample), so that in lockstep, where the plant's
        time moves with the commands only, each run starts from the same sample however long set-up takes."""
        if self._last_frame is None:
            self._sample()
        else:
            self._send(self._last_frame)

    def _sample(self) -> None:
        """The plant one period on (the first sample: where it starts), its inputs sampled and sent."""
        self.tick += 1
        tick = self.tick
        if tick - self._last_cmd_tick > WATCHDOG_TICKS and not self.timed_out and tick > WATCHDOG_TICKS:
            self.timed_out = True
            self.u_v = self.sim.safe_command()
            self.sim.write(self.u_v)
        meas = self.sim.read(min(tick, self.sim.n_ticks))
        counts = (float(meas[0]) / self.stroke_m + 0.5) * POT_FULL
        counts = POT_FULL if self._active("rail", tick) else max(0, min(POT_FULL, round(counts)))
        self.alive = (self.alive + (4 if self._active("counter", tick) else 1)) % 16
        pa_v, pb_v = (min(32.7675, max(0.0, float(p) / PA_PER_V)) for p in meas[1:3])
        values = {"pot_counts": counts, "pa_volts": pa_v, "pb_volts": pb_v, "alive": self.alive, "crc": 0}
        data = bytearray(self.ain.encode(values, strict=False))
        data[7] = checksum_of("xor8", self.ain.frame_id, data, 7) ^ (0x5A if self._active("checksum", tick) else 0)
        if tick % 100 == 0:
            state = 2 if self.timed_out else 1
            self._send(can.Message(arbitration_id=self.status.frame_id, data=self.status.encode({"state": state}),
                                   is_extended_id=False))  # fmt: skip
        if not self._active("drop", tick):
            self._last_frame = can.Message(arbitration_id=self.ain.frame_id, data=data, is_extended_id=False)
            self._send(self._last_frame)

    def _on_output(self, msg: can.Message) -> None:
        data = bytes(msg.data)
        if len(data) != self.aout.length or data[3] != checksum_of("xor8", self.aout.frame_id, data, 3):
            self.rx_errors += 1
            return
        d = cast(dict[str, Any], self.aout.decode(data, decode_choices=False))  # not a container: one dict
        self._last_cmd_tick = max(self.tick, 0)
        self.timed_out = False
        self.valve_volts = float(d["valve_volts"])
        self.u_v = 5.0 + self.valve_volts / 2.0 if d["enable"] else self.sim.safe_command()
        self.sim.write(self.u_v)

    def handle(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.rx_errors += 1
        elif msg.arbitration_id == self.trig.frame_id and self.trigger == "sync":
            self._sample()
        elif msg.arbitration_id == self.aout.frame_id:
            self._on_output(msg)
            if self.trigger == "free":
                self._sample()

    def start(self) -> None:
        self.bus = protocol.open_bus(self.cfg)
        self._thread = threading.Thread(target=self._run, name="demo-io-emulator", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        if self.realtime:
            as_a_device()
        last_rx = last_status = time.monotonic()
        commanded = False
        try:
            while True:
                msg = self._receive()
                if msg is self.DONE:
                    break
                now = time.monotonic()
                if msg is None:
                    if self.trigger == "free" and not commanded:
                        self._repeat()  # free-running before the first command: where the plant starts, again
                else:
                    last_rx = now
                    commanded = commanded or msg.arbitration_id == self.aout.frame_id
                    self.handle(msg)
                if now - last_rx > 0.1 and now - last_status > 0.1:  # nothing triggers it: its status goes on
                    self._send(can.Message(arbitration_id=self.status.frame_id, data=self.status.encode({"state": 1}),
                                           is_extended_id=False))  # fmt: skip
                    last_status = now
        except BaseException as e:  # noqa: BLE001 - reported by describe() and the rig's staleness trip
            self.error = e

    def describe(self) -> dict[str, Any]:
        return {"device": "demo I/O box (demo_io.dbc)", "trigger": self.trigger, "samples": self.tick + 1,
                "frames_sent": self.frames_sent, "rx_errors": self.rx_errors, "output_timed_out": self.timed_out,
                "faults": [f"{f.kind}@{f.tick}:{f.n}" for f in self.faults],
                "error": repr(self.error) if self.error else None}  # fmt: skip
