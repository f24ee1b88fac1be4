"""Test profiles: the one boundary where untrusted YAML and ``--set`` overrides become immutable, validated objects.

A profile names a reference trajectory, the plant preset and overrides, sensor disturbances, the controller and
its gain overrides, the metric window, pass/fail criteria and safety limits. Nothing in the 1 kHz path reads YAML
or pydantic: the supervisor turns a :class:`Profile` into arrays before the loop starts.

Every problem is raised as one :class:`~rig.errors.ProfileError` line:
``FILE: FIELD.PATH: what was expected, got VALUE``.
"""

from __future__ import annotations

import copy
import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from rig import trajectories as T
from rig.controllers import controller_class
from rig.controllers.base import Controller, ControllerParams
from rig.drivers.plant_params import PlantParams, preset_names, preset_overrides
from rig.errors import InputError, ProfileError
from rig.metrics import METRIC_NAMES
from rig.yamlio import load_yaml_file, load_yaml_text, short_repr

SCHEMA_VERSION = 1


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class SinusoidRef(_Strict):
    """x1r = offset + A·sin(2πf·t + phase); the paper's cases use phase −π/2: x1r(0) = −A (docs/experiments.md)."""

    kind: Literal["sinusoid"]
    amplitude_m: float = Field(0.09, gt=0.0, le=1.0)
    frequency_hz: float = Field(ge=1e-4, le=20.0)
    phase_rad: float = Field(-math.pi / 2, ge=-2 * math.pi, le=2 * math.pi)
    offset_m: float = Field(0.0, ge=-1.0, le=1.0)


class SmoothedStepRef(_Strict):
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


class ChirpRef(_Strict):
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
        return T.chirp(
            t_s,
            self.amplitude_m,
            self.f0_hz,
            self.f1_hz,
            self.sweep_s,
            self.sweep == "log",
            self.phase_rad,
            self.offset_m,
        )


class SineComponent(_Strict):
    frequency_hz: float = Field(gt=0.0, le=50.0)
    amplitude_m: float = Field(gt=0.0, le=1.0)
    phase_rad: Optional[float] = Field(None, ge=-2 * math.pi, le=2 * math.pi, description="default 0")


class MultisineRef(_Strict):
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
        ph = T.schroeder_phases(np.array([self.components[i].amplitude_m for i in order]))
        out = np.empty(len(order))
        out[order] = ph
        return out

    def sample(self, t_s):
        """(N, 4) position, velocity, acceleration, jerk (SI) at ``t_s``."""
        return T.multisine(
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
        return T.common_period_s([c.frequency_hz for c in self.components], duration_s)


class TrapezoidRef(_Strict):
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
            if not -1.0 <= x <= 1.0:
                raise ValueError(f"positions_m.{i}: must be within ±1 m, got {x}")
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
        self._plan = T.jerk_plan(self.positions_m, dw, self.v_max_mps, self.a_max_mps2, self.j_max_mps3, self.repeat)
        if self.repeat and not self._plan.period_s:
            raise ValueError("repeat: the cycle has zero length (no moves and no dwell)")
        return self

    @property
    def plan(self) -> T.JerkPlan:
        return self._plan

    def sample(self, t_s):
        """(N, 4) position, velocity, acceleration, jerk (SI) at ``t_s``."""
        return T.eval_jerk_plan(self._plan, t_s)


class TableRef(_Strict):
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
        base = (info.context or {}).get("base_dir")
        p = Path(v).expanduser()
        if not p.is_absolute():
            p = Path(base or ".") / p
        p = p.resolve()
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
        self._spline = T.table_spline(t, x)
        return self

    @property
    def t_last_s(self) -> float:
        return self._spline.t_last_s

    def sample(self, t_s):
        """(N, 4) position, velocity, acceleration, jerk (SI) at ``t_s``."""
        return T.eval_table(self._spline, t_s, self.offset_m)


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
    if len(t) < T.TABLE_SPLINE_DEGREE + 1:
        raise ValueError(f"table {name}: needs at least {T.TABLE_SPLINE_DEGREE + 1} rows, got {len(t)}")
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


class _Window(_Strict):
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


class Spring(_Strict):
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


class PlantSection(_Strict):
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


class ControllerSection(_Strict):
    name: str = "baseline"
    params: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="gain overrides keyed by controller name"
    )
    warm_start: Optional[str] = Field(
        None, min_length=1, description="run directory whose controller_state.json starts θ̂ and the weights"
    )


class MetricsSection(_Strict):
    window_s: float = Field(12.0, gt=0.0, description="the paper's metric window: the last 12 s")
    convergence_window_s: Optional[float] = Field(
        None,
        gt=0.0,
        description="rolling RMS window of convergence_s; default max(2 s, one reference period): "
        "a shorter window measures the error's phase dependence, not convergence",
    )


class Limits(_Strict):
    min: Optional[float] = None
    max: Optional[float] = None

    @model_validator(mode="after")
    def _some(self):
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min ({self.min}) must be <= max ({self.max})")
        return self


class SafetySection(_Strict):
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


class ProfileSpec(_Strict):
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
        if cw is not None and cw > self.duration_s:
            raise ValueError(f"metrics.convergence_window_s: must be <= duration_s ({self.duration_s:g}), got {cw:g}")
        if isinstance(self.reference, TableRef) and self.reference.t_last_s < self.duration_s - 1e-9:
            raise ValueError(
                f"reference.file: the table ends at t = {self.reference.t_last_s:g} s, before duration_s "
                f"({self.duration_s:g} s)"
            )
        if self.metrics.window_s > self.duration_s:
            raise ValueError(
                f"metrics.window_s: must be <= duration_s ({self.duration_s:g}), got {self.metrics.window_s:g}"
            )
        ticks = self.duration_s / self.period_s
        if abs(ticks - round(ticks)) > 1e-6:
            raise ValueError(
                f"duration_s: must be a whole number of period_s ({self.period_s:g}), got {self.duration_s:g}"
            )
        return self


_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_\-]+$")
_TAGGED_NAMES = REFERENCE_KINDS + SENSOR_DISTURBANCES + LOAD_DISTURBANCES


def _fmt_loc(loc: tuple) -> str:
    parts = []
    for item in loc:
        if isinstance(item, int):
            parts.append(str(item))
        elif item in _TAGGED_NAMES:
            continue  # pydantic adds the union tag to the path; the user never wrote it
        else:
            parts.append(str(item))
    return ".".join(parts) or "(top level)"


def _fmt_error(err: dict, model: Optional[type[BaseModel]] = None) -> str:
    loc = _fmt_loc(err.get("loc", ()))
    typ = err.get("type", "")
    msg = err.get("msg", "invalid")
    if typ == "extra_forbidden":
        valid = _valid_fields(model, err.get("loc", ())[:-1]) if model else None
        hint = f"; valid fields: {', '.join(valid)}" if valid else ""
        return f"{loc}: unknown field{hint}"
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    got = err.get("input", None)
    if typ in ("missing",):
        return f"{loc}: required field missing"
    if typ == "value_error":
        return msg if loc == "(top level)" else f"{loc}: {msg}"
    if typ.startswith("union_tag") or typ == "literal_error":
        return f"{loc}: {msg}, got {short_repr(got)}" if not isinstance(got, dict) else f"{loc}: {msg}"
    if isinstance(got, (dict, list)):
        return f"{loc}: {msg}"
    return f"{loc}: {msg}, got {short_repr(got)}"


_TAGGED = {
    "sinusoid": SinusoidRef,
    "smoothed_step": SmoothedStepRef,
    "chirp": ChirpRef,
    "multisine": MultisineRef,
    "trapezoid": TrapezoidRef,
    "table": TableRef,
    "sensor_step": SensorStep,
    "sensor_sine": SensorSine,
    "force_step": ForceStep,
    "force_sine": ForceSine,
    "spring": Spring,
}


def _valid_fields(model: type[BaseModel], loc: tuple) -> Optional[list[str]]:
    """Field names valid at ``loc`` inside ``model``, for the error message; None where it cannot tell."""
    current: Any = model
    for item in loc:
        if isinstance(item, int):
            continue
        if item in _TAGGED:
            current = _TAGGED[item]
            continue
        fields = getattr(current, "model_fields", {})
        if item not in fields:
            return None
        current = _first_model(fields[item].annotation)
    fields = getattr(current, "model_fields", None)
    return sorted(fields) if fields else None


def _first_model(ann: Any) -> Any:
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in getattr(ann, "__args__", ()):
        m = _first_model(a)
        if m is not None:
            return m
    return None


def validation_message(
    e: ValidationError, source: str, prefix: str = "", model: Optional[type[BaseModel]] = None
) -> str:
    """One line for the first error of ``e``, with the count of the others."""
    errors = e.errors(include_url=False)
    first = _fmt_error(errors[0], model)
    if prefix:
        first = f"{prefix}.{first}" if not first.startswith("(top level)") else f"{prefix}: {first.split(': ', 1)[1]}"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{source}: {first}{more}".replace("\r", "\\r").replace("\n", "\\n")


# --------------------------------------------------------------------------------------------------------------
# --set overrides


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``a.b.c=value`` into its path and a YAML-parsed value; raises ProfileError on bad syntax."""
    if "=" not in text:
        raise ProfileError(f"--set {short_repr(text)}: expected KEY.PATH=VALUE")
    key, value = text.split("=", 1)
    path = key.strip().split(".")
    if not key.strip() or any(not p for p in path):
        raise ProfileError(f"--set {short_repr(text)}: expected KEY.PATH=VALUE with a non-empty dotted key")
    if len(key) > 200:
        raise ProfileError(f"--set {short_repr(key)}: a key path of {len(key)} characters is not a profile field")
    parsed = load_yaml_text(value, f"--set {key}") if value.strip() else None
    return path, parsed


def overrides_for_other_controllers(overrides: list[str] | tuple[str, ...], names: set[str]) -> list[str]:
    """The ``--set controller.params.X...`` overrides whose X is none of ``names`` (the run's controller): a single
    run would silently ignore them."""
    out = []
    for text in overrides:
        key = text.split("=", 1)[0].strip().split(".")
        if len(key) >= 3 and key[:2] == ["controller", "params"] and key[2] not in names:
            out.append(text)
    return out


def apply_overrides(data: Any, overrides: list[str]) -> Any:
    """Return a copy of ``data`` with each ``--set`` override applied (lists indexed by number)."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        set_path(data, path, value)
    return data


def set_path(data: Any, path: list[str], value: Any) -> None:
    """Set ``value`` at the dotted ``path`` inside ``data`` in place, as ``--set`` does (lists by index; missing
    mappings are created); raises ProfileError naming the path when it cannot be followed."""
    node = data
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        where = ".".join(path[: depth + 1])
        if isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if part not in node or node[part] is None:
                    if path[depth + 1].isdigit():
                        raise ProfileError(
                            f"--set {where}.{path[depth + 1]}: no such list item ({where} is not in the profile)"
                        )
                    node[part] = {}
                node = node[part]
        elif isinstance(node, list):
            if not part.isdigit():
                raise ProfileError(f"--set {where}: expected a list index, got {short_repr(part)}")
            idx = int(part)
            if idx >= len(node):
                raise ProfileError(f"--set {where}: index {idx} out of range (the list has {len(node)} items)")
            if last:
                node[idx] = value
            else:
                node = node[idx]
        else:
            raise ProfileError(f"--set {where}: cannot set a field inside a {type(node).__name__}")


class OverridesFile(_Strict):
    """An overrides file (``--set-file``): the ``--set`` overrides of a suite's ``overrides:``, kept apart from
    the profiles (``rig tune`` writes its best gains as one)."""

    schema_version: Literal[1] = 1
    description: str = ""
    overrides: list[str] = Field(min_length=1)


def load_overrides_file(path: str | Path) -> tuple[str, ...]:
    """The overrides of an overrides file, each checked for KEY.PATH=VALUE syntax; raises :class:`ProfileError`
    with one line naming the file and the item."""
    path = Path(path)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping with an overrides: list, got {type(data).__name__}")
    try:
        spec = OverridesFile(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, str(path), model=OverridesFile)) from None
    except TypeError as e:
        raise ProfileError(f"{path}: (top level): field names must be strings ({e})") from None
    for i, text in enumerate(spec.overrides):
        try:
            parse_override(text)
        except ProfileError as e:
            raise ProfileError(f"{path}: overrides.{i}: {e}") from None
    return tuple(spec.overrides)


# --------------------------------------------------------------------------------------------------------------
# plant overlays: a calibrated plant (rig identify's plant_fit.yaml) or a station's own plant


#: top-level keys of a plant overlay file: the overlay, and the provenance rig identify writes beside it (ignored)
OVERLAY_KEYS = ("plant", "identified")
#: PlantParams fields an overlay may not set: the payload is the test case's (plant.payload_kg of the profile)
_NOT_IN_OVERLAY = ("payload_kg",)


@dataclass(frozen=True)
class PlantOverlay:
    """``plant.params`` values that replace a profile's own (the command line's ``--set`` still wins)."""

    source: str
    sha256: str
    params: dict[str, Any]

    def describe(self) -> dict[str, Any]:
        return {"source": self.source, "sha256": self.sha256, "params": dict(self.params)}


def plant_overlay_from_data(data: Any, source: str, sha256: str = "", where: str = "plant") -> PlantOverlay:
    """Validate a ``plant: {params: {...}}`` section; raises :class:`ProfileError` naming ``source`` and the field.

    Each value is checked against its PlantParams field on its own (bounds, type); the merged plant is validated
    again with the profile it is applied to."""
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: {where}: expected a mapping with params:, got {type(data).__name__}")
    unknown = sorted(set(data) - {"params"})
    if unknown:
        raise ProfileError(f"{source}: {where}.{unknown[0]}: unknown field; valid fields: params")
    params = data.get("params") or {}
    if not isinstance(params, dict):
        raise ProfileError(f"{source}: {where}.params: expected a mapping of plant fields, got {params!r}")
    for key in params:
        if key in _NOT_IN_OVERLAY:
            raise ProfileError(f"{source}: {where}.params.{key}: not in an overlay (the profile's plant.payload_kg)")
    try:
        PlantParams(**params)
    except ValidationError as e:
        raise ProfileError(validation_message(e, source, prefix=f"{where}.params", model=PlantParams)) from None
    except TypeError as e:
        raise ProfileError(f"{source}: {where}.params: field names must be strings ({e})") from None
    return PlantOverlay(source, sha256, dict(params))


def load_plant_overlay(path: str | Path) -> PlantOverlay:
    """A plant overlay file (``plant_fit.yaml``: top-level ``plant:``); raises :class:`ProfileError`."""
    path = Path(path)
    if not path.is_file():
        raise ProfileError(f"{path}: no such plant overlay file")
    data = load_yaml_file(path)
    if not isinstance(data, dict) or "plant" not in data:
        raise ProfileError(f"{path}: expected a plant overlay with a top-level plant: section (rig identify's output)")
    unknown = sorted(set(data) - set(OVERLAY_KEYS))
    if unknown:
        raise ProfileError(f"{path}: {unknown[0]}: unknown top-level field; valid: {', '.join(OVERLAY_KEYS)}")
    return plant_overlay_from_data(data["plant"], str(path), hashlib.sha256(path.read_bytes()).hexdigest())


def merge_overlays(*overlays: PlantOverlay | None) -> PlantOverlay | None:
    """Later overlays win; None if none is given."""
    given = [o for o in overlays if o is not None]
    if not given:
        return None
    if len(given) == 1:
        return given[0]
    params: dict[str, Any] = {}
    for o in given:
        params.update(o.params)
    return PlantOverlay(" + ".join(o.source for o in given), ",".join(o.sha256 for o in given), params)


def apply_plant_overlay(data: Any, overlay: PlantOverlay | None) -> Any:
    """Profile data with the overlay's params merged over its ``plant.params`` (a copy)."""
    if overlay is None or not isinstance(data, dict):
        return data
    data = copy.deepcopy(data)
    plant = data.get("plant")
    if plant is None:
        plant = data["plant"] = {}
    if not isinstance(plant, dict):
        return data  # the profile's own validation reports it
    params = plant.get("params") or {}
    if isinstance(params, dict):
        plant["params"] = {**params, **overlay.params}
    return data


# --------------------------------------------------------------------------------------------------------------
# loading


@dataclass(frozen=True)
class Profile:
    """A validated profile: the spec, where it came from, and the resolved plant and controller parameters."""

    spec: ProfileSpec
    source: str
    sha256: str
    overrides: tuple[str, ...]
    plant: PlantParams
    controller_params: dict[str, ControllerParams] = field(default_factory=dict)
    plant_overlay: PlantOverlay | None = None  # --plant-fit / a station's plant: applied before the overrides

    @property
    def name(self) -> str:
        return self.spec.name

    def params_for(self, controller: str, cls: type[Controller] | None = None) -> ControllerParams:
        """The validated gains of ``controller``: the profile's ``controller.params.<name>``, looked up under the
        name given and under the class's own ``name``, or the controller's defaults."""
        cls = cls or controller_class(controller)
        for key in (controller, cls.name):
            if key in self.controller_params:
                return self.controller_params[key]
        return cls.Params()


def _resolve_plant(spec: ProfileSpec, source: str) -> PlantParams:
    merged = dict(preset_overrides(spec.plant.preset))
    merged["payload_kg"] = spec.plant.payload_kg
    for key, value in spec.plant.params.items():
        if key == "payload_kg":
            raise ProfileError(f"{source}: plant.params.payload_kg: set plant.payload_kg instead")
        merged[key] = value
    try:
        plant = PlantParams(**merged)
    except ValidationError as e:
        raise ProfileError(validation_message(e, source, prefix="plant.params", model=PlantParams)) from None
    n_sub = spec.period_s / plant.h_sim_s
    if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
        raise ProfileError(
            f"{source}: plant.params.h_sim_s: must divide period_s ({spec.period_s}) into a "
            f"whole number of steps, got {plant.h_sim_s}"
        )
    return plant


def _resolve_controllers(spec: ProfileSpec, source: str) -> dict[str, ControllerParams]:
    try:
        main = controller_class(spec.controller.name)
    except InputError as e:
        raise ProfileError(f"{source}: controller.name: {e}") from None
    out: dict[str, ControllerParams] = {}
    for cname, params in spec.controller.params.items():
        if cname == main.name:
            cls = main
        else:
            try:
                cls = controller_class(cname)
            except InputError as e:
                raise ProfileError(f"{source}: controller.params.{cname}: {e}") from None
        if not isinstance(params, dict):
            raise ProfileError(
                f"{source}: controller.params.{cname}: expected a mapping of gains, got {short_repr(params)}"
            )
        try:
            out[cname] = cls.Params(**params)
        except ValidationError as e:
            raise ProfileError(
                validation_message(e, source, prefix=f"controller.params.{cname}", model=cls.Params)
            ) from None
    return out


def _check_stroke(spec: ProfileSpec, plant: PlantParams, source: str) -> None:
    """Refuse a reference that leaves the cylinder's stroke (±stroke_m/2) anywhere in the run."""
    ref = spec.reference
    half = plant.stroke_m / 2
    if isinstance(ref, (SinusoidRef, SmoothedStepRef, ChirpRef)):
        lo, hi = ref.offset_m - ref.amplitude_m, ref.offset_m + ref.amplitude_m
        where = ""
    else:  # sampled on the run's ticks (a spline may overshoot its samples; S-curves and sums of sines peak anywhere)
        n = int(round(spec.duration_s / spec.period_s)) + 1
        t = np.arange(n) * spec.period_s
        x = np.concatenate([ref.sample(t[i : i + T.CHUNK])[:, 0] for i in range(0, n, T.CHUNK)])
        i = int(np.argmax(np.abs(x)))
        lo = hi = float(x[i])
        where = f" at t = {t[i]:g} s"
    if lo < -half - 1e-12 or hi > half + 1e-12:
        worst = lo if -lo > hi else hi
        raise ProfileError(
            f"{source}: reference: reaches x = {worst * 1e3:.1f} mm{where}, outside the stroke ±{half * 1e3:.0f} mm "
            "(plant.params.stroke_m)"
        )


def profile_from_data(
    data: Any,
    source: str,
    sha256: str = "",
    overrides: tuple[str, ...] = (),
    base_dir: Path | None = None,
    plant_overlay: PlantOverlay | None = None,
) -> Profile:
    """Validate already-parsed profile data; raises :class:`ProfileError` with one line on any problem.

    ``base_dir`` is where a relative path in the profile (a table reference's file) is looked for; default the
    current directory."""
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = ProfileSpec.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as e:
        raise ProfileError(validation_message(e, source, model=ProfileSpec)) from None
    except TypeError as e:  # keys that are not strings
        raise ProfileError(f"{source}: (top level): field names must be strings ({e})") from None
    plant = _resolve_plant(spec, source)
    _check_stroke(spec, plant, source)
    ctl = _resolve_controllers(spec, source)
    return Profile(
        spec=spec,
        source=source,
        sha256=sha256,
        overrides=tuple(overrides),
        plant=plant,
        controller_params=ctl,
        plant_overlay=plant_overlay,
    )


def load_profile_text(
    text: str,
    source: str,
    overrides: list[str] | tuple[str, ...] = (),
    plant_overlay: PlantOverlay | None = None,
) -> Profile:
    """Parse and validate profile YAML text; raises :class:`ProfileError`."""
    data = apply_plant_overlay(load_yaml_text(text, source), plant_overlay)
    data = apply_overrides(data, list(overrides)) if overrides else data
    sha = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()
    return profile_from_data(data, source, sha, tuple(overrides), plant_overlay=plant_overlay)


def load_profile(
    path: str | Path, overrides: list[str] | tuple[str, ...] = (), plant_overlay: PlantOverlay | None = None
) -> Profile:
    """Load and validate a profile file; a plant overlay (``--plant-fit``) replaces plant params of the file, then
    the ``--set`` overrides apply; raises :class:`ProfileError`."""
    path = Path(path)
    data = apply_plant_overlay(load_yaml_file(path), plant_overlay)
    if overrides:
        data = apply_overrides(data, list(overrides))
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    return profile_from_data(data, str(path), sha, tuple(overrides), base_dir=path.parent, plant_overlay=plant_overlay)
