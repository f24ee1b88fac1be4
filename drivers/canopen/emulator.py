"""The CANopen DAQ emulator: a CiA 401 analog I/O module with the simulated plant wired to it, on any python-can bus.

Its CiA 301 side is ``durand`` (an independent responder library), not the ``canopen`` package the rig's master
uses, so that a misreading of CiA 301 on one side is caught by the other. The module, as a lab would buy it:

* analog inputs 0x6401 sub 1–4 (INTEGER16, 0–10 V → 0..32767): the piston's potentiometer across the cylinder's
  stroke (:data:`POT_V_AT`), chamber A and B pressure and the supply pressure (0–10 bar absolute transducers,
  0–10 V); the ADC saturates at its rails;
* analog output 0x6411 sub 1 (INTEGER16, 0..32767 → 0–10 V): the valve; subs 2–4 are wired to nothing;
* 0x6443/0x6444 analog output error mode and value: the output the module applies when it leaves OPERATIONAL;
* the CiA 401 default PDOs: TPDO2 = 0x6401 sub 1–4 sent on every SYNC (transmission type 1), RPDO2 = 0x6411 sub
  1–4 applied on reception (type 255); a master may remap them by SDO;
* heartbeat (0x1017, 100 ms by default), EMCY, SDO server, NMT slave, boot-up at start.

Time: the module's clock advances one period per SYNC (and with the wall clock while no SYNC comes), so a lockstep
run over the bus is deterministic, heartbeats included.

Faults, for testing the rig's side (``KIND@TICK[:N]``):

============  ============================================================  ===================================
fault         what the module does                                          outcome on the rig
============  ============================================================  ===================================
``drop``      sends no TPDO for N ticks (default 1)                         N < 3: counted; else ERROR (stale)
``delay``     from TICK on, sends every TPDO N ticks late                   ERROR: stale sensor data
``stuck``     from TICK on, repeats the position of TICK                    FAIL by the profile's criteria
``rail``      from TICK on, the potentiometer reads its upper rail          ERROR: sensor fault (raw limits)
``silence``   sends nothing from TICK on (heartbeat included)               ERROR: stale sensor data
``hbloss``    sends no heartbeat from TICK on (PDOs go on)                  ERROR: heartbeat lost
``emcy``      sends EMCY 0x7300 (sensor), error register 0x81 at TICK       ERROR naming the code and register
``nmtstop``   a foreign NMT master stops the node at TICK                   ERROR: NMT stop (and no PDOs)
============  ============================================================  ===================================
"""

from __future__ import annotations

import collections
import heapq
import itertools
import threading
import time
from typing import Any

import can
import durand
from durand import DatatypeEnum as DT
from durand import Variable
from durand.network import NetworkABC
from durand.object_dictionary import Array
from durand.scheduler import AbstractScheduler
from durand.services.nmt import StateEnum

from rig.drivers.can import protocol
from rig.drivers.can.emulator import Fault, ThreadedEmulator, as_a_device, parse_fault_specs
from rig.drivers.sim import SimBackend
from rig.plant.params import PlantParams

FAULT_KINDS = ("drop", "delay", "stuck", "rail", "silence", "hbloss", "emcy", "nmtstop")
DEFAULT_NODE_ID = 5
#: the emulated module's identity (0x1018): no vendor id of its own (0 is CiA's "not assigned"), "RIG4" as product
VENDOR_ID = 0x00000000
PRODUCT_CODE = 0x52494734
REVISION = 0x00010000
DEFAULT_SERIAL = 0x00000401
#: 0x1000: CiA 401 (0x0191), analog inputs and outputs present (additional information bits 2 and 3)
DEVICE_TYPE = 0x000C0191
HEARTBEAT_MS = 100
RAW_FULL = 32767  # 10 V on a 16-bit CiA 401 channel
FULL_SCALE_V = 10.0
#: the pressure transducers' range: 0–10 bar absolute over 0–10 V (Pa per V)
PA_PER_V = 1e5
EMCY_CODE = 0x7300  # "sensor" (CiA 301 error code class 0x73xx)
EMCY_REGISTER = 0x81  # generic error + manufacturer specific
AI_INDEX, AO_INDEX = 0x6401, 0x6411
AO_ERROR_MODE, AO_ERROR_VALUE = 0x6443, 0x6444
N_AI = N_AO = 4


def parse_faults(specs: list[str]) -> list[Fault]:
    """Parse ``KIND@TICK[:N]`` fault specs of this emulator; raises InputError naming the bad one and the kinds."""
    return parse_fault_specs(specs, FAULT_KINDS, " (CANopen faults)")


def volts_to_raw(v: float) -> int:
    """A 0–10 V input on the module's 16-bit ADC: 0..32767, saturating at its rails."""
    return max(0, min(RAW_FULL, round(v / FULL_SCALE_V * RAW_FULL)))


def sensor_raw(x_m: float, p_pa: tuple[float, float, float], stroke_m: float) -> list[int]:
    """The four analog inputs for a piston at ``x_m`` (m, 0 mid-stroke) and pressures pa, pb, ps (Pa absolute): the
    potentiometer spans the stroke over 0–10 V, the transducers 0–10 bar over 0–10 V."""
    pot_v = (x_m / stroke_m + 0.5) * FULL_SCALE_V
    return [volts_to_raw(pot_v), *(volts_to_raw(p / PA_PER_V) for p in p_pa)]


def output_volts(raw: int) -> float:
    """The analog output's voltage for a raw value (0..32767 → 0–10 V; the DAC clamps below 0 and above 10 V)."""
    return max(0.0, min(FULL_SCALE_V, raw * FULL_SCALE_V / RAW_FULL))


def demo_channels(stroke_m: float = 0.2) -> dict[str, Any]:
    """The channels of the rig's CANopen emulator as a station declares them (its module's wiring,
    :mod:`rig.drivers.canopen.emulator`): what ``profiles/stations/canopen_demo.yaml`` holds for the default
    cylinder."""
    full = RAW_FULL
    pa_per_raw = PA_PER_V * FULL_SCALE_V / full

    def pressure(sub: int) -> dict[str, Any]:
        cal = {"gain": pa_per_raw, "offset": 0.0}
        return {"source": f"0x6401:{sub}", "calibration": cal, "limits_raw": [1, full - 1]}

    return {
        "x_m": {"source": "0x6401:1", "calibration": {"gain": stroke_m / full, "offset": -stroke_m / 2},
                "limits_raw": [1, full - 1]},
        "pa_pa": pressure(2), "pb_pa": pressure(3), "ps_pa": pressure(4),
        "u_v": {"source": "0x6411:1", "range": "0-10V", "raw": [0, full]},
    }  # fmt: skip


class _Clock(AbstractScheduler):
    """The module's own clock: callbacks due by simulated time, advanced by the emulator (durand's VirtualScheduler
    dates an entry added by a callback from the start of the advance, not from when the callback ran, and so never
    ends an advance longer than a heartbeat period)."""

    def __init__(self) -> None:
        self.now_s = 0.0
        self._heap: list[tuple[float, int, Any, tuple, dict]] = []
        self._seq = itertools.count(1)  # durand tests a handle for truth: 0 would never be cancelled
        self._cancelled: set[int] = set()
        self._lock = threading.Lock()

    def add(self, delay, callback, args=(), kwargs=None) -> int:
        n = next(self._seq)
        heapq.heappush(self._heap, (self.now_s + delay, n, callback, tuple(args), dict(kwargs or {})))
        return n

    def cancel(self, entry: int) -> None:
        self._cancelled.add(entry)

    def advance(self, dt_s: float) -> None:
        """Run what falls due within the next ``dt_s`` seconds, each at its own time."""
        end = self.now_s + dt_s
        while self._heap and self._heap[0][0] <= end:
            t, n, callback, args, kwargs = heapq.heappop(self._heap)
            if n in self._cancelled:
                self._cancelled.discard(n)
                continue
            self.now_s = t
            callback(*args, **kwargs)
        self.now_s = end

    @property
    def lock(self):
        return self._lock


class _Schedulers(AbstractScheduler):
    """durand keeps one scheduler per process; this one hands each emulator's callbacks to that emulator's own clock
    (the thread that calls is the emulator's), so two emulators in one process keep their own time."""

    def __init__(self) -> None:
        self._local = threading.local()
        self._lock = threading.Lock()

    def bind(self, scheduler: _Clock | None) -> None:
        self._local.scheduler = scheduler

    def _own(self) -> _Clock:
        s = getattr(self._local, "scheduler", None)
        if s is None:
            raise RuntimeError("durand scheduler used outside an emulator's thread")
        return s

    def add(self, delay, callback, args=(), kwargs=None):
        return self._own().add(delay, callback, args, kwargs)

    def cancel(self, entry):
        self._own().cancel(entry)

    @property
    def lock(self):
        return self._lock


_SCHEDULERS = _Schedulers()


class _Network(NetworkABC):
    """durand's view of the bus: subscriptions by COB-ID, dispatched by the emulator's own receive loop (no
    notifier thread: the order of frames on each SYNC is then fixed), and sends through the emulator's filter (the
    faults)."""

    def __init__(self, emulator: CANopenEmulator) -> None:
        self.em = emulator
        self.subscriptions: dict[int, Any] = {}

    def add_subscription(self, cob_id: int, callback) -> None:
        self.subscriptions[cob_id] = callback

    def remove_subscription(self, cob_id: int, callback=None) -> None:
        self.subscriptions.pop(cob_id, None)

    def send(self, cob_id: int, msg: bytes) -> None:
        self.em._send(cob_id, bytes(msg))

    def dispatch(self, msg: can.Message) -> None:
        cb = self.subscriptions.get(msg.arbitration_id)
        if cb is not None and not msg.is_error_frame and not msg.is_remote_frame:
            cb(msg.arbitration_id, bytes(msg.data))


class CANopenEmulator(ThreadedEmulator):
    """The CiA 401 module on a bus; :meth:`start` runs it in a thread (the same face as the rig's DAQ emulator:
    :meth:`start`, :meth:`stop`, :meth:`describe`, :meth:`applied_command_v`)."""

    def __init__(
        self,
        cfg: dict[str, Any],
        params: PlantParams,
        period_s: float,
        n_ticks: int,
        seed: int,
        x0_m: float,
        faults: list[Fault] | None = None,
        realtime: bool = False,
        load_force_n=None,
        load_stiffness_n_m=None,
        node_id: int = DEFAULT_NODE_ID,
        serial: int = DEFAULT_SERIAL,
    ) -> None:
        self.cfg = dict(cfg)
        self.realtime = realtime
        self.node_id = int(node_id)
        self.serial = int(serial)
        self.period_s = float(period_s)
        self.stroke_m = float(params.stroke_m)
        self.sim = SimBackend(
            params, period_s, n_ticks, seed, x0_m, force_n=load_force_n, stiffness_n_m=load_stiffness_n_m
        )
        self.sim.open()
        self.sim.arm()
        self.ps_pa = float(params.ps_pa)
        self.faults = list(faults or [])
        self.bus: can.BusABC | None = None
        self.clock = _Clock()
        self.network = _Network(self)
        self.node: durand.Node | None = None
        self.tick = -1
        self._last_sync: int | None = None
        self._sync_seen = False
        self.u_v = SimBackend.safe_command(self.sim)
        self.outputs_raw = [0] * N_AO
        self._stuck_raw: int | None = None
        self._delayed: collections.deque = collections.deque()
        self._init_thread()
        self._built = threading.Event()
        self.counts = {"syncs": 0, "tpdos_sent": 0, "rpdos_applied": 0, "heartbeats_sent": 0, "emcys_sent": 0,
                       "master_heartbeats": 0, "master_heartbeat_losses": 0}  # fmt: skip
        self._consumer: tuple[int, float] | None = None  # (the master's node id, its heartbeat's limit in s)
        self._master_seen_s: float | None = None

    # the object dictionary ----------------------------------------------------------------------------------------
    def _build_node(self) -> durand.Node:
        """The module's node: CiA 301 objects from durand, the CiA 401 ones and the identity set here (in the
        emulator's thread: the node's boot-up and heartbeat go out from it)."""
        node = durand.MinimalNode(self.network, self.node_id)
        od = node.object_dictionary
        od.write(0x1000, 0, DEVICE_TYPE)
        for sub, value in ((1, VENDOR_ID), (2, PRODUCT_CODE), (3, REVISION), (4, self.serial)):
            od.write(0x1018, sub, value)
        od[0x1008] = Variable(DT.VISIBLE_STRING, "ro", b"rig CiA 401 DAQ emulator", name="Manufacturer Device Name")
        od[0x1006] = Variable(DT.UNSIGNED32, "rw", 0, name="Communication Cycle Period")
        od[0x1016] = Array(Variable(DT.UNSIGNED32, "rw", 0, name="Consumer Heartbeat Time"), length=1,
                           name="Consumer Heartbeat Time")  # fmt: skip
        od[0x1029] = Array(Variable(DT.UNSIGNED8, "rw", 0, name="Communication Error"), length=1,
                           name="Error Behavior")  # fmt: skip
        od.update_callbacks[(0x1016, 1)].add(self._on_consumer)
        od[AI_INDEX] = Array(
            Variable(DT.INTEGER16, "ro", 0, name="Analog Input 16-bit"), length=N_AI, name="Read Analog Input 16-bit"
        )
        od[AO_INDEX] = Array(
            Variable(DT.INTEGER16, "rw", 0, name="Analog Output 16-bit"),
            length=N_AO,
            name="Write Analog Output 16-bit",
        )
        od[AO_ERROR_MODE] = Array(
            Variable(DT.UNSIGNED8, "rw", 1, name="Analog Output Error Mode"),
            length=N_AO,
            name="Analog Output Error Mode",
        )
        od[AO_ERROR_VALUE] = Array(
            Variable(DT.INTEGER32, "rw", RAW_FULL // 2, name="Analog Output Error Value"),
            length=N_AO,
            name="Analog Output Error Value Integer",
        )
        for sub in range(1, N_AO + 1):
            od.update_callbacks[(AO_INDEX, sub)].add(lambda raw, sub=sub: self._on_output(sub, raw))
        node.nmt.state_callbacks.add(self._on_state)
        # CiA 401's default PDOs: TPDO2 the analog inputs on every SYNC, RPDO2 the analog outputs on reception
        node.tpdo[1].mapping = [(AI_INDEX, s) for s in range(1, N_AI + 1)]
        node.tpdo[1].transmission_type = 1
        node.rpdo[1].mapping = [(AO_INDEX, s) for s in range(1, N_AO + 1)]
        node.rpdo[1].transmission_type = 255
        node.node_id = self.node_id
        info = node.eds.device_info
        info.VendorName, info.VendorNumber, info.BaudRate_1000 = "rig", VENDOR_ID, 1
        node.eds.file_info.FileName = "rig_daq401.eds"
        node.eds.file_info.Description = "rig's CANopen DAQ emulator: a CiA 401 analog I/O module"
        node.eds.file_info.CreatedBy = "rig.drivers.canopen.emulator (durand)"
        od.write(0x1017, 0, HEARTBEAT_MS)
        # the valve is driven from power-up by what the output object holds (0: 0 V, wide open), as on a module
        self.u_v = output_volts(int(od.read(AO_INDEX, 1)))
        self.sim.write(self.u_v)
        return node

    def _on_consumer(self, value: int) -> None:
        """0x1016 sub 1 written: monitor node ``value >> 16``'s heartbeat, ``value & 0xFFFF`` ms at most between
        two (0: not at all). Monitoring starts with the first heartbeat heard (CiA 301)."""
        old = self._consumer
        if old is not None:
            self.network.remove_subscription(0x700 + old[0])
        producer, ms = (int(value) >> 16) & 0x7F, int(value) & 0xFFFF
        self._consumer = (producer, ms / 1e3) if producer and ms else None
        self._master_seen_s = None
        if self._consumer is not None:
            self.network.add_subscription(0x700 + producer, self._on_master_heartbeat)

    def _on_master_heartbeat(self, _cob_id: int, data: bytes) -> None:
        self._master_seen_s = self.clock.now_s
        self.counts["master_heartbeats"] += 1

    def _check_consumer(self) -> None:
        """The master's heartbeat older than the consumer time: EMCY 0x8130 (heartbeat error) and the error
        behaviour of 0x1029 sub 1 (0: pre-operational, 1: no change, 2: stopped) — its outputs then take their error
        values. Monitoring starts again with the next heartbeat."""
        if self._consumer is None or self._master_seen_s is None or self.node is None:
            return
        if self.clock.now_s - self._master_seen_s <= self._consumer[1]:
            return
        self._master_seen_s = None
        self.counts["master_heartbeat_losses"] += 1
        self.node.emcy.set(0x8130, 0x11)
        behaviour = int(self.node.object_dictionary.read(0x1029, 1))
        if behaviour != 1 and self.node.nmt.state == StateEnum.OPERATIONAL:
            self.node.nmt.set_state(StateEnum.STOPPED if behaviour == 2 else StateEnum.PRE_OPERATIONAL)

    def _on_output(self, sub: int, raw: int) -> None:
        self.outputs_raw[sub - 1] = int(raw)
        if sub == 1:
            self.counts["rpdos_applied"] += 1
            self.u_v = output_volts(int(raw))
            self.sim.write(self.u_v)

    def _on_state(self, state: StateEnum) -> None:
        """Leaving OPERATIONAL applies the outputs' error values where their error mode says so (0x6443/0x6444)."""
        if self.node is None or state == StateEnum.OPERATIONAL:
            return
        od = self.node.object_dictionary
        for sub in range(1, N_AO + 1):
            if od.read(AO_ERROR_MODE, sub):
                od.write(AO_INDEX, sub, max(-32768, min(32767, int(od.read(AO_ERROR_VALUE, sub)))))

    # faults ------------------------------------------------------------------------------------------------------
    def _active(self, kind: str, tick: int) -> Fault | None:
        for f in self.faults:
            if f.kind != kind:
                continue
            if kind in ("delay", "stuck", "rail", "silence", "hbloss") and tick >= f.tick:
                return f
            if kind == "drop" and f.tick <= tick < f.tick + f.n:
                return f
            if kind in ("emcy", "nmtstop") and tick == f.tick:
                return f
        return None

    def _is_tpdo(self, cob_id: int) -> bool:
        return cob_id - self.node_id in (0x180, 0x280, 0x380, 0x480)

    def _send(self, cob_id: int, data: bytes) -> None:
        """Every frame the node sends, through the faults: silence, a lost heartbeat, dropped or delayed TPDOs."""
        if self.bus is None:
            return
        tick = max(self.tick, 0)
        if self._sync_seen and self._active("silence", tick):
            return
        if cob_id == 0x700 + self.node_id:
            if self._sync_seen and self._active("hbloss", tick):
                return
            self.counts["heartbeats_sent"] += 1
        elif cob_id == 0x80 + self.node_id:
            self.counts["emcys_sent"] += 1
        elif self._is_tpdo(cob_id):
            if self._active("drop", tick):
                return
            delay = self._active("delay", tick)
            if delay:
                self._delayed.append((tick + delay.n, cob_id, data))
                return
            self.counts["tpdos_sent"] += 1
        self.bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))

    # frames ------------------------------------------------------------------------------------------------------
    def _on_sync(self, msg: can.Message) -> None:
        """A SYNC: the plant runs one period to this tick; the inputs are sampled; the module's clock advances (a
        heartbeat due goes out before the TPDOs, in the same order every run); durand sends the TPDOs."""
        assert self.node is not None, "frames are handled once the thread has built the node"
        if not self._sync_seen:  # the heartbeat's phase from the first SYNC on: the same ticks every run
            self.node.object_dictionary.write(0x1017, 0, int(self.node.object_dictionary.read(0x1017, 0)))
        self._sync_seen = True
        self.counts["syncs"] += 1
        self.tick += 1
        tick = self.tick
        meas = self.sim.read(min(tick, self.sim.n_ticks))
        raw = sensor_raw(float(meas[0]), (float(meas[1]), float(meas[2]), self.ps_pa), self.stroke_m)
        if self._active("stuck", tick):
            if self._stuck_raw is None:
                self._stuck_raw = raw[0]
            raw[0] = self._stuck_raw
        if self._active("rail", tick):
            raw[0] = RAW_FULL
        od = self.node.object_dictionary
        for sub, value in enumerate(raw, start=1):
            od.write(AI_INDEX, sub, value)
        self.clock.advance(self.period_s)
        self._check_consumer()
        if self._active("emcy", tick):
            self.node.emcy.set(EMCY_CODE, EMCY_REGISTER, b"rig")
        if self._active("nmtstop", tick):
            stop = bytes((0x02, self.node_id))
            assert self.bus is not None, "the thread serves the bus start() opened"
            self.bus.send(can.Message(arbitration_id=0x000, data=stop, is_extended_id=False))
            self.node.nmt.handle_msg(0, stop)
        while self._delayed and self._delayed[0][0] <= tick:
            _, cob_id, data = self._delayed.popleft()
            self.counts["tpdos_sent"] += 1
            assert self.bus is not None, "the thread serves the bus start() opened"
            self.bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))
        self.network.dispatch(msg)

    def handle(self, msg: can.Message) -> None:
        """Process one received frame."""
        assert self.node is not None, "frames are handled once the thread has built the node"
        if msg.arbitration_id == self.node.sync.cob_id and not msg.is_error_frame:
            self._on_sync(msg)
        else:
            self.network.dispatch(msg)

    # thread ------------------------------------------------------------------------------------------------------
    def start(self) -> None:
        """Open the bus and start the node's thread (its boot-up goes out once it runs)."""
        durand.set_scheduler(_SCHEDULERS)
        self.bus = protocol.open_bus(self.cfg)
        self._thread = threading.Thread(target=self._run, name="canopen-emulator", daemon=True)
        self._thread.start()
        self._built.wait(10.0)

    def _run(self) -> None:
        _SCHEDULERS.bind(self.clock)
        if self.realtime:
            as_a_device()
        try:
            self.node = self._build_node()
        except BaseException as e:  # noqa: BLE001 - reported by describe() and the rig's missing heartbeat
            self.error = e
            self._built.set()
            return
        self._built.set()
        last_sync = last_tick = time.monotonic()
        try:
            while True:
                msg = self._receive()
                if msg is self.DONE:
                    break
                now = time.monotonic()
                if msg is not None and msg.arbitration_id == self.node.sync.cob_id:
                    last_sync = now
                # no SYNC for a while: the module's clock follows the wall clock (heartbeats while the rig sets up;
                # the master's heartbeat missed when the rig has gone), by at most 0.1 s a step (after a stall of
                # this process its heartbeats go on, not in a burst). In lockstep SYNCs may pause for as long as
                # the machine stalls the rig, and the module's time must not run on meanwhile: 5 s there
                if now - last_sync > (0.05 if self.realtime or not self._sync_seen else 5.0):
                    self.clock.advance(min(0.1, now - last_tick))
                    self._check_consumer()
                last_tick = now
                if msg is not None:
                    self.handle(msg)
        except BaseException as e:  # noqa: BLE001 - reported by describe() and the rig's staleness trip
            self.error = e
        finally:
            _SCHEDULERS.bind(None)

    def nmt_state(self) -> str:
        return StateEnum(self.node.nmt.state).name if self.node is not None else "NONE"

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "CiA 401 module (durand)",
            "node_id": self.node_id,
            "ticks": self.tick + 1,
            "nmt_state": self.nmt_state(),
            **self.counts,
            "faults": [f"{f.kind}@{f.tick}:{f.n}" for f in self.faults],
            "error": repr(self.error) if self.error else None,
        }

    def eds_text(self) -> str:
        """The module's EDS as durand writes it from the object dictionary (the shipped ``rig_daq401.eds``)."""
        return self.node.eds.content if self.node is not None else ""


def emulator_eds() -> str:
    """The EDS of a module built now, on a private virtual bus: what ``rig_daq401.eds`` must hold."""
    em = CANopenEmulator({"interface": "virtual", "channel": f"rig-eds-{id(object())}"}, PlantParams(), 1e-3, 1, 1, 0.0)
    em.start()
    try:
        return em.eds_text()
    finally:
        em.stop()
