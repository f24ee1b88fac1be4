"""The compiled lockstep loop: the Python loop's ticks (:func:`rig.run.loop.run_loop`) as one numba call per chunk.

A simulated run in lockstep spends most of its time in Python around two numba calls per tick (read, dispatch,
buffer rows, clock). Here a chunk of ticks — advance and sample the plant, interlocks, the controller's kernel,
the non-finite check, clamp, the rows — runs in one compiled call, with the same kernels on the same arrays, so a
run's ``signals.parquet`` is byte for byte the Python loop's (a test holds the paper suite to it). Between chunks
the interpreter runs: Ctrl-C and SIGTERM stop the run there, with every row before them complete.

It serves runs whose backend and controller expose kernels (:meth:`Backend.plant_kernel`,
:meth:`Controller.kernel`: the sim backend and the built-in controllers) in lockstep; :func:`rig.run.loop.refusal`
says why any other run takes the Python loop, which stays the reference (real time, hardware, replays, plug-ins).

Per-tick work cannot be timed inside a compiled call the way the Python loop times it: each row's ``work_ns`` is
its chunk's wall time shared evenly over the chunk's rows (the record's ``loop.work_timing`` says so). A profile
whose criteria judge the work per tick therefore runs on the Python loop.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from rig.controllers.backstepping.kernels import bs_step
from rig.controllers.base import KERNEL_BASELINE, Controller
from rig.controllers.baseline import baseline_step
from rig.core import kernel_cache
from rig.core.contract import U_MAX_V, U_MIN_V
from rig.core.errors import InterlockTrip
from rig.drivers.base import Backend
from rig.plant.kernels import W_MEAS, W_STATE, advance_and_sample
from rig.run.buffers import Buffers
from rig.run.loop import Interlocks, LoopResult, _interlock_trip

#: ticks per compiled call: how often the interpreter gets a word in (Ctrl-C), 13-25 ms of a 2-vCPU machine's time
#: idle; a call's own cost (its 26 arguments) is then under 0.1 % of the chunk
CHUNK_TICKS = 5000

#: how a chunk ended (the first slot of its progress array)
_RAN, _INTERLOCK, _NONFINITE = 0, 1, 2
#: the progress array's slots: how the chunk ended, the tick last read, the rows written so far
_P_END, _P_TICK, _P_ROWS = 0, 1, 2

#: the modules whose kernels (and constants, frozen at compile time) the compiled loop takes in: numba's cache of
#: this module goes when any of them changes (:func:`rig.core.kernel_cache.drop_if_stale`)
DEPENDS_ON = (
    "rig.plant.kernels",
    "rig.plant.params",
    "rig.controllers.baseline",
    "rig.controllers.td",
    "rig.controllers.backstepping.kernels",
    "rig.controllers.backstepping.layout",
    "rig.controllers.base",
    "rig.core.physics",
    "rig.core.constants",
    "rig.core.contract",
)
kernel_cache.drop_if_stale(__name__, DEPENDS_ON)
_stamped = False


@njit(cache=True)
def _chunk(
    k0, k1, u_v, W, P, noise, ext, refs, xl, pmin, pmax, kind, st, pr, centres, nn, diag, n_diag,
    b_tick, b_meas, b_uc, b_u, b_diag, b_truth, prog,
):  # fmt: skip
    """Ticks ``k0 .. k1−1`` with ``u_v`` (V) held since the plant's tick ``prog[_P_TICK]``; returns the last command
    (V, unclamped: for a non-finite one's message). ``prog`` says where it stopped (kept up to date every tick, so
    that an exception out of a kernel leaves it right)."""
    meas = W[W_MEAS, :3]
    X = W[W_STATE]
    i = prog[_P_ROWS]
    u = u_v
    for k in range(k0, k1):
        advance_and_sample(W, P, u_v, k - prog[_P_TICK], noise, ext, k)
        prog[_P_TICK] = k
        y = meas[0]
        pa = meas[1]
        pb = meas[2]
        if not (-xl <= y <= xl and pmin <= pa <= pmax and pmin <= pb <= pmax):
            prog[_P_END] = _INTERLOCK
            return u
        if kind == KERNEL_BASELINE:
            u = baseline_step(st, pr, meas, refs[k], diag)
        else:
            u = bs_step(st, pr, meas, refs[k], centres, nn, diag)
        if not math.isfinite(u):
            prog[_P_END] = _NONFINITE
            return u
        u_v = U_MIN_V if u < U_MIN_V else (U_MAX_V if u > U_MAX_V else u)
        b_tick[i] = k
        b_meas[i] = meas
        b_uc[i] = u
        b_u[i] = u_v
        b_diag[i] = diag[:n_diag]
        b_truth[i] = X
        i += 1
        prog[_P_ROWS] = i
    prog[_P_END] = _RAN
    return u


def run_compiled(
    backend: Backend,
    controller: Controller,
    refs: np.ndarray,
    n_ticks: int,
    period_s: float,
    limits: Interlocks,
    buf: Buffers,
    chunk_ticks: int = CHUNK_TICKS,
) -> LoopResult:
    """Run ticks 0 .. n_ticks−1 in lockstep as :func:`rig.run.loop.run_loop` does, in compiled chunks; never raises
    (errors are in ``result.error``, with the rows up to the last complete tick). The backend must be armed and both
    kernels present (:func:`rig.run.loop.refusal` is None); afterwards both are as the Python loop would leave them."""
    res = LoopResult(engine="compiled", work_timing=f"per chunk of {chunk_ticks} ticks, shared evenly over them")
    plant, ctl = backend.plant_kernel(), controller.kernel()
    assert plant is not None and ctl is not None and buf.truth is not None
    refs = np.ascontiguousarray(refs, dtype=np.float64)
    prog = np.array([_RAN, plant.tick, 0], dtype=np.int64)
    u_v = float(plant.u_v)
    clock = time.perf_counter_ns
    done = 0  # rows whose work is written
    t0 = clock()
    try:
        k = 0
        while k < n_ticks:
            k1 = min(n_ticks, k + chunk_ticks)
            t0 = clock()
            u = _chunk(
                k, k1, u_v, plant.W, plant.P, plant.noise, plant.ext, refs, limits.x_limit_m, limits.p_min_pa,
                limits.p_max_pa, ctl.kind, ctl.st, ctl.pr, ctl.centres, ctl.nn, ctl.diag, ctl.n_diag,
                buf.tick, buf.meas, buf.u_ctrl_v, buf.u_v, buf.diag, buf.truth, prog,
            )  # fmt: skip
            done = _work(buf, done, int(prog[_P_ROWS]), clock() - t0)
            if done:
                u_v = float(buf.u_v[done - 1])
            if prog[_P_END] != _RAN:
                k = int(prog[_P_TICK])
                if prog[_P_END] == _INTERLOCK:
                    m = plant.W[W_MEAS]
                    raise _interlock_trip(float(m[0]), float(m[1]), float(m[2]), k, period_s, limits)
                raise InterlockTrip(
                    f"interlock: non-finite command {u!r} from the controller at t = {k * period_s:.3f} s"
                )
            k = k1
    except BaseException as e:  # noqa: BLE001 - every way out of the loop ends in the safe state
        res.error = e
        rows = int(prog[_P_ROWS])
        _work(buf, done, rows, clock() - t0)  # a kernel that raised, or a signal between two statements here
        # the tick that stopped: the one read without a row, else the one after the last row
        last = int(prog[_P_TICK])
        res.trip_tick = last if rows == 0 or int(buf.tick[rows - 1]) != last else last + 1
        _hand_back(backend, prog, buf, u_v, res, period_s)
        try:
            backend.disarm()
        except BaseException as e2:  # noqa: BLE001
            res.events.append((res.trip_tick * period_s, f"disarm failed after the loop stopped: {e2!r}"))
    else:
        _hand_back(backend, prog, buf, u_v, res, period_s)
    res.rows = int(prog[_P_ROWS])
    _stamp_once()
    return res


def _work(buf: Buffers, done: int, rows: int, took_ns: int) -> int:
    """Write the work of rows [done, rows), a chunk that took ``took_ns``, shared evenly (at least 1 ns: a row is
    finished once its work is non-zero); returns ``rows``."""
    if rows > done:
        buf.work_ns[done:rows] = max(1, took_ns // (rows - done))
    return rows


def _stamp_once() -> None:
    """Note what the compiled loop's cache was compiled with, once a process (:func:`drop_if_stale`)."""
    global _stamped
    if not _stamped:
        kernel_cache.stamp_depends(__name__, DEPENDS_ON)
        _stamped = True


def _hand_back(backend: Backend, prog: np.ndarray, buf: Buffers, u_v: float, res: LoopResult, period_s: float) -> None:
    """The backend takes up the plant's tick and the last command written (never raises: noted as an event)."""
    i = int(prog[_P_ROWS])
    try:
        backend.kernel_ran(int(prog[_P_TICK]), float(buf.u_v[i - 1]) if i else u_v)
    except Exception as e:  # noqa: BLE001 - the rows are safe; the safe command follows
        res.events.append((int(prog[_P_TICK]) * period_s, f"the backend did not take up the loop's state: {e!r}"))


_warm = False


def warm_up_once() -> None:
    """:func:`warm_up`, once a process: before a run's first chunk, so that loading the loop from numba's cache is
    not its first chunk's work."""
    global _warm
    if not _warm:
        warm_up()
        _warm = True


def warm_up() -> None:
    """Compile (or load from cache) the compiled loop for the built-in controllers' kernels."""
    from rig.controllers import controller_class
    from rig.core.contract import SAFE_COMMAND_V
    from rig.drivers.sim import SimBackend
    from rig.plant.params import PlantParams

    for name in ("baseline", "arnnc"):
        cls = controller_class(name)
        c = cls(cls.Params(), 1e-3, None)
        b = SimBackend(PlantParams(), 1e-3, 2, 0, 0.0)
        b.open()
        b.arm()
        pk, ck = b.plant_kernel(), c.kernel()
        assert pk is not None and ck is not None
        n, nd = 2, ck.n_diag
        prog = np.array([_RAN, 0, 0], dtype=np.int64)
        _chunk(
            0, n, SAFE_COMMAND_V, pk.W, pk.P, pk.noise, pk.ext, np.zeros((n, 4)), 1.0, 0.0, 1e7, ck.kind, ck.st,
            ck.pr, ck.centres, ck.nn, ck.diag, nd, np.zeros(n, np.int64), np.zeros((n, 3)), np.zeros(n), np.zeros(n),
            np.zeros((n, nd)), np.zeros((n, 9)), prog,
        )  # fmt: skip
        b.close()
    _stamp_once()
