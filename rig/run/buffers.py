"""Per-tick storage of a run and the record's columns built from it.

The loop copies one row per tick into :class:`Buffers`, preallocated before it starts (nothing allocates inside a
tick). :func:`signal_columns` turns rows into the named columns of ``signals.parquet`` and ``timing.parquet``; the
telemetry sender and the journal read the same buffers from another process while the loop runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from rig.core.contract import MEASUREMENT_NAMES, REF_COLUMNS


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
    shm: shared_memory.SharedMemory | None = None

    @staticmethod
    def _layout(n: int, n_diag: int, n_truth: int):
        return (
            ("tick", (n,), np.int64),
            ("meas", (n, 3), np.float64),
            ("u_ctrl_v", (n,), np.float64),
            ("u_v", (n,), np.float64),
            ("diag", (n, n_diag), np.float64),
            ("truth", (n, n_truth), np.float64),
            ("late_ns", (n,), np.int64),
            ("work_ns", (n,), np.int64),
        )

    @classmethod
    def _carve(cls, buf, n, n_diag, n_truth, shm=None) -> Buffers:
        arrays: dict[str, Any] = {}
        off = 0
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
    def allocate(cls, n: int, n_diag: int, n_truth: int, shared: bool = False) -> Buffers:
        size = max(1, cls.nbytes(n, n_diag, n_truth))
        if shared:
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
    def attach(cls, name: str, n: int, n_diag: int, n_truth: int) -> Buffers:
        """The buffers another process allocated with ``shared=True`` (read them; never write)."""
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


def signal_columns(
    buf: Buffers,
    a: int,
    b: int,
    period_s: float,
    refs: np.ndarray,
    dist: np.ndarray,
    diag_names,
    truth_names,
    load: np.ndarray | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Named per-tick signals of rows [a, b) (what signals.parquet holds) and their timing (timing.parquet).

    ``load`` (ticks, 2): the profile's load force and spring stiffness per tick, recorded as ``load_force_n`` and
    ``load_stiffness_n_m`` (the load on the piston is load_force_n − load_stiffness_n_m·x); None: no such columns."""
    ticks = buf.tick[a:b].copy()
    cols: dict[str, np.ndarray] = {"tick": ticks, "t_s": ticks * period_s}
    r = refs[ticks]
    for j, name in enumerate(REF_COLUMNS):
        cols[name] = r[:, j].copy()
    for j, name in enumerate(MEASUREMENT_NAMES):
        cols[name] = buf.meas[a:b, j].copy()
    cols["dist_x_m"] = dist[ticks]
    if load is not None:
        cols["load_force_n"] = load[ticks, 0]
        cols["load_stiffness_n_m"] = load[ticks, 1]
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
