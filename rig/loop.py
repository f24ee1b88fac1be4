"""The 1 kHz loop: the only code that knows about time.

Per tick: wait for the deadline (real time only) -> read -> check interlocks -> controller step -> clamp ->
write -> copy one row into preallocated buffers. Nothing here allocates, logs, or touches YAML. Any exception,
interlock trip or Ctrl-C stops the loop at once: the safe command is written before the exception is handed back
as data (:class:`LoopResult.error`), so the caller always gets the rows up to the last complete tick.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drivers.base import U_MAX_V, U_MIN_V
from rig.errors import SafetyTrip


@dataclass(frozen=True)
class Interlocks:
    """Limits checked every tick on the measurement and the command."""

    x_limit_m: float
    p_min_pa: float
    p_max_pa: float
    max_missed_ticks: int
    max_late_s: float


@dataclass
class Buffers:
    """Preallocated per-tick storage; ``rows`` of them are valid after the loop.

    With ``shared=True`` the arrays live in one ``multiprocessing.shared_memory`` block that another process (the
    telemetry sender) attaches to read finished rows while the loop runs. A row is finished once its ``work_ns`` is
    non-zero: it is the last value the loop writes, and x86 stores become visible in order.
    """

    tick: np.ndarray
    meas: np.ndarray
    u_ctrl_v: np.ndarray
    u_v: np.ndarray
    diag: np.ndarray
    truth: np.ndarray | None
    late_ns: np.ndarray
    work_ns: np.ndarray
    shm: object = None

    @staticmethod
    def _layout(n: int, n_diag: int, n_truth: int):
        return (("tick", (n,), np.int64), ("meas", (n, 3), np.float64), ("u_ctrl_v", (n,), np.float64),
                ("u_v", (n,), np.float64), ("diag", (n, n_diag), np.float64),
                ("truth", (n, n_truth), np.float64), ("late_ns", (n,), np.int64), ("work_ns", (n,), np.int64))

    @classmethod
    def _carve(cls, buf, n, n_diag, n_truth, shm=None) -> "Buffers":
        arrays, off = {}, 0
        for name, shape, dt in cls._layout(n, n_diag, n_truth):
            size = int(np.prod(shape)) * np.dtype(dt).itemsize
            arrays[name] = np.ndarray(shape, dtype=dt, buffer=buf, offset=off) if size or name != "truth" else None
            off += size
        if not n_truth:
            arrays["truth"] = None
        return cls(**arrays, shm=shm)

    @classmethod
    def nbytes(cls, n: int, n_diag: int, n_truth: int) -> int:
        return sum(int(np.prod(s)) * np.dtype(d).itemsize for _, s, d in cls._layout(n, n_diag, n_truth))

    @classmethod
    def allocate(cls, n: int, n_diag: int, n_truth: int, shared: bool = False) -> "Buffers":
        size = max(1, cls.nbytes(n, n_diag, n_truth))
        if shared:
            from multiprocessing import shared_memory

            shm = shared_memory.SharedMemory(create=True, size=size)
            b = cls._carve(shm.buf, n, n_diag, n_truth, shm)
        else:
            b = cls._carve(bytearray(size), n, n_diag, n_truth)
        # touch every page now so the first pass through the loop does not fault them in
        for a in (b.tick, b.meas, b.u_ctrl_v, b.u_v, b.diag, b.truth, b.late_ns, b.work_ns):
            if a is not None:
                a.fill(0)
        return b

    @classmethod
    def attach(cls, name: str, n: int, n_diag: int, n_truth: int) -> "Buffers":
        """The buffers another process allocated with ``shared=True`` (read them; never write)."""
        from multiprocessing import shared_memory

        shm = shared_memory.SharedMemory(name=name)
        return cls._carve(shm.buf, n, n_diag, n_truth, shm)

    def finished_rows(self, start: int = 0) -> int:
        """Rows finished so far (for a reader in another process)."""
        w = self.work_ns[start:]
        zero = np.flatnonzero(w == 0)
        return start + (int(zero[0]) if len(zero) else len(w))

    def release(self, unlink: bool = False) -> None:
        """Drop the arrays and close (and, for the owner, unlink) the shared block."""
        if self.shm is None:
            return
        for name in ("tick", "meas", "u_ctrl_v", "u_v", "diag", "truth", "late_ns", "work_ns"):
            setattr(self, name, None)
        self.shm.close()
        if unlink:
            self.shm.unlink()
        self.shm = None


def signal_columns(buf: Buffers, a: int, b: int, period_s: float, refs: np.ndarray, dist: np.ndarray,
                   diag_names, truth_names) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Named per-tick signals of rows [a, b) (what signals.parquet holds) and their timing (timing.parquet)."""
    from rig.reference import REF_COLUMNS

    ticks = buf.tick[a:b].copy()
    cols: dict[str, np.ndarray] = {"tick": ticks, "t_s": ticks * period_s}
    r = refs[ticks]
    for j, name in enumerate(REF_COLUMNS):
        cols[name] = r[:, j].copy()
    for j, name in enumerate(("y_x_m", "y_pa_pa", "y_pb_pa")):
        cols[name] = buf.meas[a:b, j].copy()
    cols["dist_x_m"] = dist[ticks]
    cols["s1_mm"] = (cols["y_x_m"] - cols["ref_x_m"]) * 1e3
    cols["u_v"] = buf.u_v[a:b].copy()
    cols["u_ctrl_v"] = buf.u_ctrl_v[a:b].copy()
    if buf.truth is not None:
        for j, name in enumerate(truth_names):
            cols[name] = buf.truth[a:b, j].copy()
        if "true_x_m" in cols:
            cols["true_s1_mm"] = (cols["true_x_m"] - cols["ref_x_m"]) * 1e3
    for j, name in enumerate(diag_names):
        cols[f"ctrl_{name}"] = buf.diag[a:b, j].copy()
    timing = {"tick": ticks, "late_us": buf.late_ns[a:b] / 1e3, "work_us": buf.work_ns[a:b] / 1e3}
    return cols, timing


@dataclass
class LoopResult:
    rows: int = 0
    missed: int = 0
    error: BaseException | None = None
    trip_tick: int | None = None
    events: list[tuple[float, str]] = field(default_factory=list)


def run_loop(backend, controller, refs: np.ndarray, dist_x_m: np.ndarray | None, n_ticks: int,
             period_s: float, pacer, limits: Interlocks, buf: Buffers) -> LoopResult:
    """Run ticks 0 .. n_ticks−1 and return how far it got; never raises (errors are in ``result.error``).

    ``refs`` is the (n_ticks, 4) reference; ``dist_x_m`` is added to the measured position when the backend does
    not inject sensor disturbances itself (None otherwise).
    """
    res = LoopResult()
    read = backend.read
    write = backend.write
    step = controller.step
    diagnostics = controller.diagnostics
    truth = backend.truth if buf.truth is not None else None
    clock = time.perf_counter_ns
    sleep = time.sleep
    realtime = pacer.realtime
    period_ns = pacer.period_ns
    spin_ns = getattr(pacer, "spin_ns", 0)
    max_late_ns = int(limits.max_late_s * 1e9)
    xl = limits.x_limit_m
    pmin = limits.p_min_pa
    pmax = limits.p_max_pa
    b_tick, b_meas, b_uc, b_u, b_diag, b_truth = buf.tick, buf.meas, buf.u_ctrl_v, buf.u_v, buf.diag, buf.truth
    b_late, b_work = buf.late_ns, buf.work_ns
    injected = np.empty(3)  # the measurement with a software-injected disturbance; reused, never allocated per tick
    i = 0
    k = 0
    missed = 0
    late = 0
    pacer.start()
    t0 = getattr(pacer, "t0_ns", 0)
    try:
        while k < n_ticks:
            if realtime:
                deadline = t0 + k * period_ns
                now = clock()
                if now - deadline >= period_ns:
                    # a whole period is gone: skip to the current tick instead of bursting to catch up
                    k_now = (now - t0) // period_ns
                    missed += k_now - k
                    k = k_now
                    if missed > limits.max_missed_ticks:
                        raise SafetyTrip(f"loop overrun: {missed} missed ticks exceed the budget of "
                                         f"{limits.max_missed_ticks} (at tick {k})")
                    if k >= n_ticks:
                        break
                    deadline = t0 + k * period_ns
                else:
                    rest = deadline - now - spin_ns
                    if rest > 0:
                        sleep(rest * 1e-9)
                    while clock() < deadline:
                        pass
                start = clock()
                late = start - deadline
                if late > max_late_ns:
                    raise SafetyTrip(f"loop overrun: tick {k} started {late / 1e3:.0f} µs late "
                                     f"(limit {max_late_ns / 1e3:.0f} µs)")
            else:
                start = clock()
            meas = read(k)
            if dist_x_m is not None:
                injected[:] = meas
                injected[0] += dist_x_m[k]
                meas = injected
            y = meas[0]
            pa = meas[1]
            pb = meas[2]
            if not (-xl <= y <= xl):
                raise SafetyTrip(f"interlock: measured position {y * 1e3:.2f} mm beyond the soft stroke limit "
                                 f"±{xl * 1e3:.1f} mm at t = {k * period_s:.3f} s")
            if not (pmin <= pa <= pmax and pmin <= pb <= pmax):
                raise SafetyTrip(f"interlock: chamber pressure pa = {pa / 1e3:.1f} kPa, pb = {pb / 1e3:.1f} kPa "
                                 f"outside [{pmin / 1e3:.0f}, {pmax / 1e3:.0f}] kPa at t = {k * period_s:.3f} s")
            u = step(k * period_s, meas, refs[k])
            if not math.isfinite(u):
                raise SafetyTrip(f"interlock: non-finite command {u!r} from the controller at t = "
                                 f"{k * period_s:.3f} s")
            uc = U_MIN_V if u < U_MIN_V else (U_MAX_V if u > U_MAX_V else u)
            write(uc)
            b_tick[i] = k
            b_meas[i] = meas
            b_uc[i] = u
            b_u[i] = uc
            b_diag[i] = diagnostics()
            if truth is not None:
                b_truth[i] = truth()
            b_late[i] = late
            b_work[i] = clock() - start
            i += 1
            k += 1
    except BaseException as e:  # noqa: BLE001 - every way out of the loop ends in the safe state
        res.error = e
        res.trip_tick = k
        try:
            backend.disarm()
        except BaseException as e2:  # noqa: BLE001
            res.events.append((k * period_s, f"disarm failed after the loop stopped: {e2!r}"))
    res.rows = i
    res.missed = missed
    return res
