"""The layout of a run's signals: which columns ``signals.parquet`` holds, and what is needed to build them.

One :class:`SignalLayout` is built by the plan (:func:`rig.run.plan.plan_run`) and passed whole to everything that
turns the loop's buffers into named columns: the supervisor at the end of the run, the writers, and the journal and
telemetry processes (which get it as plain data, :meth:`SignalLayout.to_plain`). The units of a column are in its
name (``y_pa_pa``: Pa); :func:`rig.record.units.unit_of` reads them back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rig.core.contract import MEASUREMENT_NAMES, REF_COLUMNS

if TYPE_CHECKING:
    from rig.run.buffers import Buffers

#: the columns of ``timing.parquet``: the tick, how late it started and how long its work took (µs)
TIMING_NAMES = ("tick", "late_us", "work_us")
#: and a real-time run's (:attr:`SignalLayout.io_instants`): when the tick started after the first one did, and
#: its I/O instants after its start (µs; NaN: none that tick): SYNC sent, the sample received, the command sent
IO_TIMING_NAMES = ("start_us", "sync_tx_us", "sensor_rx_us", "cmd_tx_us")
#: the load columns, when the profile applies load forces: force (N) and spring stiffness (N/m) per tick
LOAD_NAMES = ("load_force_n", "load_stiffness_n_m")


@dataclass(frozen=True, eq=False)
class SignalLayout:
    """What turns the loop's per-tick buffers into the named columns of a run's record.

    ``refs`` (n_ticks, 4): the reference (x m, v m/s, a m/s², j m/s³) at every tick; ``dist_x_m`` (n_ticks,): the
    sensor disturbance of every tick (m); ``load`` (n_ticks, 2) or None: the load force (N) and spring stiffness
    (N/m) of every tick; ``diagnostic_names``: the controller's diagnostics (recorded as ``ctrl_<name>``);
    ``truth_names``: the true plant state a simulated backend knows (``true_*``; empty on hardware).
    """

    period_s: float
    refs: np.ndarray
    dist_x_m: np.ndarray
    diagnostic_names: tuple[str, ...]
    truth_names: tuple[str, ...] = ()
    load: np.ndarray | None = None
    #: a real-time run's: ``timing.parquet`` has the ticks' starts and I/O instants (:data:`IO_TIMING_NAMES`)
    io_instants: bool = False

    @property
    def n_ticks(self) -> int:
        return len(self.refs)

    @property
    def names(self) -> tuple[str, ...]:
        """The columns of ``signals.parquet``, in order (all float64 but ``tick``, int64)."""
        truth = self.truth_names + (("true_s1_mm",) if "true_x_m" in self.truth_names else ())
        return (
            "tick",
            "t_s",
            *REF_COLUMNS,
            *MEASUREMENT_NAMES,
            "dist_x_m",
            *(LOAD_NAMES if self.load is not None else ()),
            "s1_mm",
            "u_v",
            "u_ctrl_v",
            *truth,
            *(f"ctrl_{n}" for n in self.diagnostic_names),
        )

    def dtype(self, column: str) -> np.dtype:
        """The dtype of a column of :attr:`names`."""
        return np.dtype(np.int64 if column == "tick" else np.float64)

    def columns(self, buf: Buffers, a: int, b: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Named per-tick signals of rows [a, b) (what signals.parquet holds) and their timing (timing.parquet).

        The load on the piston is load_force_n − load_stiffness_n_m·x."""
        ticks = buf.tick[a:b].copy()
        cols: dict[str, np.ndarray] = {"tick": ticks, "t_s": ticks * self.period_s}
        r = self.refs[ticks]
        for j, name in enumerate(REF_COLUMNS):
            cols[name] = r[:, j].copy()
        for j, name in enumerate(MEASUREMENT_NAMES):
            cols[name] = buf.meas[a:b, j].copy()
        cols["dist_x_m"] = self.dist_x_m[ticks]
        if self.load is not None:
            cols["load_force_n"] = self.load[ticks, 0]
            cols["load_stiffness_n_m"] = self.load[ticks, 1]
        cols["s1_mm"] = (cols["y_x_m"] - cols["ref_x_m"]) * 1e3
        cols["u_v"] = buf.u_v[a:b].copy()
        cols["u_ctrl_v"] = buf.u_ctrl_v[a:b].copy()
        if buf.truth is not None:
            for j, name in enumerate(self.truth_names):
                cols[name] = buf.truth[a:b, j].copy()
            if "true_x_m" in cols:
                cols["true_s1_mm"] = (cols["true_x_m"] - cols["ref_x_m"]) * 1e3
        for j, name in enumerate(self.diagnostic_names):
            cols[f"ctrl_{name}"] = buf.diag[a:b, j].copy()
        timing = {"tick": ticks, "late_us": buf.late_ns[a:b] / 1e3, "work_us": buf.work_ns[a:b] / 1e3}
        if self.io_instants:
            start = buf.start_ns[a:b]
            timing["start_us"] = (start - buf.start_ns[0]) / 1e3
            io = buf.io_ns[a:b]
            for j, name in enumerate(IO_TIMING_NAMES[1:]):
                timing[name] = np.where(io[:, j] >= 0, (io[:, j] - start) / 1e3, np.nan)
        return cols, timing

    def to_plain(self) -> dict[str, Any]:
        """The layout as plain data (numbers, tuples of names, arrays) for a child process; :meth:`from_plain`."""
        return {
            "period_s": float(self.period_s),
            "refs": self.refs,
            "dist_x_m": self.dist_x_m,
            "diagnostic_names": tuple(self.diagnostic_names),
            "truth_names": tuple(self.truth_names),
            "load": self.load,
            "io_instants": self.io_instants,
        }

    @classmethod
    def from_plain(cls, data: dict[str, Any]) -> SignalLayout:
        """The layout :meth:`to_plain` gave."""
        return cls(
            period_s=float(data["period_s"]),
            refs=data["refs"],
            dist_x_m=data["dist_x_m"],
            diagnostic_names=tuple(data["diagnostic_names"]),
            truth_names=tuple(data["truth_names"]),
            load=data["load"],
            io_instants=bool(data.get("io_instants", False)),
        )
