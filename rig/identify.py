"""``rig identify``: fit the simulated plant's parameters to recorded runs (output error, multiple shooting).

Each recording's ``signals.parquet`` gives the command ``u_v`` and the measured ``y_x_m`` (and, when recorded,
``y_pa_pa``, ``y_pb_pa``) at every tick. The truth kernels re-simulate the recording driven by its command
(:func:`rig.drivers.resim.simulate_segments`), in short segments each started from the measured state, and
``scipy.optimize.least_squares`` adjusts the chosen :class:`~rig.drivers.plant_params.PlantParams` fields (within
their own validation bounds) to minimise the residuals of position and pressures, each weighted by its declared
sensor noise. The pressure sensors' offsets are fitted too, one pair per recording (nuisance parameters: no real
sensor reads zero at zero). Standard errors come from the Jacobian at the solution; a parameter the data cannot
determine is reported as such and left out of the fitted overlay.

docs/identification.md has the method, the choices and what the figures mean.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import annotated_types as at
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from rig import records
from rig.drivers import plant as K
from rig.drivers import resim
from rig.drivers.plant_params import PlantParams, pack, preset_overrides
from rig.errors import InputError, ProfileError
from rig.profile import PlantOverlay, load_profile, profile_from_data

#: the default group: friction per direction, viscous friction, dead volumes, valve null, overlap, A_max, spool
#: bandwidth and wall heat transfer
DEFAULT_PARAMS = (
    "fc_ext_n",
    "fc_ret_n",
    "fs_ext_n",
    "fs_ret_n",
    "sigma2_ns_m",
    "v0a_m3",
    "v0b_m3",
    "u_null_v",
    "overlap",
    "amax_m2",
    "spool_hz",
    "heat_transfer_w_m2k",
)
#: fields that are not plant physics (sensors, integration, initial conditions, the test case's payload)
NOT_FITTABLE = (
    "payload_kg",
    "x_quant_m",
    "x_noise_m",
    "p_quant_pa",
    "p_noise_pa",
    "p_offset_max_pa",
    "h_sim_s",
    "x0_m",
    "pb0_over_ps",
)
#: the scale of a parameter whose value says nothing of its resolution (the null sits near 5 V; an offset is 0)
TYPICAL_SCALE = {
    "u_null_v": 0.05,
    "overlap": 0.03,
    "mass_variation_per_m": 1.0,
    "friction_p_coeff_per_bar": 0.05,
    "alk_m2": 1e-7,
    "heat_transfer_w_m2k": 30.0,
}
OFFSET_SCALE_PA = 1000.0
OFFSET_BOUND_PA = 5e4
#: segments start only where the piston moves at least this fast (see segment_starts)
START_SPEED_MPS = 0.02
#: a parameter whose standard error exceeds this fraction of its scale is reported as not determined
UNDETERMINED_REL_SE = 0.5
#: singular values below this fraction of the largest (scaled Jacobian) are a rank deficiency
RCOND = 1e-9
SIGNALS = ("x", "pa", "pb")
_COLUMNS = {"x": "y_x_m", "pa": "y_pa_pa", "pb": "y_pb_pa"}

Say = Callable[[str], None]


def _stderr(msg: str) -> None:
    print(f"rig identify: {msg}", file=sys.stderr, flush=True)


def fittable_params() -> list[str]:
    """PlantParams fields ``--params`` may name."""
    return [n for n, f in PlantParams.model_fields.items() if n not in NOT_FITTABLE and f.annotation is float]


def field_bounds(name: str, exclusive_step: float = 1e-9) -> tuple[float, float]:
    """The field's own validation bounds; an exclusive bound is moved inwards by ``exclusive_step`` relative to it
    (or, for a bound of 0, to the field's default value)."""
    lo, hi = -math.inf, math.inf
    f = PlantParams.model_fields[name]
    ref = abs(float(f.default)) if isinstance(f.default, (int, float)) and f.default else 1.0
    for m in f.metadata:
        if isinstance(m, at.Ge):
            lo = float(m.ge)
        elif isinstance(m, at.Gt):
            lo = float(m.gt) + exclusive_step * (abs(float(m.gt)) or ref)
        elif isinstance(m, at.Le):
            hi = float(m.le)
        elif isinstance(m, at.Lt):
            hi = float(m.lt) - exclusive_step * (abs(float(m.lt)) or ref)
    return lo, hi


def parse_params(text: str | None) -> list[str]:
    """``--params a,b,c`` (or the default group); raises InputError naming a field that cannot be fitted."""
    if not text or text.strip() == "default":
        return list(DEFAULT_PARAMS)
    names = [t.strip() for t in text.split(",") if t.strip()]
    ok = fittable_params()
    for n in names:
        if n not in ok:
            why = "is not plant physics (sensor, integration or initial condition)" if n in NOT_FITTABLE else ""
            raise InputError(
                f"--params {n}: {why or 'no such PlantParams field'}; fittable: {', '.join(ok)}"
                if not why
                else f"--params {n}: {why}"
            )
    if len(set(names)) != len(names):
        raise InputError("--params: a field is named twice")
    if not names:
        raise InputError("--params: name at least one field")
    return names


# --------------------------------------------------------------------------------------------------------------
# recordings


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
        return (self.n - 1) * self.period_s


def _bad(path: Path, msg: str) -> InputError:
    return InputError(f"{path}: {msg}")


def load_recording(run_dir: Path, signals: tuple[str, ...] | None = None) -> Recording:
    """Read and check a run directory; raises InputError (one line) for a recording identification cannot use."""
    run_dir = Path(run_dir)
    sig_path = run_dir / records.SIGNALS_FILE
    if not run_dir.is_dir():
        raise _bad(run_dir, "no such run directory")
    if not sig_path.is_file():
        raise _bad(run_dir, f"no {records.SIGNALS_FILE} (not a run directory, or the run wrote no signals)")
    try:
        table = pq.read_table(sig_path)
    except (pa.ArrowException, OSError) as e:
        raise _bad(sig_path, f"cannot read it: {' '.join(str(e).split())}") from None
    cols = set(table.column_names)
    for c in ("tick", "u_v", "y_x_m"):
        if c not in cols:
            what = "the recorded valve command" if c == "u_v" else "the measured position" if c == "y_x_m" else "ticks"
            raise _bad(sig_path, f"no {c} column ({what}): identification needs tick, u_v and y_x_m")
    ticks = table.column("tick").to_numpy()
    if len(ticks) >= 2:
        gaps = np.flatnonzero(np.diff(ticks) != 1)
        if len(gaps):
            i = int(gaps[0])
            raise _bad(
                sig_path,
                f"tick: gap after tick {ticks[i]} (next {ticks[i + 1]}); re-simulation needs every tick "
                "(a --realtime run that missed ticks: record it again in lockstep or without misses)",
            )
    record = None
    rec_path = run_dir / records.RECORD_FILE
    if rec_path.is_file():
        try:
            record = records.read_record(run_dir)
        except (OSError, ValueError) as e:
            raise _bad(rec_path, f"not a readable record ({e})") from None
    period = None
    if record:
        period = ((record.get("profile") or {}).get("loaded") or {}).get("period_s")
    if period is None and "t_s" in cols and len(ticks) >= 2:
        t = table.column("t_s").to_numpy()
        period = float(np.median(np.diff(t)))
    if not period or period <= 0:
        raise _bad(run_dir, "no period: neither record.json nor a t_s column gives the control period")
    have_p = "y_pa_pa" in cols and "y_pb_pa" in cols
    if signals is None:
        signals = SIGNALS if have_p else ("x",)
    elif ("pa" in signals or "pb" in signals) and not have_p:
        raise _bad(sig_path, "no y_pa_pa / y_pb_pa columns: use --signals x for a position-only recording")
    n = len(ticks)
    y = np.full((n, 3), np.nan)
    for j, s in enumerate(SIGNALS):
        if s == "x" or (have_p and s in signals):
            y[:, j] = table.column(_COLUMNS[s]).to_numpy().astype(np.float64)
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
    payload = float(plant.get("payload_kg", 0.0))
    quiet_x = quiet_p = False
    if plant:
        try:
            declared = PlantParams(
                **{**preset_overrides(plant.get("preset", "faithful")), **(plant.get("params") or {})}
            )
            quiet_x = declared.x_noise_m == 0 and declared.x_quant_m == 0
            quiet_p = declared.p_noise_pa == 0 and declared.p_quant_pa == 0
        except (KeyError, ValueError, TypeError):
            pass  # a record from another version: assume real sensors
    return Recording(
        run_dir.name, run_dir, record, float(period), u, y, load, payload, tuple(signals), quiet_x, quiet_p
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
            f"too short: {rec.duration_s:.3g} s; identification needs at least two segments of {segment_s:g} s "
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


# --------------------------------------------------------------------------------------------------------------
# the base plant


@dataclass(frozen=True)
class Base:
    """The plant the fit starts from and is relative to: a preset and params (a profile's ``plant:`` section)."""

    source: str
    preset: str
    params: dict[str, Any]

    def plant(self, payload_kg: float = 0.0, **values: float) -> PlantParams:
        merged = {**preset_overrides(self.preset), **self.params, "payload_kg": payload_kg, **values}
        return PlantParams(**merged)


def base_from(profile_path: Path | None, recordings: list[Recording]) -> Base:
    """``--base PROFILE``'s plant section, else the first recording's (record.json); raises InputError."""
    if profile_path is not None:
        prof = load_profile(profile_path)
        plant = prof.spec.plant
        return Base(str(profile_path), plant.preset, dict(plant.params))
    rec = recordings[0]
    loaded = ((rec.record or {}).get("profile") or {}).get("loaded")
    if not loaded:
        raise InputError(f"{rec.path}: no record.json with the run's profile; give the base plant with --base PROFILE")
    plant = loaded.get("plant") or {}
    return Base(f"{rec.path}/record.json", plant.get("preset", "faithful"), dict(plant.get("params") or {}))


def noise_sigmas(p: PlantParams) -> tuple[float, float]:
    """Residual weights: the declared sensor noise with the quantisation's uniform error, sqrt(σ² + Δ²/12); a
    noise-free declaration falls back to the defaults' (a zero weight would make the residuals meaningless)."""
    d = PlantParams()
    sx = math.hypot(p.x_noise_m, p.x_quant_m / math.sqrt(12))
    sp = math.hypot(p.p_noise_pa, p.p_quant_pa / math.sqrt(12))
    if sx <= 0:
        sx = math.hypot(d.x_noise_m, d.x_quant_m / math.sqrt(12))
    if sp <= 0:
        sp = math.hypot(d.p_noise_pa, d.p_quant_pa / math.sqrt(12))
    return sx, sp


# --------------------------------------------------------------------------------------------------------------
# the problem


class Problem:
    """The residual vector of chosen plant parameters (and the sensors' offsets) over the recordings."""

    def __init__(
        self,
        recordings: list[Recording],
        base: Base,
        names: list[str],
        fit_offsets: bool = True,
        threads: int = 1,
    ) -> None:
        self.recs = recordings
        self.base = base
        self.names = list(names)
        self.threads = max(1, int(threads))
        b0 = base.plant()
        self.sigma_x, self.sigma_p = noise_sigmas(b0)
        self.base_values = np.array([float(getattr(b0, n)) for n in names])
        self.offset_slots: list[tuple[int, int]] = []  # per recording: index of o_a in the vector, or -1
        labels = list(names)
        for r in recordings:
            if fit_offsets and r.uses_pressure:
                self.offset_slots.append((len(labels), len(labels) + 1))
                labels += [f"{r.name}:pa_offset_pa", f"{r.name}:pb_offset_pa"]
            else:
                self.offset_slots.append((-1, -1))
        self.labels = labels
        self.n_plant = len(names)
        lo = [field_bounds(n)[0] for n in names] + [-OFFSET_BOUND_PA] * (len(labels) - len(names))
        hi = [field_bounds(n)[1] for n in names] + [OFFSET_BOUND_PA] * (len(labels) - len(names))
        self.lb, self.ub = np.array(lo), np.array(hi)
        self.scale = np.array(
            [TYPICAL_SCALE.get(n, abs(v) if v != 0 else 1.0) for n, v in zip(names, self.base_values, strict=True)]
            + [OFFSET_SCALE_PA] * (len(labels) - len(names))
        )
        self.x0 = np.clip(np.concatenate([self.base_values, np.zeros(len(labels) - len(names))]), self.lb, self.ub)
        # residual rows: per recording, per signal, ticks 1 .. n-1; cluster = (recording, segment)
        self.row_slices: list[tuple[int, int]] = []
        clusters = []
        off = 0
        c0 = 0
        for r in recordings:
            m = (r.n - 1) * len(r.signals)
            self.row_slices.append((off, off + m))
            off += m
            clusters += [np.tile(r.seg_of_row[1:] + c0, 1)] * len(r.signals)
            c0 += len(r.starts) - 1
        self.n_rows = off
        self.clusters = np.concatenate(clusters)
        self.n_clusters = c0
        self.evals = 0
        self.eval_s: list[float] = []
        self._cache: tuple[bytes, np.ndarray] | None = None

    # parameters -> kernels --------------------------------------------------------------------------------------
    def plant_values(self, theta: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, theta[: self.n_plant], strict=True)}

    def plant(self, theta: np.ndarray, payload_kg: float = 0.0) -> PlantParams:
        return self.base.plant(payload_kg, **self.plant_values(theta))

    def offsets(self, theta: np.ndarray, i: int) -> tuple[float, float]:
        a, b = self.offset_slots[i]
        return (float(theta[a]), float(theta[b])) if a >= 0 else (0.0, 0.0)

    def predict(self, theta: np.ndarray, i: int, work: np.ndarray | None = None) -> np.ndarray:
        """The re-simulated ``[x, pa, pb]`` of recording ``i`` at every tick (row 0: the measurement)."""
        r = self.recs[i]
        p = self.plant(theta, r.payload_kg)
        P = pack(p)
        n_sub = int(round(r.period_s / p.h_sim_s))
        oa, ob = self.offsets(theta, i)
        init = r.init.copy()
        init[:, resim.R_PA] -= oa
        init[:, resim.R_PB] -= ob
        first = K.initial_state(P, float(init[0, resim.R_X]), p.pb0_over_ps)
        pred = np.empty((r.n, 3))
        pred[0] = r.y[0]
        resim.simulate_segments(
            P,
            n_sub,
            r.period_s / n_sub,
            r.u_v,
            r.load,
            r.starts,
            init,
            first,
            r.uses_pressure,
            pred,
            work if work is not None else resim.new_work(),
        )
        return pred

    def residuals_of(self, theta: np.ndarray, i: int, pred: np.ndarray) -> np.ndarray:
        """Weighted residuals (measured − predicted) / σ of recording ``i``, signal by signal."""
        r = self.recs[i]
        oa, ob = self.offsets(theta, i)
        parts = []
        for s in r.signals:
            if s == "x":
                parts.append((r.y[1:, 0] - pred[1:, 0]) / self.sigma_x)
            elif s == "pa":
                parts.append((r.y[1:, 1] - oa - pred[1:, 1]) / self.sigma_p)
            else:
                parts.append((r.y[1:, 2] - ob - pred[1:, 2]) / self.sigma_p)
        out = np.concatenate(parts)
        return np.nan_to_num(out, nan=1e6, posinf=1e6, neginf=-1e6)

    def _residuals(self, theta: np.ndarray, work: np.ndarray | None = None) -> np.ndarray:
        return np.concatenate(
            [self.residuals_of(theta, i, self.predict(theta, i, work)) for i in range(len(self.recs))]
        )

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """The weighted residual vector (cached for the last ``theta``); counts and times each evaluation."""
        key = np.asarray(theta, dtype=np.float64).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        t0 = time.perf_counter()
        r = self._residuals(np.asarray(theta, dtype=np.float64))
        self.eval_s.append(time.perf_counter() - t0)
        self.evals += 1
        self._cache = (key, r)
        return r

    def jacobian(self, theta: np.ndarray, central: bool = False) -> np.ndarray:
        """Finite-difference Jacobian of :meth:`residuals` (physical units), columns evaluated in parallel threads
        (the kernel releases the GIL). Steps are 1e-5 of each parameter's scale, away from a bound near it."""
        theta = np.asarray(theta, dtype=np.float64)
        r0 = self.residuals(theta)
        h = 1e-5 * self.scale

        def column(j: int) -> np.ndarray:
            work = resim.new_work()
            t0 = time.perf_counter()
            tp = theta.copy()
            step = h[j] if theta[j] + h[j] <= self.ub[j] else -h[j]
            tp[j] += step
            rp = self._residuals(tp, work)
            if central and self.lb[j] <= theta[j] - step <= self.ub[j]:
                tm = theta.copy()
                tm[j] -= step
                col = (rp - self._residuals(tm, work)) / (2 * step)
            else:
                col = (rp - r0) / step
            self.eval_s.append((time.perf_counter() - t0) / (2 if central else 1))
            return col

        cols = list(range(len(theta)))
        if self.threads > 1:
            with cf.ThreadPoolExecutor(max_workers=self.threads) as pool:
                out = list(pool.map(column, cols))
        else:
            out = [column(j) for j in cols]
        self.evals += len(cols) * (2 if central else 1)
        return np.column_stack(out)


# --------------------------------------------------------------------------------------------------------------
# statistics


@dataclass
class ParamResult:
    name: str
    base: float
    value: float | None  # None: not determined (never reported as a number)
    se: float | None
    status: str  # "determined" | "not determined"
    reason: str = ""
    note: str = ""  # a caveat on a determined value (a rugged cost)


def statistics(prob: Problem, theta: np.ndarray, J: np.ndarray, r: np.ndarray) -> dict[str, Any]:
    """Standard errors, correlations, rank and condition of the scaled Jacobian at the solution."""
    n, p = J.shape
    Js = J * prob.scale
    U, S, Vt = np.linalg.svd(Js, full_matrices=False)
    smax = float(S[0]) if len(S) else 0.0
    rank = int(np.sum(S > RCOND * smax)) if smax > 0 else 0
    cond = float(S[0] / S[-1]) if len(S) and S[-1] > 0 else math.inf
    inv_s = np.where(S > RCOND * smax, 1.0 / np.where(S > 0, S, 1.0) ** 2, 0.0)
    Bs_inv = (Vt.T * inv_s) @ Vt  # pseudo-inverse of JsᵀJs
    dof = max(1, n - p)
    s2 = float(r @ r) / dof
    cov_naive = s2 * Bs_inv
    # cluster-robust (segments as clusters): residuals within a segment are correlated (initial-state error,
    # quantisation at rest), so the naive covariance would be optimistic
    G = np.zeros((prob.n_clusters, p))
    np.add.at(G, prob.clusters, Js * r[:, None])
    g = prob.n_clusters
    meat = (G.T @ G) * (g / max(1, g - 1)) * (n / dof)
    cov_robust = Bs_inv @ meat @ Bs_inv
    var_s = np.maximum(np.diag(cov_naive), np.diag(cov_robust))
    cov_s = cov_robust if np.sum(np.diag(cov_robust)) >= np.sum(np.diag(cov_naive)) else cov_naive
    se = np.sqrt(np.maximum(var_s, 0.0)) * prob.scale
    d = np.sqrt(np.maximum(np.diag(cov_s), 1e-300))
    corr = cov_s / np.outer(d, d)
    col_norm = np.linalg.norm(Js, axis=0)
    null_dirs = [Vt[i] for i in range(len(S)) if S[i] <= RCOND * smax]
    return {
        "singular_values": S.tolist(),
        "rank": rank,
        "condition": cond,
        "se": se,
        "se_naive": np.sqrt(np.maximum(np.diag(cov_naive), 0.0)) * prob.scale,
        "se_robust": np.sqrt(np.maximum(np.diag(cov_robust), 0.0)) * prob.scale,
        "corr": corr,
        "col_norm": col_norm,
        "null_dirs": null_dirs,
        "s2": s2,
        "dof": dof,
    }


def rugged_se(prob: Problem, theta: np.ndarray, stats: dict[str, Any]) -> tuple[np.ndarray, dict[int, str]]:
    """Standard errors that also cover a rugged cost: each plant parameter's cost profile (others fixed) over a
    window of max(5 standard errors, 2 % of its scale), fitted by a quadratic.

    Static friction is the usual case: break-away is a threshold on a force that wiggles with the valve command,
    so the cost has steps a few newtons apart and the minimum found sits in one of many narrow dips, which the local
    Jacobian describes as a precise estimate. With ``a`` the curvature of the fitted quadratic and ``σc`` the rms
    scatter of the cost about it, a dip anywhere the smoothed cost is within ``σc`` of its minimum could have been
    found instead: the width ``sqrt(σc/a)`` is added (in quadrature) to the Jacobian's standard error when it is
    the larger. Returns the standard errors and, per widened parameter, a note."""
    se = np.array(stats["se"], dtype=np.float64)
    r0 = prob.residuals(theta)
    c0 = float(r0 @ r0)
    notes: dict[int, str] = {}
    fractions = np.concatenate([-np.arange(6, 0, -1), np.arange(1, 7)]) / 6.0
    for j in range(prob.n_plant):
        w = max(5 * se[j], 0.02 * prob.scale[j])
        pts = []
        for f in fractions:
            t = theta.copy()
            t[j] = min(max(theta[j] + f * w, prob.lb[j]), prob.ub[j])
            pts.append(t)

        def cost(t):
            rr = prob._residuals(t, resim.new_work())
            return float(rr @ rr)

        if prob.threads > 1:
            with cf.ThreadPoolExecutor(max_workers=prob.threads) as pool:
                costs = list(pool.map(cost, pts))
        else:
            costs = [cost(t) for t in pts]
        prob.evals += len(pts)
        d = np.array([t[j] - theta[j] for t in pts] + [0.0])
        c = np.array(costs + [c0])
        A = np.column_stack([np.ones_like(d), d, d * d])
        coef, *_ = np.linalg.lstsq(A, c, rcond=None)
        a = float(coef[2])
        scatter = float(np.sqrt(np.mean((c - A @ coef) ** 2)))
        width = math.sqrt(scatter / a) if a > 0 else w
        if width > se[j]:
            notes[j] = (
                f"the cost along it is rugged (rms scatter {scatter:.3g} about a quadratic over ±{_fmt(w)}): its "
                f"standard error includes the width {_fmt(width)} of the region the fit could have stopped in "
                f"(the Jacobian alone gives {_fmt(se[j])})"
            )
            se[j] = math.hypot(se[j], width)
    return se, notes


def undetermined(prob: Problem, stats: dict[str, Any]) -> dict[int, str]:
    """Plant parameters (by index) the data cannot determine, with the reason."""
    out: dict[int, str] = {}
    norms = stats["col_norm"]
    top = float(np.max(norms)) if len(norms) else 0.0
    for i in range(prob.n_plant):
        if norms[i] <= 1e-12 * max(top, 1e-300):
            out[i] = "the residuals do not depend on it (its Jacobian column is zero)"
    for v in stats["null_dirs"]:
        for i in np.flatnonzero(np.abs(v) > 0.3):
            if i < prob.n_plant and i not in out:
                partners = [prob.labels[j] for j in np.flatnonzero(np.abs(v) > 0.3) if j != i]
                out[int(i)] = f"rank-deficient Jacobian (rank {stats['rank']} of {len(prob.labels)})" + (
                    f": only a combination with {', '.join(partners)} is seen" if partners else ""
                )
    for i in range(prob.n_plant):
        if i in out:
            continue
        se = float(stats["se"][i])
        if se > UNDETERMINED_REL_SE * prob.scale[i]:
            corr = stats["corr"][i].copy()
            corr[i] = 0
            j = int(np.argmax(np.abs(corr)))
            partner = f"; correlation {corr[j]:+.3f} with {prob.labels[j]}" if abs(corr[j]) > 0.9 else ""
            out[i] = (
                f"standard error {_fmt(se, prob.names[i])} exceeds {UNDETERMINED_REL_SE:.0%} of its scale "
                f"{_fmt(prob.scale[i], prob.names[i])}{partner}"
            )
    return out


def _fmt(v: float, name: str = "") -> str:
    return f"{v:.4g}"


# --------------------------------------------------------------------------------------------------------------
# the fit


@dataclass
class FitResult:
    names: list[str]
    labels: list[str]
    theta: np.ndarray
    params: list[ParamResult]
    offsets: dict[str, tuple[float, float, float, float]]  # name -> (oa, se_a, ob, se_b)
    stats: dict[str, Any]
    rms: dict[str, dict[str, dict[str, float]]]  # recording -> "base"/"fit" -> signal -> rms (SI)
    rms_sigma: dict[str, dict[str, float]]  # "base"/"fit" -> weighted rms of all residuals
    wall_s: float
    evals: int
    eval_ms_median: float
    iterations: int
    message: str
    problem: Problem
    dropped: dict[str, str]
    theta_base: np.ndarray

    def overlay_params(self) -> dict[str, float]:
        """The determined values, for plant_fit.yaml."""
        return {p.name: float(p.value) for p in self.params if p.value is not None}


def per_signal_rms(prob: Problem, theta: np.ndarray) -> dict[str, dict[str, float]]:
    out = {}
    for i, r in enumerate(prob.recs):
        pred = prob.predict(theta, i)
        oa, ob = prob.offsets(theta, i)
        d: dict[str, float] = {}
        d["x_m"] = float(np.sqrt(np.mean((r.y[1:, 0] - pred[1:, 0]) ** 2)))
        if r.uses_pressure:
            d["pa_pa"] = float(np.sqrt(np.mean((r.y[1:, 1] - oa - pred[1:, 1]) ** 2)))
            d["pb_pa"] = float(np.sqrt(np.mean((r.y[1:, 2] - ob - pred[1:, 2]) ** 2)))
        out[r.name] = d
    return out


def _local_fit(prob: Problem, x0: np.ndarray, max_iter: int, ftol: float, say: Say) -> tuple[np.ndarray, str, int]:
    """Trust-region least squares from ``x0`` within the bounds; returns the solution, scipy's message and the
    number of iterations (Jacobians)."""
    it = [0]
    t_it = [time.perf_counter()]

    def jac(theta):
        it[0] += 1
        r = prob.residuals(theta)
        say(f"  iteration {it[0]}: weighted rms {_wrms(r):.5g} ({time.perf_counter() - t_it[0]:.1f} s)")
        t_it[0] = time.perf_counter()
        return prob.jacobian(theta)

    res = least_squares(
        prob.residuals,
        x0,
        jac=jac,
        bounds=(prob.lb, prob.ub),
        x_scale=prob.scale,
        method="trf",
        ftol=ftol,
        xtol=1e-6,
        gtol=1e-8,
        max_nfev=max_iter,
    )
    return res.x, res.message, it[0]


def _scan(prob: Problem, theta: np.ndarray, width: float, points: int, say: Say) -> tuple[bool, np.ndarray]:
    """Coordinate scans over ±``width`` of each plant parameter's scale, keeping any point that lowers the cost.

    Friction makes the cost rugged: whether the piston breaks away within a segment is close to a threshold in
    the static friction, so the cost has steps and a gradient method stops on a terrace. A coarse scan steps over
    them; the local fit then starts again from the best point found."""
    theta = theta.copy()
    r = prob.residuals(theta)
    best = float(r @ r)
    improved = False
    offsets = np.linspace(-1.0, 1.0, points)
    for j in range(prob.n_plant):
        grid = np.clip(theta[j] + width * prob.scale[j] * offsets, prob.lb[j], prob.ub[j])
        trials = []
        for g in grid:
            t = theta.copy()
            t[j] = g
            trials.append(t)

        def cost(t):
            rr = prob._residuals(t, resim.new_work())
            return float(rr @ rr)

        if prob.threads > 1:
            with cf.ThreadPoolExecutor(max_workers=prob.threads) as pool:
                costs = list(pool.map(cost, trials))
        else:
            costs = [cost(t) for t in trials]
        prob.evals += len(trials)
        k = int(np.argmin(costs))
        if costs[k] < best * (1 - 1e-4):
            say(
                f"  scan {prob.labels[j]}: {_fmt(theta[j])} -> {_fmt(grid[k])} lowers the weighted rms "
                f"{math.sqrt(best / len(r)):.5g} -> {math.sqrt(costs[k] / len(r)):.5g}"
            )
            theta = trials[k]
            best = costs[k]
            improved = True
    return improved, theta


def fit(
    recordings: list[Recording],
    base: Base,
    names: list[str],
    fit_offsets: bool = True,
    threads: int = 1,
    max_iter: int = 50,
    say: Say = _stderr,
    ftol: float = 1e-6,
    start: dict[str, float] | None = None,
    offsets_start: np.ndarray | None = None,
    scan_rounds: int = 3,
    scan_width: float = 0.3,
    scan_points: int = 12,
) -> FitResult:
    """Fit ``names`` to the recordings from the base plant (or from ``start``).

    A local least-squares fit, then coordinate scans (``scan_rounds`` at most; 0: none) that restart it from any
    better point (:func:`_scan`). Parameters found undetermined are then fixed at their base values and the rest
    fitted again, so they cannot bias the others."""
    t_start = time.perf_counter()
    resim.warm_up()
    dropped: dict[str, str] = {}
    active = list(names)
    start = dict(start or {})
    iterations = 0
    message = ""
    stats = None
    for _pass in range(3):
        prob = Problem(recordings, base, active, fit_offsets, threads)
        x0 = prob.x0.copy()
        for k, n in enumerate(active):
            if n in start:
                x0[k] = start[n]
        if offsets_start is not None:
            x0[prob.n_plant :] = offsets_start
        r0 = prob.residuals(x0)
        say(
            f"fitting {', '.join(active)}"
            + (f" and {len(prob.labels) - prob.n_plant} sensor offsets" if len(prob.labels) > prob.n_plant else "")
            + f" to {len(recordings)} recording(s), {prob.n_rows} residuals; start: weighted rms {_wrms(r0):.4g}"
        )
        theta, message, its = _local_fit(prob, x0, max_iter, ftol, say)
        iterations += its
        for rnd in range(scan_rounds):
            say(f"  local fit: {message} weighted rms {_wrms(prob.residuals(theta)):.5g}; scan {rnd + 1}")
            improved, theta2 = _scan(prob, theta, scan_width, scan_points, say)
            if not improved:
                break
            theta, message, its = _local_fit(prob, theta2, max_iter, ftol, say)
            iterations += its
        r = prob.residuals(theta)
        say(f"  converged: {message} weighted rms {_wrms(r):.5g}; final Jacobian (central differences)")
        J = prob.jacobian(theta, central=True)
        stats = statistics(prob, theta, J, r)
        und = undetermined(prob, stats)
        if not und or len(und) == len(active):
            for i, why in und.items():
                dropped[active[i]] = why
            break
        for i, why in und.items():
            dropped[active[i]] = why
            say(f"  {active[i]}: not determined ({why}); fixed at its base value and fitted again without it")
        start = {n: float(theta[k]) for k, n in enumerate(active) if k not in und}
        offsets_start = theta[prob.n_plant :].copy()
        active = [n for k, n in enumerate(active) if k not in und]
    assert stats is not None
    say("  standard errors: the cost along each parameter, against a rugged cost")
    se_eff, rugged = rugged_se(prob, theta, stats)
    stats["se_jacobian"] = stats["se"]
    stats["se"] = np.concatenate([se_eff, stats["se"][prob.n_plant :]])
    for k in range(prob.n_plant):
        if se_eff[k] > UNDETERMINED_REL_SE * prob.scale[k] and k in rugged:
            dropped[active[k]] = (
                f"the cost along it is too rugged: its standard error {_fmt(se_eff[k])} exceeds "
                f"{UNDETERMINED_REL_SE:.0%} of its scale {_fmt(prob.scale[k])}"
            )
    plist = []
    base_plant = base.plant()
    for n in names:
        b = float(getattr(base_plant, n))
        if n in active and n not in dropped:
            k = active.index(n)
            plist.append(
                ParamResult(n, b, float(theta[k]), float(stats["se"][k]), "determined", note=rugged.get(k, ""))
            )
        else:
            plist.append(ParamResult(n, b, None, None, "not determined", dropped.get(n, "")))
    offs = {}
    for i, rr in enumerate(recordings):
        a, b_ = prob.offset_slots[i]
        if a >= 0:
            offs[rr.name] = (float(theta[a]), float(stats["se"][a]), float(theta[b_]), float(stats["se"][b_]))
    theta_base = prob.x0.copy()
    theta_base[prob.n_plant :] = theta[prob.n_plant :]  # the base plant with the fitted offsets: a fair comparison
    rms = {}
    fit_rms = per_signal_rms(prob, theta)
    base_rms = per_signal_rms(prob, theta_base)
    for rr in recordings:
        rms[rr.name] = {"base": base_rms[rr.name], "fit": fit_rms[rr.name]}
    evals = sorted(prob.eval_s)
    return FitResult(
        names=list(names),
        labels=prob.labels,
        theta=theta,
        params=plist,
        offsets=offs,
        stats=stats,
        rms=rms,
        rms_sigma={"base": _wrms(prob.residuals(theta_base)), "fit": _wrms(prob.residuals(theta))},
        wall_s=time.perf_counter() - t_start,
        evals=prob.evals,
        eval_ms_median=1e3 * evals[len(evals) // 2] if evals else math.nan,
        iterations=iterations,
        message=message,
        problem=prob,
        dropped=dropped,
        theta_base=theta_base,
    )


def _wrms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(r * r))) if len(r) else math.nan


# --------------------------------------------------------------------------------------------------------------
# validation


def fit_offsets_only(rec: Recording, base: Base, values: dict[str, float], threads: int = 1) -> Problem:
    """A problem over one recording with the plant fixed at ``values`` and only the sensors' offsets free."""
    fixed = Base(base.source, base.preset, {**base.params, **values})
    return Problem([rec], fixed, [], fit_offsets=True, threads=threads)


def open_loop_rms(rec: Recording, base: Base, values: dict[str, float]) -> tuple[dict[str, float], np.ndarray, Problem]:
    """Per-signal rms of a held-out recording re-simulated per segment with the plant at ``values`` (the offsets of
    its sensors fitted, nothing else)."""
    prob = fit_offsets_only(rec, base, values)
    x0 = prob.x0.copy()
    if len(x0):
        res = least_squares(prob.residuals, x0, bounds=(prob.lb, prob.ub), x_scale=prob.scale, method="trf")
        x0 = res.x
    return per_signal_rms(prob, x0)[rec.name], x0, prob


def closed_loop(
    rec: Recording,
    base: Base,
    values: dict[str, float],
    out_dir: Path,
    seed_offset: int = 1000,
) -> dict[str, Any]:
    """Run the recording's profile and controller on the simulated plant (base + ``values``) and return its metrics.

    The run uses the recorded seed + ``seed_offset``: a calibrated sim never shares a bench's noise, so it must not
    share the recording's noise realisation either."""
    from rig.supervisor import RunRequest, run

    rec_data = rec.record or {}
    loaded = (rec_data.get("profile") or {}).get("loaded")
    if not loaded:
        raise InputError(f"{rec.path}: no record.json with its profile: the closed-loop check needs it")
    data = dict(loaded)
    data.pop("backend", None)  # the calibrated sim, whatever the recording ran on
    ctl = dict(data.get("controller") or {})
    ctl.pop("warm_start", None)
    data["controller"] = ctl
    plant = dict(data.get("plant") or {})
    data["plant"] = {
        "preset": base.preset,
        "payload_kg": plant.get("payload_kg", 0.0),
        "params": {**base.params, **values},
    }
    prof = profile_from_data(data, f"{rec.path}/record.json:profile")
    controller = (rec_data.get("controller") or {}).get("name") or ctl.get("name", "baseline")
    seed = int(rec_data.get("seed", prof.spec.seed)) + seed_offset
    res = run(RunRequest(prof, controller=controller, backend="sim", seed=seed, out_dir=out_dir, rerun="off"))
    m = res.record.get("metrics") or {}
    return {
        "outcome": res.outcome,
        "s1rms_mm": m.get("s1rms_mm"),
        "s1m_mm": m.get("s1m_mm"),
        "out_dir": str(out_dir),
        "seed": seed,
        "controller": controller,
    }


def recorded_metrics(rec: Recording) -> dict[str, float | None]:
    m = (rec.record or {}).get("metrics") or {}
    return {"s1rms_mm": m.get("s1rms_mm"), "s1m_mm": m.get("s1m_mm")}


def default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_base(base: Base) -> None:
    """Raises ProfileError if the base plant does not validate."""
    try:
        base.plant()
    except Exception as e:  # noqa: BLE001 - pydantic's message, one line
        raise ProfileError(f"{base.source}: plant: {' '.join(str(e).split())}") from None


__all__ = [
    "DEFAULT_PARAMS",
    "Base",
    "FitResult",
    "PlantOverlay",
    "Problem",
    "Recording",
    "base_from",
    "closed_loop",
    "fit",
    "fittable_params",
    "load_recording",
    "open_loop_rms",
    "parse_params",
    "prepare",
]
