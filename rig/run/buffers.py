"""Per-tick storage of a run and the record's columns built from it.

The loop copies one row per tick into :class:`Buffers`, preallocated before it starts (nothing allocates inside a
tick); their shape follows the run's :class:`~rig.run.layout.SignalLayout`, which turns rows into the named columns
of ``signals.parquet`` and ``timing.parquet``. The telemetry sender and the journal read the same buffers from
another process while the loop runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from rig.drivers.base import IO_INSTANT_NAMES, LIVE_COUNTERS
from rig.run.layout import SignalLayout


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
    #: a real-time run's: when each tick started, and its I/O instants (the backend's ``io_ns``), on the loop's
    #: clock (ns; −1: none); zero in lockstep
    start_ns: np.ndarray
    io_ns: np.ndarray
    #: the backend's live counters (:meth:`rig.drivers.base.Backend.bind_live_counters`), read by the live readout
    counters: np.ndarray
    shm: shared_memory.SharedMemory | None = None

    @staticmethod
    def _arrays(n: int, n_diag: int, n_truth: int):
        return (
            ("tick", (n,), np.int64),
            ("meas", (n, 3), np.float64),
            ("u_ctrl_v", (n,), np.float64),
            ("u_v", (n,), np.float64),
            ("diag", (n, n_diag), np.float64),
            ("truth", (n, n_truth), np.float64),
            ("late_ns", (n,), np.int64),
            ("work_ns", (n,), np.int64),
            ("start_ns", (n,), np.int64),
            ("io_ns", (n, len(IO_INSTANT_NAMES)), np.int64),
            ("counters", (LIVE_COUNTERS,), np.int64),
        )

    @staticmethod
    def _shape(layout: SignalLayout) -> tuple[int, int, int]:
        """Rows, diagnostics and truth columns of a run's buffers."""
        return layout.n_ticks, len(layout.diagnostic_names), len(layout.truth_names)

    @classmethod
    def _carve(cls, buf, n, n_diag, n_truth, shm=None) -> Buffers:
        arrays: dict[str, Any] = {}
        off = 0
        for name, shape, dt in cls._arrays(n, n_diag, n_truth):
            size = int(np.prod(shape)) * np.dtype(dt).itemsize
            arrays[name] = np.ndarray(shape, dtype=dt, buffer=buf, offset=off) if size or name != "truth" else None
            off += size
        if not n_truth:
            arrays["truth"] = None
        return cls(**arrays, shm=shm)

    @classmethod
    def nbytes(cls, layout: SignalLayout) -> int:
        """Bytes the buffers of a run of this layout take."""
        return sum(int(np.prod(s)) * np.dtype(d).itemsize for _, s, d in cls._arrays(*cls._shape(layout)))

    @classmethod
    def allocate(cls, layout: SignalLayout, shared: bool = False) -> Buffers:
        """Zeroed buffers for every tick of the run; ``shared``: in shared memory, for another process to read."""
        n, n_diag, n_truth = cls._shape(layout)
        size = max(1, cls.nbytes(layout))
        if shared:
            shm = shared_memory.SharedMemory(create=True, size=size)
            b = cls._carve(shm.buf, n, n_diag, n_truth, shm)
        else:
            b = cls._carve(bytearray(size), n, n_diag, n_truth)
        # touch every page now so the first pass through the loop does not fault them in
        for a in (b.tick, b.meas, b.u_ctrl_v, b.u_v, b.diag, b.truth, b.late_ns, b.work_ns, b.start_ns, b.io_ns,
                  b.counters):  # fmt: skip
            if a is not None:
                a.fill(0)
        return b

    @classmethod
    def attach(cls, name: str, layout: SignalLayout) -> Buffers:
        """The buffers another process allocated with ``shared=True`` (read them; never write)."""
        shm = shared_memory.SharedMemory(name=name)
        return cls._carve(shm.buf, *cls._shape(layout), shm)

    @property
    def shared_name(self) -> str:
        """The name of the shared-memory block (for :meth:`attach` in another process)."""
        assert self.shm is not None, "buffers allocated with shared=False"
        return self.shm.name

    def prefault(self, page_bytes: int = 4096) -> None:
        """Touch (write) one byte of every page of the loop's rows before the loop: locked on fault
        (mlockall MCL_ONFAULT), they then take no page fault inside a tick. Each byte is written back unchanged
        (rows are not written yet; the live counters, which the backend updates, are left alone)."""
        for name in ("tick", "meas", "u_ctrl_v", "u_v", "diag", "truth", "late_ns", "work_ns", "start_ns", "io_ns"):
            a = getattr(self, name)
            if a is not None and a.size and a.flags.c_contiguous:
                b = a.reshape(-1).view(np.uint8)[::page_bytes]
                np.bitwise_or(b, 0, out=b)

    def finished_rows(self, start: int = 0) -> int:
        """Rows finished so far (for a reader in another process)."""
        w = self.work_ns[start:]
        zero = np.flatnonzero(w == 0)
        return start + (int(zero[0]) if len(zero) else len(w))

    def release(self, unlink: bool = False) -> None:
        """Drop the arrays and close (and, for the owner, unlink) the shared block."""
        if self.shm is None:
            return
        for name in ("tick", "meas", "u_ctrl_v", "u_v", "diag", "truth", "late_ns", "work_ns", "start_ns", "io_ns",
                     "counters"):  # fmt: skip
            setattr(self, name, None)
        self.shm.close()
        if unlink:
            self.shm.unlink()
        self.shm = None
