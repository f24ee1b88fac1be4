"""Recordings for ``rig identify``: a run's command and measured signals, checked, split into segments and
smoothed for their start states (docs/identification.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.signal import savgol_filter

from rig.core.errors import InputError
from rig.identify.params import SIGNAL_COLUMNS, SIGNALS, START_SPEED_MPS
from rig.plant import resim
from rig.plant.params import PlantParams, preset_overrides
from rig.record import files as records


@dataclass
class Recording:
    """One recorded run, checked and prepared for re-simulation."""

    name: str
    path: Path
    record: dict | None
    period_s: float
    u_v: np.ndarray  # (n,) command applied from each tick to the next
    y: np.ndarray  # (n, 3) measured x (m), pa, pb (Pa); pressures NaN when not used
    load: np.ndarray  # (n, 2) load force (N), spring stiffness (N/m)
    payload_kg: float
    signals: tuple[str, ...]  # which of x, pa, pb enter the residuals
    quiet_x: bool = False  # the recording's profile declares a noise-free, unquantised position sensor
    quiet_p: bool = False  # ... and noise-free, unquantised pressure sensors
    smooth_ms: tuple[float, float] = (0.0, 0.0)  # the windows prepare() used (position, pressures)
    starts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    init: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # x, v, pa, pb at each segment start
    seg_of_row: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def n(self) -> int:
        return len(self.u_v)

    @property
    def uses_pressure(self) -> bool:
        return "pa" in self.signals

    @property
    def duration_s(self) -> float:
        """From the first tick to the last (s); 0 without ticks."""
        return max(self.n - 1, 0) * self.period_s


def _bad(path: Path, msg: str) -> InputError:
    return InputError(f"{path}: {msg}")


def load_recording(run_dir: Path, signals: tuple[str, ...] | None = None) -> Recording:
    """Read and check a run directory; raises InputError (one line) for a recording identification cannot use."""
    run_dir = Path(run_dir)
    table, sig_path = _signals_table(run_dir)
    cols = set(table.column_names)
    ticks = table.column("tick").to_numpy()
    record = _record(run_dir)
    period = _period(run_dir, record, table, ticks)
    have_p = "y_pa_pa" in cols and "y_pb_pa" in cols
    if signals is None:
        signals = SIGNALS if have_p else ("x",)
    elif ("pa" in signals or "pb" in signals) and not have_p:
        raise _bad(sig_path, "no y_pa_pa / y_pb_pa columns: use --signals x for a position-only recording")
    n = len(ticks)
    y = np.full((n, 3), np.nan)
    for j, s in enumerate(SIGNALS):
        if s == "x" or (have_p and s in signals):
            y[:, j] = table.column(SIGNAL_COLUMNS[s]).to_numpy().astype(np.float64)
    u = table.column("u_v").to_numpy().astype(np.float64)
    for name, arr in (("u_v", u), ("y_x_m", y[:, 0])):
        bad = np.flatnonzero(~np.isfinite(arr))
        if len(bad):
            raise _bad(sig_path, f"{name}: non-finite value at tick {ticks[bad[0]]}")
    load = np.zeros((n, 2))
    for j, c in enumerate(("load_force_n", "load_stiffness_n_m")):
        if c in cols:
            load[:, j] = table.column(c).to_numpy()
    plant = ((((record or {}).get("profile") or {}).get("loaded") or {}).get("plant")) or {}
    quiet_x, quiet_p = _quiet_sensors(plant)
    payload = float(plant.get("payload_kg", 0.0))
    return Recording(run_dir.name, run_dir, record, period, u, y, load, payload, tuple(signals), quiet_x, quiet_p)


def _signals_table(run_dir: Path) -> tuple[pa.Table, Path]:
    """The run's signals with the columns identification needs, every tick present; raises InputError."""
    sig_path = run_dir / records.SIGNALS_FILE
    if not run_dir.is_dir():
        raise _bad(run_dir, "no such run directory")
    if not sig_path.is_file():
        raise _bad(run_dir, f"no {records.SIGNALS_FILE} (not a run directory, or the run wrote no signals)")
    try:
        table = pq.read_table(sig_path)
    except (pa.ArrowException, OSError) as e:
        raise _bad(sig_path, f"cannot read it: {' '.join(str(e).split())}") from None
    for c in ("tick", "u_v", "y_x_m"):
        if c not in table.column_names:
            what = "the recorded valve command" if c == "u_v" else "the measured position" if c == "y_x_m" else "ticks"
            raise _bad(sig_path, f"no {c} column ({what}): identification needs tick, u_v and y_x_m")
    ticks = table.column("tick").to_numpy()
    gaps: np.ndarray | list[int] = np.flatnonzero(np.diff(ticks) != 1) if len(ticks) >= 2 else []
    if len(gaps):
        i = int(gaps[0])
        raise _bad(
            sig_path,
            f"tick: gap after tick {ticks[i]} (next {ticks[i + 1]}); re-simulation needs every tick "
            "(a --realtime run that missed ticks: record it again in lockstep or without misses)",
        )
    return table, sig_path


def _record(run_dir: Path) -> dict | None:
    """The run's record.json, None when it has none; raises InputError for one that cannot be read."""
    rec_path = run_dir / records.RECORD_FILE
    if not rec_path.is_file():
        return None
    try:
        return records.read_record(run_dir)
    except (OSError, ValueError) as e:
        raise _bad(rec_path, f"not a readable record ({e})") from None


def _period(run_dir: Path, record: dict | None, table: pa.Table, ticks: np.ndarray) -> float:
    """The control period (s): the record's profile's, else the median step of t_s; raises InputError."""
    period = None
    if record:
        period = ((record.get("profile") or {}).get("loaded") or {}).get("period_s")
    if period is None and "t_s" in table.column_names and len(ticks) >= 2:
        period = float(np.median(np.diff(table.column("t_s").to_numpy())))
    if not period or period <= 0:
        raise _bad(run_dir, "no period: neither record.json nor a t_s column gives the control period")
    return float(period)


def _quiet_sensors(plant: dict) -> tuple[bool, bool]:
    """Whether the recording's profile declares a noise-free, unquantised position sensor, and pressure sensors."""
    if not plant:
        return False, False
    try:
        declared = PlantParams(**{**preset_overrides(plant.get("preset", "faithful")), **(plant.get("params") or {})})
    except (KeyError, ValueError, TypeError):
        return False, False  # a record from another version: assume real sensors
    return (
        declared.x_noise_m == 0 and declared.x_quant_m == 0,
        declared.p_noise_pa == 0 and declared.p_quant_pa == 0,
    )


def segment_starts(v_mps: np.ndarray, L: int, min_speed_mps: float) -> list[int]:
    """Segment boundaries about ``L`` ticks apart, each placed where the piston moves fastest.

    A segment started while the piston crawls is hypersensitive to its start state: the velocity estimated from a
    quantised position is poor at a few mm/s, and a small error of it, or of a pressure, shifts the break-away —
    which would bias the friction estimates. Started in fast motion, the same errors decay within milliseconds. So
    each boundary is the fastest tick between L/2 and 3L/2 after the previous one; if the piston is slower than
    ``min_speed_mps`` throughout, the segment grows until it is not (across a dwell or a slow reversal)."""
    n = len(v_mps)
    speed = np.abs(v_mps)
    starts = [0]
    while True:
        a = starts[-1] + max(1, L // 2)
        b = min(starts[-1] + (3 * L) // 2, n - 1 - max(1, L // 2))
        if b <= a:
            break
        i = a + int(np.argmax(speed[a : b + 1]))
        if speed[i] < min_speed_mps:
            fast = np.flatnonzero(speed[b + 1 : n - 1 - max(1, L // 2)] >= min_speed_mps)
            if not len(fast):
                break
            j = b + 1 + int(fast[0])
            hi = min(j + L // 2, n - 1 - max(1, L // 2))
            i = j + int(np.argmax(speed[j : hi + 1]))
        starts.append(i)
    return starts


#: Savitzky-Golay windows for the segments' start states: wide enough to average the sensors' noise and the
#: potentiometer's quantisation, short against the motion; a recording that declares noise-free sensors gets the
#: narrow one (smoothing then only adds lag)
SMOOTH_MS = 50.0
SMOOTH_QUIET_MS = 5.0


def prepare(rec: Recording, segment_s: float, smooth_ms: float | None = None, p_smooth_ms: float | None = None) -> None:
    """Cut the recording into segments and estimate each segment's start state from the measurements.

    Position and velocity at a start: a Savitzky–Golay fit (cubic, ``smooth_ms`` wide) of the measured position,
    its value and its slope; the pressures likewise (``p_smooth_ms``; the sensors' offsets are removed when the
    residuals are evaluated). None: :data:`SMOOTH_MS`, or :data:`SMOOTH_QUIET_MS` when the recording's profile
    declares those sensors noise-free. Raises InputError if the recording is too short for two segments."""
    if smooth_ms is None:
        smooth_ms = SMOOTH_QUIET_MS if rec.quiet_x else SMOOTH_MS
    if p_smooth_ms is None:
        p_smooth_ms = SMOOTH_QUIET_MS if rec.quiet_p else SMOOTH_MS
    rec.smooth_ms = (smooth_ms, p_smooth_ms)
    L = max(4, int(round(segment_s / rec.period_s)))
    if rec.n - 1 < 2 * L:
        raise _bad(
            rec.path,
            ("no ticks: the run ended before its first tick" if rec.n == 0 else f"too short: {rec.duration_s:.3g} s")
            + f"; identification needs at least two segments of {segment_s:g} s "
            f"({2 * segment_s:g} s)",
        )
    w = max(5, 2 * int(round(smooth_ms / 1e3 / rec.period_s / 2)) + 1)
    w = min(w, rec.n if rec.n % 2 else rec.n - 1)
    x_s = savgol_filter(rec.y[:, 0], w, 3, mode="interp")
    v_s = savgol_filter(rec.y[:, 0], w, 3, deriv=1, delta=rec.period_s, mode="interp")
    starts = segment_starts(v_s, L, START_SPEED_MPS)
    starts.append(rec.n - 1)
    rec.starts = np.array(starts, dtype=np.int64)
    init = np.zeros((len(starts) - 1, 4))
    s0 = rec.starts[:-1]
    init[:, resim.R_X] = x_s[s0]
    init[:, resim.R_V] = v_s[s0]
    if rec.uses_pressure:
        # the pressures far less: they move within milliseconds (the valve), and a lagging start pressure biases
        # the fit more than the sensor's noise does
        wp = max(5, 2 * int(round(p_smooth_ms / 1e3 / rec.period_s / 2)) + 1)
        init[:, resim.R_PA] = savgol_filter(rec.y[:, 1], wp, 3, mode="interp")[s0]
        init[:, resim.R_PB] = savgol_filter(rec.y[:, 2], wp, 3, mode="interp")[s0]
    rec.init = init
    seg = np.zeros(rec.n, dtype=np.int64)
    for s in range(len(starts) - 1):
        seg[starts[s] + 1 : starts[s + 1] + 1] = s
    rec.seg_of_row = seg
