"""The DAQ emulator: the simulated plant (same model, same presets) behind the CAN bus, behaving like the DAQ.

It answers each SYNC with a SENSOR frame sampled from the plant, applies valid VALVE_CMD frames, and keeps its own
watchdog: no valid command for 10 ticks (10 ms) centres the valve at 5.0 V and raises ``status_watchdog``. The
plant advances one period per SYNC, so a lockstep run over the bus is as deterministic as the sim backend.

Faults, for testing the rig's side (``KIND@TICK[:N]``):

=============  ==========================================================  ====================================
fault          what the emulator does                                      outcome on the rig (documented)
=============  ==========================================================  ====================================
``drop``       sends no SENSOR frame for N ticks (default 1)               N < 3: counted, run goes on; else ERROR
``delay``      from TICK on, sends every SENSOR frame N ticks late         ERROR: stale sensor data
``stuck``      from TICK on, repeats the position of TICK (frames valid)   the protocol cannot see it: FAIL by
                                                                           the profile's criteria
``counter``    a wrong rolling counter on TICK's frame                     counted (counter jump, 1 stale tick)
``checksum``   a bad checksum on TICK's frame                              counted (checksum failure, 1 stale)
``silence``    sends nothing from TICK on                                  ERROR: stale sensor data
``nocmd``      ignores commands for N ticks (default 20)                   ERROR: DAQ watchdog after 10 ticks
=============  ==========================================================  ====================================
"""

from __future__ import annotations

import collections
import enum
import os
import re
import threading
import time
from dataclasses import dataclass
from typing import Any, Final, Literal

import can

from rig.core.errors import BackendUnavailableError, InputError
from rig.drivers.can import protocol
from rig.drivers.sim import SimBackend
from rig.plant.params import PlantParams

WATCHDOG_TICKS = 10
FAULT_KINDS = ("drop", "delay", "stuck", "counter", "checksum", "silence", "nocmd")
_FAULT_RE = re.compile(r"^(?P<kind>[a-z]+)@(?P<tick>\d+)(?::(?P<n>\d+))?$")


@dataclass(frozen=True)
class Fault:
    kind: str
    tick: int
    n: int


def parse_fault_specs(specs: list[str], kinds: tuple[str, ...], whose: str = "", default_n=None) -> list[Fault]:
    """Parse ``KIND@TICK[:N]`` fault specs of an emulator whose faults are ``kinds`` (``default_n(kind)``: N when
    not given, else 1); raises InputError naming the bad one and the valid kinds (``whose``: the emulator's words)."""
    out = []
    for s in specs:
        m = _FAULT_RE.match(str(s).strip())
        if not m or m["kind"] not in kinds:
            raise InputError(f"--fault {s!r}: expected KIND@TICK[:N] with KIND one of {', '.join(kinds)}{whose}")
        n = int(m["n"]) if m["n"] else (default_n(m["kind"]) if default_n else 1)
        out.append(Fault(m["kind"], int(m["tick"]), n))
    return out


def parse_faults(specs: list[str]) -> list[Fault]:
    """Parse the DAQ emulator's ``KIND@TICK[:N]`` fault specs; raises InputError naming the bad one and the kinds."""
    return parse_fault_specs(specs, FAULT_KINDS, default_n=lambda kind: 20 if kind == "nocmd" else 1)


def as_a_device() -> None:
    """The calling thread scheduled as an in-process emulator of a real-time run must be: it stands in for a DAQ
    with its own CPU, so under a SCHED_FIFO rig loop it must not wait behind ordinary processes, or its answers miss
    the 0.6 ms the rig allows (priority 49: below the loop's), and it stays off the CPU the loop pins itself to
    (RIG_LOOP_CPU, else the last). Never raises: without the rights, it runs as it is."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(49))
    except (AttributeError, OSError):
        pass
    try:
        cpus = os.sched_getaffinity(0)
        named = os.environ.get("RIG_LOOP_CPU", "")
        loop = int(named) if named.isdigit() else max(cpus)
        if cpus - {loop}:
            os.sched_setaffinity(0, cpus - {loop})
    except (AttributeError, OSError):
        pass


class _Done(enum.Enum):
    """The type of :attr:`ThreadedEmulator.DONE`: a sentinel of its own, so that ``msg is self.DONE`` narrows a
    received frame for the type checker (``object()`` would not)."""

    DONE = enum.auto()


class ThreadedEmulator:
    """What every emulator of a DAQ on a bus shares: a thread that serves the bus, stopped with its bus and plant,
    and the valve's command once what was sent has been handled. Subclasses set ``bus``, ``sim`` and ``u_v`` and
    call :meth:`_init_thread`; their thread sets ``_idle_since`` and ``_idle`` whenever a receive found the bus
    empty."""

    bus: Any
    sim: Any
    u_v: float

    def _init_thread(self) -> None:
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._idle = threading.Event()  # set by the thread whenever the bus had nothing more for it
        self._idle_since = 0.0  # when the receive began that found the bus empty (time.monotonic)
        self.error: BaseException | None = None

    def start(self) -> None:  # pragma: no cover - each emulator's own
        raise NotImplementedError

    #: what :meth:`_receive` returns once the emulator is told to stop and the bus is empty
    DONE: Final = _Done.DONE

    def _receive(self) -> can.Message | None | Literal[_Done.DONE]:
        """The next frame of the thread's loop (None: none within 20 ms, the bus empty since the receive began:
        :meth:`applied_command_v` waits for that); once told to stop, what was sent before the stop and then
        :attr:`DONE`."""
        stopping = self._stop.is_set()
        asked = time.monotonic()
        msg = self.bus.recv(timeout=0.0 if stopping else 0.02)
        if msg is None:
            if stopping:
                return self.DONE
            self._idle_since = asked  # the bus was empty from then on
            self._idle.set()
        return msg

    def serve_forever(self) -> None:
        """Run in the calling thread until Ctrl-C (``rig daq-emulator``); starts the emulator unless started."""
        if self._thread is None:
            self.start()
        assert self._thread is not None
        try:
            while self._thread.is_alive():
                self._thread.join(0.2)
        finally:
            self.stop()

    def stop(self) -> None:
        """Stop the thread, close the bus and the plant; idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None
        self.sim.close()

    def applied_command_v(self, settle_s: float = 1.0) -> float:
        """The command the emulated valve applies, once every frame sent before this call has been handled: waits
        up to ``settle_s`` until a receive that *began* after the call found the bus empty (one that began before
        may have returned empty just before the caller's frame arrived)."""
        called = time.monotonic()
        end = called + settle_s
        while self._thread is not None and self._thread.is_alive() and self._idle_since <= called:
            remaining = end - time.monotonic()
            if remaining <= 0:
                break
            self._idle.clear()
            if self._idle_since > called:
                break
            self._idle.wait(remaining)
        return self.u_v


class DaqEmulator(ThreadedEmulator):
    """The DAQ node on a bus; :meth:`start` runs it in a thread, :meth:`handle` processes one frame (tests)."""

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
    ) -> None:
        """``load_force_n``, ``load_stiffness_n_m``: the load on the simulated piston per tick (see SimBackend)."""
        self.cfg = dict(cfg)
        self.realtime = realtime
        self.codec = protocol.Codec.load()
        self.sim = SimBackend(
            params, period_s, n_ticks, seed, x0_m, force_n=load_force_n, stiffness_n_m=load_stiffness_n_m
        )
        self.sim.open()
        self.sim.arm()
        self.faults = list(faults or [])
        self.bus: can.BusABC | None = None
        self.tick = -1
        self._last_sync: int | None = None
        self._last_valid_cmd_tick = 0
        self._last_cmd_counter: int | None = None
        self.watchdog = False
        self.valve_enabled = False  # the last valid command's enable bit (cleared by the watchdog): SENSOR's status
        self.watchdog_trips = 0
        self.rx_errors = 0
        self.cmd_counter_jumps = 0
        self.u_v = self.sim.safe_command()
        self._delayed: collections.deque = collections.deque()
        self._stuck_x: float | None = None
        self._init_thread()

    # faults ------------------------------------------------------------------------------------------------------
    def _active(self, kind: str, tick: int) -> Fault | None:
        for f in self.faults:
            if f.kind == kind:
                if kind in ("delay", "stuck", "silence") and tick >= f.tick:
                    return f
                if kind in ("drop", "nocmd") and f.tick <= tick < f.tick + f.n:
                    return f
                if kind in ("counter", "checksum") and tick == f.tick:
                    return f
        return None

    # frames ------------------------------------------------------------------------------------------------------
    def handle(self, msg: can.Message) -> list[can.Message]:
        """Process one received frame; returns the frames to send in answer."""
        if msg.is_error_frame:
            self.rx_errors += 1
            return []
        if msg.arbitration_id == self.codec.sync.frame_id:
            return self._on_sync(msg)
        if msg.arbitration_id == self.codec.cmd.frame_id:
            self._on_cmd(msg)
        return []

    def _on_sync(self, msg: can.Message) -> list[can.Message]:
        counter = msg.data[0] if msg.data else 0
        self.tick = 0 if self._last_sync is None else self.tick + ((counter - self._last_sync) & 0xFF)
        self._last_sync = counter
        tick = self.tick
        if tick - self._last_valid_cmd_tick > WATCHDOG_TICKS:
            if not self.watchdog:
                self.watchdog_trips += 1
            self.watchdog = True
            self.valve_enabled = False
            self.u_v = self.sim.safe_command()
            self.sim.write(self.u_v)
        meas = self.sim.read(min(tick, self.sim.n_ticks))
        out: list[can.Message] = []
        if self._active("silence", tick):
            return out
        x = meas[0]
        stuck = self._active("stuck", tick)
        if stuck:
            if self._stuck_x is None:
                self._stuck_x = x
            x = self._stuck_x
        # the DBC's rule: the SYNC counter mod 16 (not this emulator's own tick count, which starts at whatever
        # counter the first SYNC it ever saw carried: a rig that restarts, or pings, mid-count)
        ctr = counter + (5 if self._active("counter", tick) else 0)
        frame = self.codec.sensor_msg(
            x, meas[1], meas[2], ctr, watchdog=self.watchdog, valve_enabled=self.valve_enabled,
            corrupt=bool(self._active("checksum", tick)),
        )  # fmt: skip
        if not self._active("drop", tick):
            delay = self._active("delay", tick)
            if delay:
                self._delayed.append((tick + delay.n, frame))
            else:
                out.append(frame)
        while self._delayed and self._delayed[0][0] <= tick:
            out.append(self._delayed.popleft()[1])
        if tick % 100 == 0:
            out.append(
                self.codec.daq_hb_msg(2 if self.watchdog else 1, tick // 100, self.watchdog_trips, self.rx_errors)
            )
        return out

    def _on_cmd(self, msg: can.Message) -> None:
        try:
            d = self.codec.decode_cmd(bytes(msg.data))
        except ValueError:
            self.rx_errors += 1
            return
        if not d["checksum_ok"]:
            self.rx_errors += 1
            return
        if self._active("nocmd", max(self.tick, 0)):
            return
        if self._last_cmd_counter is not None and d["counter"] != (self._last_cmd_counter + 1) & 0xF:
            self.cmd_counter_jumps += 1  # counted, as a DAQ would; the command is still applied
        self._last_cmd_counter = d["counter"]
        self._last_valid_cmd_tick = max(self.tick, 0)
        self.watchdog = False
        self.valve_enabled = bool(d["enable"])
        self.u_v = d["u_v"] if d["enable"] else self.sim.safe_command()
        self.sim.write(self.u_v)

    # thread ------------------------------------------------------------------------------------------------------
    def start(self) -> None:
        self.bus = protocol.open_bus(self.cfg)
        self._thread = threading.Thread(target=self._run, name="daq-emulator", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last_rx = last_hb = 0.0
        if self.realtime:
            as_a_device()
        sync_id = self.codec.sync.frame_id
        try:
            assert self.bus is not None, "start() opens the bus before it starts this thread"
            while True:
                msg = self._receive()
                if msg is self.DONE:
                    break
                now = time.monotonic()
                if msg is not None and msg.arbitration_id == sync_id:
                    last_rx = now
                # no SYNC for 100 ms: a free-running heartbeat, whatever else is on the bus (a rig's own heartbeat
                # waiting for this one, foreign traffic) — any frame counted here kept a waiting rig from seeing one
                if (msg is None or msg.arbitration_id != sync_id) and now - last_rx > 0.1 and now - last_hb > 0.1:
                    self.bus.send(
                        self.codec.daq_hb_msg(
                            0 if self.tick < 0 else 2 if self.watchdog else 1,
                            int(now * 10),
                            self.watchdog_trips,
                            self.rx_errors,
                        )
                    )
                    last_hb = now
                if msg is not None:
                    for out in self.handle(msg):
                        self.bus.send(out)
        except BaseException as e:  # noqa: BLE001 - reported by describe() and the rig's staleness trip
            self.error = e

    def describe(self) -> dict[str, Any]:
        return {
            "ticks": self.tick + 1,
            "watchdog_trips": self.watchdog_trips,
            "rx_errors": self.rx_errors,
            "cmd_counter_jumps": self.cmd_counter_jumps,
            "faults": [f"{f.kind}@{f.tick}:{f.n}" for f in self.faults],
            "error": repr(self.error) if self.error else None,
        }


class EmulatorProcess:
    """A :class:`DaqEmulator` in a process of its own (``emulator: process``), on a ``rig_ipc`` channel: there the
    rig's spinning loop cannot starve it (in this process it shares the interpreter with the loop, which holds it),
    and in real time it takes its own CPU and priority as a DAQ has its own. The same face as DaqEmulator for the CAN
    backend: :meth:`start`, :meth:`stop`, :meth:`describe`, :meth:`applied_command_v`."""

    #: how long the process may take to start (imports, the plant's kernels from the cache) on a loaded machine
    START_TIMEOUT_S = 120.0

    def __init__(self, cfg: dict[str, Any], **emulator_kw: Any) -> None:
        self.cfg = {**cfg, "role": "listen"}
        self.kw = emulator_kw
        self._proc: Any = None
        self._conn: Any = None
        self._described: dict[str, Any] = {"process": None}

    def start(self) -> None:
        """Start the process and wait until it listens on the channel; raises BackendUnavailableError naming the
        channel when it does not start."""
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(self.cfg, self.kw, child), name="rig-daq-emulator", daemon=True)
        self._proc.start()
        child.close()
        where = f"{self.cfg['interface']}/{self.cfg['channel']}"
        ready = self._conn.poll(self.START_TIMEOUT_S)
        answer = self._conn.recv() if ready else None
        if not (isinstance(answer, tuple) and answer[0] == "ready"):
            self._end()
            why = answer[1] if isinstance(answer, tuple) else f"no answer within {self.START_TIMEOUT_S:g} s"
            raise BackendUnavailableError(f"{where}: the DAQ emulator's process did not start: {why}")
        self._described["process"] = answer[1]

    def _ask(self, what: str, timeout_s: float) -> Any:
        if self._proc is None or not self._proc.is_alive():
            return None
        try:
            self._conn.send(what)
            return self._conn.recv() if self._conn.poll(timeout_s) else None
        except (OSError, EOFError):
            return None

    def applied_command_v(self, settle_s: float = 1.0) -> float | None:
        """The command the emulated valve applies, as its process answers (None if it does not)."""
        return self._ask("applied", settle_s + 5.0)

    def stop(self) -> None:
        """Stop the process, keeping what it counted for :meth:`describe`; idempotent."""
        if self._proc is None:
            return
        counted = self._ask("stop", 10.0)
        if isinstance(counted, dict):
            self._described.update(counted)
        self._end()

    def _end(self) -> None:
        if self._proc is not None:
            self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(5.0)
            self._proc = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def describe(self) -> dict[str, Any]:
        return dict(self._described)


def _die_with_parent() -> None:
    """Linux: this process gets SIGTERM when the rig that started it dies (kill -9 included)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (AttributeError, OSError):
        pass


def _serve(cfg: dict[str, Any], kw: dict[str, Any], conn: Any) -> None:
    """The emulator process: listen on the channel, say ready, answer the rig's requests until told to stop. Ctrl-C
    at a terminal reaches the whole process group: the rig decides when its DAQ goes, not the signal."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    try:
        SimBackend.warm_up()  # the plant's kernels loaded now: the first SYNC is answered within its timeout
        em = DaqEmulator(cfg, **kw)
        em.start()
    except BaseException as e:  # noqa: BLE001 - reported to the rig, which names the channel
        conn.send(("error", " ".join(str(e).split()) or type(e).__name__))
        return
    conn.send(("ready", {"pid": os.getpid()}))
    try:
        while True:
            try:
                what = conn.recv()
            except (EOFError, OSError):  # the rig has gone
                break
            if what == "applied":
                conn.send(em.applied_command_v())
            elif what == "stop":
                em.stop()
                conn.send({**em.describe(), "process": {"pid": os.getpid()}})
                break
    finally:
        em.stop()
