"""A finished run's directory as the after-the-run commands read it (``rig show``, ``plot``, ``compare``, ``export``).

:func:`open_run` checks that a directory holds a run record and reads it once; the signals are read on demand.
Everything a figure or a comparison needs that the record only implies — the metric window, the disturbance
intervals, the events with a time, the unit of each signal — is worked out here, in one place.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from rig.core.errors import InputError
from rig.record import files as records
from rig.record.schema import Outcome, RunRecord


@dataclass(frozen=True)
class Interval:
    start_s: float
    end_s: float
    label: str


@dataclass(frozen=True)
class Marker:
    t_s: float
    state: str
    message: str


@dataclass
class RunDir:
    """One run directory: its record (read once, typed), the record as the file holds it, and its files."""

    path: Path
    record: RunRecord
    #: record.json as read (``rig show --json`` and the exports carry it unchanged)
    raw: dict[str, Any]
    _signals: dict[str, np.ndarray] | None = field(default=None, repr=False)

    # identity ----------------------------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.path.name

    @property
    def profile_name(self) -> str:
        return self.record.profile_name

    @property
    def controller_name(self) -> str:
        return self.record.controller_name

    @property
    def backend_name(self) -> str:
        return self.record.backend_name

    @property
    def outcome(self) -> Outcome:
        return self.record.outcome

    @property
    def label(self) -> str:
        """``profile × controller (seed N)`` — how figures and tables name a run."""
        seed = self.record.seed
        return f"{self.profile_name} × {self.controller_name}" + (f" (seed {seed})" if seed is not None else "")

    @property
    def loaded_profile(self) -> dict[str, Any]:
        return self.record.loaded_profile

    # files -------------------------------------------------------------------------------------------------------
    def artifacts(self) -> list[tuple[str, int | None]]:
        """Every file the record lists, with its size in bytes (None: listed but missing), then any file in the
        directory the record does not list."""
        listed = self.record.artifacts
        out: list[tuple[str, int | None]] = []
        for a in listed:
            p = self.path / a
            out.append((a, p.stat().st_size if p.is_file() else None))
        for p in sorted(self.path.iterdir()):
            if p.is_file() and p.name not in listed and not p.name.startswith("."):
                out.append((p.name, p.stat().st_size))
        return out

    def has_signals(self) -> bool:
        """Whether the run has signals to draw: a readable ``signals.parquet`` with at least one tick (a run that
        ended at tick 0 has an empty one)."""
        path = self.path / records.SIGNALS_FILE
        if not path.is_file():
            return False
        if self._signals is not None:
            return len(next(iter(self._signals.values()), ())) > 0
        try:
            return pq.ParquetFile(path).metadata.num_rows > 0
        except Exception:  # noqa: BLE001 - a damaged file has nothing to draw (signals() says why)
            return False

    def signals(self, columns: list[str] | None = None) -> dict[str, np.ndarray]:
        """The columns of ``signals.parquet`` (all by default); raises InputError if there is none."""
        path = self.path / records.SIGNALS_FILE
        if not path.is_file():
            raise InputError(f"{self.path}: no {records.SIGNALS_FILE} ({self._why_no_signals()})"[:500])
        if self._signals is None:
            try:
                table = pq.read_table(path)
            except Exception as e:  # noqa: BLE001 - pyarrow raises assorted types on a damaged file
                raise InputError(f"{path}: not a readable Parquet file ({' '.join(str(e).split())[:160]})") from None
            self._signals = {k: table.column(k).to_numpy() for k in table.column_names}
        if columns is None:
            return dict(self._signals)
        missing = [c for c in columns if c not in self._signals]
        if missing:
            raise InputError(f"{path}: no column {missing[0]!r}; the columns are: {', '.join(self._signals)}"[:400])
        return {c: self._signals[c] for c in columns}

    def _why_no_signals(self) -> str:
        """Why a run directory has no signals file, from its record, and what gets them back."""
        if self.outcome == Outcome.RUNNING:
            return "the run is still going, or its process died: rig recover completes it from its journal"
        ticks = self.record.loop.get("ticks")
        journal = (self.path / records.JOURNAL_FILE).is_file()
        if isinstance(ticks, int) and ticks > 0:
            why = f"the record counts {ticks} ticks, but the file was not written: {self.record.outcome_reason}"
            if journal:
                return f"its journal holds the rows: rig recover {self.path} writes them; {why}"
            return why
        if journal:
            return f"its journal holds rows: rig recover {self.path} writes them"
        return f"the run ended {self.outcome} before its first tick: {self.record.outcome_reason}"

    def timing(self) -> dict[str, np.ndarray] | None:
        path = self.path / records.TIMING_FILE
        if not path.is_file():
            return None
        table = pq.read_table(path)
        return {k: table.column(k).to_numpy() for k in table.column_names}

    # what figures shade and mark -----------------------------------------------------------------------------------
    def metric_window(self) -> Interval | None:
        """The metric window (the last ``metrics.window_s`` of the run), or None if the record does not say."""
        prof = self.loaded_profile
        try:
            duration = float(prof["duration_s"])
            window = float((prof.get("metrics") or {}).get("window_s", 12.0))
        except (KeyError, TypeError, ValueError):
            return None
        if not (math.isfinite(duration) and math.isfinite(window)):
            return None
        return Interval(max(0.0, duration - window), duration, f"metric window (last {window:g} s)")

    def disturbance_intervals(self) -> list[Interval]:
        out = []
        for d in self.loaded_profile.get("disturbances") or []:
            try:
                kind = str(d.get("kind", "disturbance")).replace("_", " ")
                out.append(Interval(float(d["start_s"]), float(d["end_s"]), kind))
            except (AttributeError, KeyError, TypeError, ValueError):
                continue
        return out

    def markers(self) -> list[Marker]:
        """Events with a time that a reader should see on a figure: trips, faults, aborts (not the routine ones)."""
        out = []
        for ev in self.record.events:
            if ev.t_s is None:
                continue
            state, msg = ev.state, ev.message
            if state == "fault" or (state == "safe-stop" and not msg.startswith("loop finished")):
                if state == "fault" and msg.startswith("outcome "):
                    continue  # the outcome line repeats the fault's message
                out.append(Marker(float(ev.t_s), state, msg))
        return out

    def stroke_m(self) -> float:
        """The cylinder's stroke: the plant's (sim, emulator), else the profile's plant parameters, else 0.2 m."""
        plant = self.record.backend.get("plant")
        for source in (plant, (self.loaded_profile.get("plant") or {}).get("params")):
            if isinstance(source, dict) and isinstance(source.get("stroke_m"), (int, float)):
                return float(source["stroke_m"])
        return 0.2


def end_stop_intervals(t_s: np.ndarray, x_m: np.ndarray, stroke_m: float, margin_m: float = 2e-4) -> list[Interval]:
    """Where the piston is within ``margin_m`` of an end stop (±stroke/2): spans of contact."""
    if len(t_s) == 0:
        return []
    half = stroke_m / 2.0
    out = []
    for sign, name in ((1, "top"), (-1, "bottom")):
        on = sign * x_m >= half - margin_m
        if not on.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(np.int8), [0]))))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            out.append(Interval(float(t_s[a]), float(t_s[b - 1]), f"{name} end stop"))
    return sorted(out, key=lambda i: i.start_s)


def open_run(path: str | Path) -> RunDir:
    """A run directory (or its ``record.json``), its record read and checked; raises InputError otherwise."""
    p = Path(path)
    if p.name == records.RECORD_FILE and p.is_file():
        p = p.parent
    if not p.exists():
        raise InputError(f"{p}: no such run directory")
    if not p.is_dir():
        raise InputError(f"{p}: not a run directory (give the directory that holds record.json)")
    raw = records.read_record(p, need=("outcome",))
    return RunDir(p, RunRecord.from_json_dict(raw, p / records.RECORD_FILE), raw)


def read_run_record(run_dir: Path) -> RunRecord:
    """The record of a run directory, checked (:meth:`RunRecord.from_json_dict`); raises InputError (one line) if
    there is none, it cannot be read, or a section is not what this rig writes."""
    raw = records.read_record(run_dir, need=("outcome",))
    return RunRecord.from_json_dict(raw, Path(run_dir) / records.RECORD_FILE)


def flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts as ``a.b.c`` keys (lists by index) — for diffs of profiles and parameters."""
    out: dict[str, Any] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(obj, list) and obj and all(isinstance(v, (dict, list)) for v in obj):
        for i, v in enumerate(obj):
            out.update(flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = obj
    return out


_IDENT = re.compile(r"[^A-Za-z0-9_]")


def matlab_name(name: str) -> str:
    """A valid MATLAB variable or field name (letters first, ≤ 63 characters)."""
    n = _IDENT.sub("_", name)
    if not n or not n[0].isalpha():
        n = "v_" + n
    return n[:63]
