"""The schema of a test profile (pydantic, strict): references, disturbances and load forces, the plant and
controller sections, metrics, criteria and safety limits. Nothing in the 1 kHz path reads these: the supervisor
turns a :class:`~rig.profile.load.Profile` into arrays before the loop starts.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

from rig.core.metrics import METRIC_NAMES
from rig.core.yamlio import path_in_file, short_repr
from rig.plant.params import preset_names
from rig.profile import trajectories


class StrictModel(BaseModel):
    """The base of a profile's models (and a suite's, a station's, an overrides file's): unknown fields are errors,
    values frozen, no inf or nan, and no type coercion (``"1"`` is not a number)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class SinusoidRef(StrictModel):
    """x1r = offset + A·sin(2πf·t + phase); the paper's cases use phase −π/2: x1r(0) = −A (docs/experiments.md)."""

    kind: Literal["sinusoid"]
    amplitude_m: float = Field(0.09, gt=0.0, le=1.0)
    frequency_hz: float = Field(ge=1e-4, le=20.0)
    phase_rad: float = Field(-math.pi / 2, ge=-2 * math.pi, le=2 * math.pi)
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)


class SmoothedStepRef(StrictModel):
    """Back-and-forth ±A, septic (7th-order) transitions whose first three derivatives vanish (docs/experiments.md)."""

    kind: Literal["smoothed_step"]
    amplitude_m: float = Field(0.09, gt=0.0, le=1.0)
    period_s: float = Field(8.0, gt=0.0, le=3600.0)
    rise_start_s: float = Field(1.0, ge=0.0)
    fall_start_s: float = Field(5.0, ge=0.0)
    transition_s: float = Field(1.0, gt=0.0)
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)

    @model_validator(mode="after")
    def _ordered(self) -> SmoothedStepRef:
        if self.rise_start_s + self.transition_s > self.fall_start_s:
            raise ValueError("rise_start_s + transition_s must be <= fall_start_s")
        if self.fall_start_s + self.transition_s > self.period_s:
            raise ValueError("fall_start_s + transition_s must be <= period_s")
        return self


class ChirpRef(StrictModel):
    """x1r = offset + A·sin(φ(t) + phase), a sweep from f0_hz to f1_hz over sweep_s, linear or logarithmic in
    frequency; after sweep_s it goes on at f1_hz. With phase −π/2 it starts at rest at offset − A."""

    kind: Literal["chirp"]
    amplitude_m: float = Field(gt=0.0, le=1.0)
    f0_hz: float = Field(gt=0.0, le=20.0)
    f1_hz: float = Field(gt=0.0, le=20.0)
    sweep: Literal["linear", "log"] = "log"
    sweep_s: Optional[float] = Field(None, gt=0.0, le=86400.0, description="default: the profile's duration_s")
    phase_rad: float = Field(-math.pi / 2, ge=-2 * math.pi, le=2 * math.pi)
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)

    def sample(self, t_s):
        """(N, 4) position, velocity, acceleration, jerk (SI) at ``t_s``."""
        assert self.sweep_s is not None, "sweep_s is resolved when the profile is validated"
        return trajectories.chirp(
            t_s,
            self.amplitude_m,
            self.f0_hz,
            self.f1_hz,
            self.sweep_s,
            self.sweep == "log",
            self.phase_rad,
            self.offset_m,
        )


class SineComponent(StrictModel):
    frequency_hz: float = Field(gt=0.0, le=50.0)
    amplitude_m: float = Field(gt=0.0, le=1.0)
    phase_rad: Optional[float] = Field(None, ge=-2 * math.pi, le=2 * math.pi, description="default 0")


class MultisineRef(StrictModel):
    """x1r = offset + w(t)·Σ A_k·sin(2π f_k t + φ_k); w fades in from 0 to 1 over fade_in_s (septic smooth step).
    ``phases: schroeder`` sets the φ_k for a low crest factor (then no component may give its own phase)."""

    kind: Literal["multisine"]
    components: list[SineComponent] = Field(min_length=1, max_length=200)
    phases: Literal["given", "schroeder"] = "given"
    fade_in_s: float = Field(0.0, ge=0.0, le=3600.0)
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)

    @model_validator(mode="after")
    def _phases(self) -> MultisineRef:
        if self.phases == "schroeder":
            for i, c in enumerate(self.components):
                if c.phase_rad is not None:
                    raise ValueError(f"components.{i}.phase_rad: not allowed with phases: schroeder")
        freqs = [c.frequency_hz for c in self.components]
        if len(set(freqs)) != len(freqs):
            raise ValueError("components: two components share a frequency")
        return self

    def phase_values(self) -> np.ndarray:
        """The phases used (rad), in the order of ``components``."""
        if self.phases == "given":
            return np.array([c.phase_rad or 0.0 for c in self.components])
        order = np.argsort([c.frequency_hz for c in self.components])
        ph = trajectories.schroeder_phases(np.array([self.components[i].amplitude_m for i in order]))
        out = np.empty(len(order))
        out[order] = ph
        return out

    def sample(self, t_s):
        """(N, 4) position, velocity, acceleration, jerk (SI) at ``t_s``."""
        return trajectories.multisine(
            t_s,
            np.array([c.frequency_hz for c in self.components]),
            np.array([c.amplitude_m for c in self.components]),
            self.phase_values(),
            self.offset_m,
            self.fade_in_s,
        )

    def period_s(self, duration_s: float) -> Optional[float]:
        """The common period of the components (no fade-in, at most the run), else None: aperiodic."""
        if self.fade_in_s > 0:
            return None
        return trajectories.common_period_s([c.frequency_hz for c in self.components], duration_s)


#: the farthest a trapezoid reference's position may be from the stroke's centre (m), whatever the plant's stroke
POSITION_LIMIT_M = 1.0


class TrapezoidRef(StrictModel):
    """Point-to-point moves: dwell at each of ``positions_m`` in turn, moving between them by jerk-limited
    (seven-segment S-curve) profiles within v_max, a_max, j_max; ``repeat`` moves back to the first and cycles."""

    kind: Literal["trapezoid"]
    positions_m: list[float] = Field(min_length=2, max_length=1000)
    dwell_s: Union[float, list[float]] = Field(
        1.0, description="dwell at each position (one value for all, or one per position; the first is at t = 0)"
    )
    v_max_mps: float = Field(0.1, gt=0.0, le=5.0)
    a_max_mps2: float = Field(1.0, gt=0.0, le=200.0)
    j_max_mps3: float = Field(20.0, gt=0.0, le=1e5)
    repeat: bool = False
    _plan: Any = PrivateAttr(None)

    @field_validator("positions_m")
    @classmethod
    def _finite_positions(cls, v: list[float]) -> list[float]:
        for i, x in enumerate(v):
            if not -POSITION_LIMIT_M <= x <= POSITION_LIMIT_M:
                raise ValueError(f"positions_m.{i}: must be within ±{POSITION_LIMIT_M:g} m, got {x}")
        return v

    @model_validator(mode="after")
    def _build(self) -> TrapezoidRef:
        dw = self.dwell_s if isinstance(self.dwell_s, list) else [self.dwell_s] * len(self.positions_m)
        if len(dw) != len(self.positions_m):
            raise ValueError(
                f"dwell_s: give one value or one per position ({len(self.positions_m)}), got {len(dw)} values"
            )
        if any(d < 0 for d in dw):
            raise ValueError("dwell_s: every dwell must be >= 0")
        self._plan = trajectories.jerk_plan(
            self.positions_m, dw, self.v_max_mps, self.a_max_mps2, self.j_max_mps3, self.repeat
        )
        if self.repeat and not self._plan.period_s:
            raise ValueError("repeat: the cycle has zero length (no moves and no dwell)")
        return self

    @property
    def plan(self) -> trajectories.JerkPlan:
        return self._plan

    def sample(self, t_s):
        """(N, 4) position, velocity, acceleration, jerk (SI) at ``t_s``."""
        return trajectories.eval_jerk_plan(self._plan, t_s)


class TableRef(StrictModel):
    """A trajectory from a CSV or Parquet file (``file`` relative to the profile's directory): a quintic spline
    through the (time, position) samples, so velocity, acceleration and jerk are smooth. The table must start at
    t = 0 and cover the run; ``sha256`` (filled in when the profile is loaded) pins the file's content."""

    kind: Literal["table"]
    file: str = Field(min_length=1)
    time_column: str = "t_s"
    position_column: str = "x_m"
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)
    sha256: Optional[str] = Field(None, validate_default=True, pattern=r"^[0-9a-f]{64}$")
    _spline: Any = PrivateAttr(None)

    @field_validator("file")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo) -> str:
        p = path_in_file((info.context or {}).get("base_dir"), v).resolve()
        if not p.is_file():
            raise ValueError(f"no such table file {v!r} (looked for {p})")
        return str(p)

    @field_validator("sha256")
    @classmethod
    def _hash(cls, v: Optional[str], info: ValidationInfo) -> Optional[str]:
        path = info.data.get("file")
        if path is None:
            return v
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        if v is not None and v != digest:
            raise ValueError(f"the table file {path} has changed since this profile was written (sha256 differs)")
        return digest

    @model_validator(mode="after")
    def _load(self) -> TableRef:
        t, x = read_table_columns(Path(self.file), self.time_column, self.position_column)
        self._spline = trajectories.table_spline(t, x)
        return self

    @property
    def t_last_s(self) -> float:
        return self._spline.t_last_s

    def sample(self, t_s):
        """(N, 4) position, velocity, acceleration, jerk (SI) at ``t_s``."""
        return trajectories.eval_table(self._spline, t_s, self.offset_m)


def read_table_columns(path: Path, time_column: str, position_column: str) -> tuple[np.ndarray, np.ndarray]:
    """The time and position columns of a CSV or Parquet table; raises ValueError (one line) if unusable."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    name = path.name
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            table = pq.read_table(path)
        elif path.suffix.lower() in (".csv", ".txt"):
            table = pacsv.read_csv(path)
        else:
            raise ValueError(f"table {name}: expected a .csv or .parquet file")
    except (pa.ArrowException, OSError) as e:
        raise ValueError(f"table {name}: cannot read it: {' '.join(str(e).split())}") from None
    cols = []
    for c in (time_column, position_column):
        if c not in table.column_names:
            raise ValueError(f"table {name}: no column {c!r} (columns: {', '.join(table.column_names)})")
        try:
            arr = np.asarray(table.column(c).to_numpy(), dtype=np.float64)
        except (TypeError, ValueError, pa.ArrowException):
            raise ValueError(f"table {name}: column {c!r} is not numeric") from None
        bad = np.flatnonzero(~np.isfinite(arr))
        if len(bad):
            raise ValueError(f"table {name}: column {c!r} has a missing or non-finite value at row {bad[0] + 1}")
        cols.append(arr)
    t, x = cols
    if len(t) < trajectories.TABLE_SPLINE_DEGREE + 1:
        raise ValueError(f"table {name}: needs at least {trajectories.TABLE_SPLINE_DEGREE + 1} rows, got {len(t)}")
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if len(bad):
        i = int(bad[0])
        raise ValueError(
            f"table {name}: column {time_column!r} must increase strictly; data row {i + 2} has t = {t[i + 1]:g} s "
            f"after {t[i]:g} s"
        )
    if abs(t[0]) > 1e-9:
        raise ValueError(f"table {name}: must start at t = 0, starts at {t[0]:g} s")
    return t, x


Reference = Annotated[
    Union[SinusoidRef, SmoothedStepRef, ChirpRef, MultisineRef, TrapezoidRef, TableRef], Field(discriminator="kind")
]
REFERENCE_KINDS = ("sinusoid", "smoothed_step", "chirp", "multisine", "trapezoid", "table")


class _Window(StrictModel):
    start_s: float = Field(ge=0.0)
    end_s: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _ordered(self):
        if self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be > start_s ({self.start_s})")
        return self


class SensorStep(_Window):
    """A constant offset added to the sensor output for start_s <= t < end_s (paper case IV-a)."""

    kind: Literal["sensor_step"]
    signal: Literal["position"] = "position"
    magnitude_m: float = Field(ge=-0.2, le=0.2)


class SensorSine(_Window):
    """amplitude·sin(2πf·(t − start_s) + phase) added to the sensor output for start_s <= t < end_s (case IV-b)."""

    kind: Literal["sensor_sine"]
    signal: Literal["position"] = "position"
    amplitude_m: float = Field(ge=0.0, le=0.2)
    frequency_hz: float = Field(gt=0.0, le=200.0)
    phase_rad: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi)


class ForceStep(_Window):
    """A constant load force on the piston (N, positive towards +x: extension) for start_s <= t < end_s."""

    kind: Literal["force_step"]
    force_n: float = Field(ge=-5e3, le=5e3)


class ForceSine(_Window):
    """offset + amplitude·sin(2πf·(t − start_s) + phase) on the piston (N, positive towards +x) for
    start_s <= t < end_s."""

    kind: Literal["force_sine"]
    amplitude_n: float = Field(ge=0.0, le=5e3)
    frequency_hz: float = Field(gt=0.0, le=200.0)
    phase_rad: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi)
    offset_n: float = Field(0.0, ge=-5e3, le=5e3)


class Spring(StrictModel):
    """A linear spring on the piston: F = −preload_n − stiffness_n_m·(x − x_ref_m) (N, positive towards +x), for
    start_s <= t < end_s (default: the whole run). A positive preload pushes the piston back (a return spring)."""

    kind: Literal["spring"]
    stiffness_n_m: float = Field(ge=0.0, le=1e7)
    preload_n: float = Field(0.0, ge=-5e3, le=5e3)
    x_ref_m: float = Field(0.0, ge=-2.5, le=2.5, description="where the spring's force is the preload")
    start_s: float = Field(0.0, ge=0.0)
    end_s: Optional[float] = Field(None, gt=0.0, description="None: to the end of the run")

    @model_validator(mode="after")
    def _ordered(self):
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be > start_s ({self.start_s})")
        return self


SENSOR_DISTURBANCES = ("sensor_step", "sensor_sine")
LOAD_DISTURBANCES = ("force_step", "force_sine", "spring")

Disturbance = Annotated[Union[SensorStep, SensorSine, ForceStep, ForceSine, Spring], Field(discriminator="kind")]


class PlantSection(StrictModel):
    preset: str = "faithful"
    payload_kg: float = Field(0.0, ge=0.0, le=1000.0)
    params: dict[str, Any] = Field(default_factory=dict)

    @field_validator("preset")
    @classmethod
    def _known_preset(cls, v: str) -> str:
        names = preset_names()
        if v not in names:
            raise ValueError(f"unknown plant preset {short_repr(v)}; valid presets: {', '.join(names)}")
        return v


class ControllerSection(StrictModel):
    name: str = "baseline"
    params: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="gain overrides keyed by controller name"
    )
    warm_start: Optional[str] = Field(
        None, min_length=1, description="run directory whose controller_state.json starts θ̂ and the weights"
    )


class MetricsSection(StrictModel):
    window_s: float = Field(12.0, gt=0.0, description="the paper's metric window: the last 12 s")
    convergence_window_s: Optional[float] = Field(
        None,
        gt=0.0,
        description="rolling RMS window of convergence_s; default max(2 s, one reference period): "
        "a shorter window measures the error's phase dependence, not convergence",
    )


class Limits(StrictModel):
    min: Optional[float] = None
    max: Optional[float] = None

    @model_validator(mode="after")
    def _some(self):
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min ({self.min}) must be <= max ({self.max})")
        return self


class SafetySection(StrictModel):
    """Interlocks checked every tick; any trip ends the run in the safe state with outcome ERROR."""

    x_limit_m: float = Field(
        0.101,
        gt=0.0,
        le=2.5,
        description="soft limit on the measured position, ±. The default is the stroke end + 1 mm, a position the "
        "cylinder cannot reach (a sensor fault): the paper's ±90 mm references come within 10 mm of "
        "the cushions, and a biased controller legitimately touches them",
    )
    p_min_pa: float = Field(2.0e4, ge=0.0)
    p_max_pa: float = Field(6.9e5, gt=0.0)
    max_missed_ticks: int = Field(100, ge=0, description="loop overrun budget (--realtime)")
    max_late_s: float = Field(0.01, gt=0.0, description="a single tick later than this trips")

    @model_validator(mode="after")
    def _ordered(self):
        if self.p_min_pa >= self.p_max_pa:
            raise ValueError("p_min_pa must be < p_max_pa")
        return self


class TimingBudget(StrictModel):
    """How well a real-time run must hold its period for its verdict to count (``--realtime`` only). A run over its
    budget ends ERROR — the bench's timing, not the unit under test, decided it — with what its criteria alone
    said in the reason. The defaults are what a real plant needs: no tick later than one period, none missed. The
    safety limits (``safety.max_late_s``, ``safety.max_missed_ticks``) stop a run at once; the budget judges one
    that ran."""

    late_max_us: Optional[float] = Field(
        None, gt=0.0, description="the latest a tick may start after its deadline (µs); default one period"
    )
    missed_ticks: int = Field(0, ge=0, description="ticks the loop may skip in the run")


class ProfileSpec(StrictModel):
    schema_version: Literal[1]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    duration_s: float = Field(gt=0.0, le=86400.0)
    period_s: float = Field(0.001, ge=1e-4, le=0.01)
    seed: int = Field(1, ge=0, lt=2**63)
    reference: Reference
    plant: PlantSection = Field(default_factory=PlantSection)
    disturbances: list[Disturbance] = Field(default_factory=list)
    controller: ControllerSection = Field(default_factory=ControllerSection)
    metrics: MetricsSection = Field(default_factory=MetricsSection)
    criteria: dict[str, Limits] = Field(default_factory=dict)
    safety: SafetySection = Field(default_factory=SafetySection)
    timing_budget: TimingBudget = Field(default_factory=TimingBudget)
    backend: dict[str, Any] = Field(
        default_factory=dict,
        description="backend name and options (interface, channel, bitrate, ...); a "
        "station file or the command line overrides them",
    )

    @field_validator("criteria")
    @classmethod
    def _known_metrics(cls, v: dict) -> dict:
        for key in v:
            if key not in METRIC_NAMES:
                raise ValueError(f"unknown metric {short_repr(key)}; valid metrics: {', '.join(METRIC_NAMES)}")
        return v

    @model_validator(mode="before")
    @classmethod
    def _chirp_sweep(cls, data: Any) -> Any:
        # a chirp sweeps over the whole run unless told otherwise; resolved here so the record shows it
        ref = data.get("reference") if isinstance(data, dict) else None
        if isinstance(ref, dict) and ref.get("kind") == "chirp" and ref.get("sweep_s") is None:
            dur = data.get("duration_s")
            if isinstance(dur, (int, float)) and not isinstance(dur, bool):
                data = {**data, "reference": {**ref, "sweep_s": dur}}
        return data

    @model_validator(mode="after")
    def _consistent(self) -> ProfileSpec:
        cw = self.metrics.convergence_window_s
        # a run shortened with --set duration_s keeps its profile's windows: the line names the --set that fixes it
        half = f"{self.duration_s / 2:g}"
        if cw is not None and cw > self.duration_s:
            raise ValueError(
                f"metrics.convergence_window_s: must be <= duration_s ({self.duration_s:g}), got {cw:g}; a shorter "
                f"run needs a shorter window too, e.g. --set metrics.convergence_window_s={half}"
            )
        if isinstance(self.reference, TableRef) and self.reference.t_last_s < self.duration_s - 1e-9:
            raise ValueError(
                f"reference.file: the table ends at t = {self.reference.t_last_s:g} s, before duration_s "
                f"({self.duration_s:g} s)"
            )
        if self.metrics.window_s > self.duration_s:
            raise ValueError(
                f"metrics.window_s: must be <= duration_s ({self.duration_s:g}), got {self.metrics.window_s:g}; a "
                f"shorter run needs a shorter window too, e.g. --set metrics.window_s={half} (the metrics are taken "
                f"over the run's last window_s)"
            )
        ticks = self.duration_s / self.period_s
        if abs(ticks - round(ticks)) > 1e-6:
            raise ValueError(
                f"duration_s: must be a whole number of period_s ({self.period_s:g}), got {self.duration_s:g}"
            )
        return self
