"""The readings study: every reading of the paper that moves Table 3, over the paper's cases, controllers and seeds.

A study file (``profiles/paper/study.yaml``) names a suite (the cases), the controllers, the seeds and a list of
*readings*: named sets of controller parameters, each one way to read what the paper leaves open
(docs/readings.md). ``rig study FILE`` runs every reading × case × controller × seed in worker processes and writes
``readings.md`` and ``study.json``: per reading the ordering ARNNC < ARC < DRC per seed, ARNNC at or below the
paper, runs within 2× of the paper, runs ending ERROR, and for each case that fails a one-line physical reason
derived from the run's signals (cushion contact, estimates on their bounds, valve saturation, a limit cycle, an
interlock trip). It then applies the study's rule, stated in the file, to name the winning reading.

Each reading is applied on top of a clean base: every parameter any reading sets is first reset, for every
controller, to that controller's default, so a reading means the same thing whatever the profiles ship. The
reading ``shipped`` (``shipped: true``) applies nothing: the profiles exactly as shipped.

Two more sections: ``variants`` runs one controller (``arnnc_plus``) with each of its modifications switched off
in turn, on the shipped profiles, against the shipped ``arc`` and ``arnnc``; ``generalisation`` runs controllers on
cases beyond the paper's (other frequencies, amplitudes, payloads, the realistic valve).

Nothing here changes a plant: readings and variants are controller parameters only, and a reading that sets a
``plant.*`` field is refused.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from tqdm import tqdm

from rig import records
from rig import suite as suite_mod
from rig.controllers import controller_class
from rig.errors import InputError, ProfileError
from rig.metrics import in_window
from rig.profile import Profile, load_profile, validation_message
from rig.report import CASE_TITLES, PAPER_CONTROLLERS, PAPER_TABLE3
from rig.suite import _job, _run_in_workers, _stop_on_signals, load_suite
from rig.yamlio import load_yaml_file

STUDY_JSON = "study.json"
READINGS_MD = "readings.md"
ON_STOP_M = 0.5e-3  # within this of a stroke end the piston sits on its cushion
RULE_KEYS = ("no_error", "ordering", "within_2x", "arnnc_at_or_below_paper", "sum_log_ratio")
RULE_TEXT = {
    "no_error": "fewest runs ending ERROR",
    "ordering": "most cases × seeds with ARNNC < ARC < DRC",
    "within_2x": "most runs within 2× of the paper's s1rms",
    "arnnc_at_or_below_paper": "most cases × seeds with ARNNC at or below the paper",
    "sum_log_ratio": "smallest sum over runs of |log(sim/paper)| (closest to the paper overall)",
}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ReadingSpec(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    label: str = Field("", description="the readings.md entry it belongs to (A7, A24, ...)")
    description: str = ""
    literal: bool = Field(
        True, description="whether the reading follows the paper's literal text (false: a departure, say why)"
    )
    why: str = Field("", description="for a departure from the literal text: why one would read it so")
    shipped: bool = Field(False, description="apply nothing: the profiles as shipped")
    set: dict[str, Any] = Field(
        default_factory=dict,
        description="controller parameters set for every controller of the study; a value '$plant.payload_kg' "
        "is the case's declared payload",
    )
    set_for: dict[str, dict[str, Any]] = Field(default_factory=dict, description="parameters for one controller")

    @model_validator(mode="after")
    def _shipped_alone(self):
        if self.shipped and (self.set or self.set_for):
            raise ValueError(f"reading {self.name}: shipped: true applies nothing; drop set/set_for")
        return self


class VariantSpec(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    description: str = ""
    set: dict[str, Any] = Field(default_factory=dict)


class GeneralCase(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")
    profile: str
    description: str = ""
    overrides: list[str] = Field(
        default_factory=list,
        description="--set overrides; in controller.params.{c}.FIELD=VALUE, {c} is every controller of the section "
        "that has FIELD, and a VALUE $plant.payload_kg is the case's payload",
    )


class VariantsSpec(_Strict):
    controller: str = "arnnc_plus"
    compare: list[str] = Field(default_factory=lambda: ["arc", "arnnc"])
    items: list[VariantSpec] = Field(default_factory=list)
    extra_cases: list[GeneralCase] = Field(
        default_factory=list, description="cases beyond the suite's (long runs, heavy loads) every variant also runs"
    )
    extra_seeds: list[int] = Field(default_factory=lambda: [1])


class GeneralisationSpec(_Strict):
    controllers: list[str] = Field(default_factory=lambda: ["arc", "arnnc", "arnnc_plus"])
    seeds: list[int] = Field(default_factory=lambda: [1])
    cases: list[GeneralCase] = Field(default_factory=list)


class WarmStartSpec(_Strict):
    """Warm start against cold: per case, controller and seed a training run (seed + ``train_seed_offset``) leaves
    its learned state; a cold run and a run warm-started from that state (both with the seed) are compared over the
    first reference period, over 0–10 s and over the final metric window."""

    controllers: list[str] = Field(default_factory=lambda: ["arnnc"], min_length=1)
    cases: list[str] = Field(min_length=1, description="names of the suite's profiles")
    seeds: list[int] = Field(default_factory=lambda: [1, 2, 3], min_length=1)
    train_seed_offset: int = Field(100, ge=1)
    goal_ratio: float = Field(5.0, gt=0.0, description="cold/warm first-period s1rms to reach on every seed")
    final_tolerance: float = Field(0.02, ge=0.0, description="warm's final-window s1rms may exceed cold's by this")


class StudySpec(_Strict):
    schema_version: int = Field(ge=1, le=1)
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    suite: str = Field(description="the suite file whose profiles are the cases (relative to the study file)")
    controllers: list[str] = Field(default_factory=lambda: list(PAPER_CONTROLLERS), min_length=1)
    seeds: list[int] = Field(default_factory=lambda: [1, 2, 3], min_length=1)
    rule: list[Literal["no_error", "ordering", "within_2x", "arnnc_at_or_below_paper", "sum_log_ratio"]] = Field(
        default_factory=lambda: ["no_error", "ordering", "within_2x", "arnnc_at_or_below_paper"],
        min_length=1,
        description="how the defaults are chosen: readings ranked by these keys in turn",
    )
    readings: list[ReadingSpec] = Field(min_length=1)
    variants: Optional[VariantsSpec] = None
    generalisation: Optional[GeneralisationSpec] = None
    warm_start: Optional[WarmStartSpec] = None

    @model_validator(mode="after")
    def _unique(self):
        names = [r.name for r in self.readings]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"readings: two readings share the name {sorted(dup)[0]!r}")
        if any(s < 0 for s in self.seeds):
            raise ValueError("seeds: must be >= 0")
        return self


@dataclass(frozen=True)
class Study:
    spec: StudySpec
    source: Path
    cases: tuple[Profile, ...]


def load_study(path: str | Path) -> Study:
    """Load and check a study file: the suite, every controller and every parameter a reading sets (validated by
    the controller's own ``Params`` on every case). Raises :class:`ProfileError` with one line."""
    path = Path(path)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = StudySpec(**data)
    except ValidationError as e:
        raise ProfileError(validation_message(e, str(path), model=StudySpec)) from None
    suite_path = path.parent / spec.suite
    if not suite_path.is_file():
        raise ProfileError(f"{path}: suite: no such suite file {spec.suite!r} (looked for {suite_path})")
    suite = load_suite(suite_path)
    ctls = list(spec.controllers)
    if spec.variants:
        ctls += [spec.variants.controller, *spec.variants.compare]
    if spec.generalisation:
        ctls += spec.generalisation.controllers
    if spec.warm_start:
        ctls += spec.warm_start.controllers
    for c in ctls:
        try:
            controller_class(c)
        except InputError as e:
            raise ProfileError(f"{path}: controllers: {e}") from None
    study = Study(spec, path, suite.profiles)
    if spec.warm_start:
        known = {p.name for p in study.cases}
        for c in spec.warm_start.cases:
            if c not in known:
                raise ProfileError(f"{path}: warm_start.cases: {c!r} is not a case of {spec.suite}")
    # every reading on every case must validate now, not in run 600
    for r in spec.readings:
        for prof in study.cases:
            try:
                load_profile(prof.source, reading_overrides(study, r, prof))
            except ProfileError as e:
                raise ProfileError(f"{path}: readings.{r.name}: {e}") from None
    if spec.variants:
        for v in spec.variants.items:
            over = [f"controller.params.{spec.variants.controller}.{k}={_yaml(val)}" for k, val in v.set.items()]
            try:
                load_profile(study.cases[0].source, over)
            except ProfileError as e:
                raise ProfileError(f"{path}: variants.{v.name}: {e}") from None
    if spec.generalisation:
        for g in spec.generalisation.cases:
            p = path.parent / g.profile
            if not p.is_file():
                raise ProfileError(f"{path}: generalisation.{g.name}: no such profile {g.profile!r}")
            try:
                general_overrides(spec.generalisation.controllers, g, p)
            except ProfileError as e:
                raise ProfileError(f"{path}: generalisation.{g.name}: {e}") from None
    return study


def _yaml(v: Any) -> str:
    """A value as the YAML text of a ``--set`` override."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml(x) for x in v) + "]"
    return str(v)


def _resolve(value: Any, prof: Profile) -> Any:
    if isinstance(value, str) and value.startswith("$"):
        if value == "$plant.payload_kg":
            return prof.spec.plant.payload_kg
        raise ProfileError(f"unknown reference {value!r}; only $plant.payload_kg (the payload the case declares)")
    return value


def general_overrides(controllers: list[str], case: GeneralCase, profile_path: Path) -> tuple[str, ...]:
    """A generalisation case's overrides with ``{c}`` expanded and ``$plant.payload_kg`` resolved; the result is
    validated by loading the profile with it (raises :class:`ProfileError`)."""
    plain = [o for o in case.overrides if "{c}" not in o and "=$" not in o]
    prof = load_profile(profile_path, plain)
    out = list(plain)
    for o in case.overrides:
        if "{c}" not in o and "=$" in o:
            key, _, value = o.partition("=")
            out.append(f"{key}={_yaml(_resolve(value.strip(), prof))}")
    for o in case.overrides:
        if "{c}" not in o:
            continue
        key, _, value = o.partition("=")
        field = key.rsplit(".", 1)[-1]
        for c in controllers:
            if field in controller_class(c).Params.model_fields:
                out.append(f"{key.replace('{c}', c)}={_yaml(_resolve(value.strip(), prof))}")
    load_profile(profile_path, out)
    return tuple(out)


def reading_overrides(study: Study, reading: ReadingSpec, prof: Profile) -> list[str]:
    """The ``--set`` overrides that apply ``reading`` to case ``prof``: every parameter any reading of the study
    touches reset to the controller's default, then the reading's own values."""
    if reading.shipped:
        return []
    touched: set[str] = set()
    for r in study.spec.readings:
        touched |= set(r.set)
        for d in r.set_for.values():
            touched |= set(d)
    out = []
    for c in study.spec.controllers:
        cls = controller_class(c)
        defaults = cls.Params().model_dump()
        own = {**reading.set, **reading.set_for.get(c, {})}
        for key in sorted(touched):
            if key in own:
                out.append(f"controller.params.{c}.{key}={_yaml(_resolve(own[key], prof))}")
            elif key in defaults:
                out.append(f"controller.params.{c}.{key}={_yaml(defaults[key])}")
    for c in reading.set_for:
        if c not in study.spec.controllers:
            raise ProfileError(f"readings.{reading.name}.set_for.{c}: not a controller of the study")
    return out


# ---------------------------------------------------------------------------------------------------------------
# one run and its physical signature


def signature(out_dir: Path, record: dict[str, Any]) -> dict[str, Any]:
    """What the run's signals say about why it did what it did, over the metric window (the last ``window_s``).

    Fractions of the window are in [0, 1]. ``on_stop``: the true piston within 0.5 mm of a stroke end;
    ``valve_sat``: the command at 0 or 10 V; ``p_clip``: the virtual control p on its guard; ``theta_bound``: per
    θ̂ entry, the fraction on a bound (and which); ``w_bound``: the largest fraction of q-network weights on ±δq at
    the end; ``hf``: the share of the error's power above 2 Hz (a limit cycle, not tracking); ``bias``: mean/rms
    of s1; ``peak_at_reversal``: whether the largest error is within 0.1 s of a reference velocity reversal.
    """
    import pyarrow.parquet as pq

    sig = out_dir / "signals.parquet"
    if not sig.exists():
        return {}
    prof = record.get("profile", {}).get("loaded", {})
    duration = float(prof.get("duration_s", 0.0))
    window = float(prof.get("metrics", {}).get("window_s", 12.0))
    cols = set(pq.read_schema(sig).names)
    want = ["t_s", "s1_mm", "u_v", "true_x_m", "true_v_mps", "true_s1_mm", "ref_v_mps", "ctrl_s3_bar"]
    want += ["ctrl_p_clipped", "ctrl_adapt_frozen"]
    want += [c for c in cols if c.startswith("ctrl_theta")]
    t = pq.read_table(sig, columns=[c for c in want if c in cols])
    d = {c: t.column(c).to_numpy() for c in t.column_names}
    ts = d["t_s"]
    if len(ts) == 0:
        return {}
    sel = in_window(ts, duration, window) if duration else np.ones(len(ts), bool)
    if not np.any(sel):
        sel = ts >= ts[-1] - window
    out: dict[str, Any] = {"window_s": [float(ts[sel][0]), float(ts[sel][-1])]}
    # the early error, for warm starts: over the first reference period and over 0–10 s
    ref = prof.get("reference", {})
    period = 1.0 / ref["frequency_hz"] if ref.get("frequency_hz") else ref.get("period_s")
    full = d["s1_mm"]
    for key, end in (("s1rms_first_period_mm", period), ("s1rms_0_10s_mm", 10.0)):
        m = ts <= end + 1e-9 if end else None
        if m is not None and ts[-1] >= end - 2e-3 and np.any(m):
            out[key] = float(np.sqrt(np.mean(full[m] ** 2)))
    s1 = d["s1_mm"][sel]
    rms = float(np.sqrt(np.mean(s1 * s1)))
    out["bias"] = float(np.mean(s1)) / rms if rms > 0 else 0.0
    out["mean_mm"] = float(np.mean(s1))
    out["valve_sat"] = float(np.mean((d["u_v"][sel] <= 0.0) | (d["u_v"][sel] >= 10.0)))
    stroke = float(record.get("backend", {}).get("plant", {}).get("stroke_m", 0.0) or 0.0)
    if "true_x_m" in d and stroke > 0:
        x = d["true_x_m"][sel]
        out["on_stop_low"] = float(np.mean(x <= -stroke / 2 + ON_STOP_M))
        out["on_stop_high"] = float(np.mean(x >= stroke / 2 - ON_STOP_M))
        xa = d["true_x_m"]
        out["on_stop_run"] = float(np.mean(np.abs(xa) >= stroke / 2 - ON_STOP_M))
    if "ctrl_p_clipped" in d:
        out["p_clip"] = float(np.mean(d["ctrl_p_clipped"][sel]))
    if "ctrl_adapt_frozen" in d:
        out["frozen"] = float(np.mean(d["ctrl_adapt_frozen"][sel]))
    # the error's spectrum: power above 2 Hz is oscillation, not tracking
    # the error's spectrum (of the true position where there is one: no quantisation noise): an oscillation is a
    # narrow peak above 3 Hz, far above every reference harmonic that matters
    e = d["true_s1_mm"][sel] if "true_s1_mm" in d else s1
    n = len(e)
    if n > 64:
        spec = np.abs(np.fft.rfft(e - np.mean(e))) ** 2
        f = np.fft.rfftfreq(n, float(np.median(np.diff(ts))))
        tot = float(np.sum(spec[1:]))
        if tot > 0:
            hi = f > 3.0
            out["hf"] = float(np.sum(spec[hi]) / tot)
            k = int(np.argmax(np.where(hi, spec, 0.0)))
            out["f_osc_hz"] = float(f[k])
            out["osc"] = float(np.sum(spec[np.abs(f - f[k]) <= 0.5]) / tot)
    if "true_v_mps" in d and "ref_v_mps" in d:
        v, vr = np.abs(d["true_v_mps"][sel]), np.abs(d["ref_v_mps"][sel])
        moving, resting = vr > 5e-3, vr < 1e-4
        out["stick"] = float(np.mean(v[moving] < 1e-3)) if np.any(moving) else 0.0
        # hunting needs a reference that really rests (the step's plateaus), not a sinusoid's instant of reversal
        out["hunt"] = float(np.mean(v[resting] > 5e-3)) if np.mean(resting) >= 0.05 else 0.0
    if "ctrl_s3_bar" in d:
        out["s3_rms_bar"] = float(np.sqrt(np.mean(d["ctrl_s3_bar"][sel] ** 2)))
    i = int(np.argmax(np.abs(s1)))
    if "ref_v_mps" in d:
        v = d["ref_v_mps"][sel]
        rev = np.nonzero(np.diff(np.sign(v)) != 0)[0]
        tw = ts[sel]
        out["peak_at_reversal"] = bool(len(rev) and np.min(np.abs(tw[rev] - tw[i])) <= 0.1)
        out["peak_s"] = float(tw[i])
        if len(rev):
            half = min(0.5, period / 8.0) if period else 0.25  # the zone around a reversal: an eighth of a period
            near = np.min(np.abs(tw[:, None] - tw[rev][None, :]), axis=1) <= half
            if 0 < np.mean(near) < 1:
                out["reversal_half_s"] = half
                out["reversal_time"] = float(np.mean(near))
                out["reversal_power"] = float(np.sum(s1[near] ** 2) / max(np.sum(s1 * s1), 1e-30))
        rest = np.abs(v) < 1e-4
        if 0.05 <= np.mean(rest) < 1:
            out["rest_time"] = float(np.mean(rest))
            out["rest_power"] = float(np.sum(s1[rest] ** 2) / max(np.sum(s1 * s1), 1e-30))
    bounds = _theta_bounds(record)
    if bounds is not None:
        lo, hi = bounds
        tb = {}
        for j in range(4):
            col = f"ctrl_theta{j + 1}"
            if col not in d:
                continue
            th = d[col][sel]
            at_lo = float(np.mean(th <= lo[j] + 1e-9 * max(1.0, abs(lo[j]))))
            at_hi = float(np.mean(th >= hi[j] - 1e-9 * max(1.0, abs(hi[j]))))
            if max(at_lo, at_hi) > 0:
                tb[f"theta{j + 1}"] = ["min", at_lo] if at_lo >= at_hi else ["max", at_hi]
        out["theta_bound"] = tb
    state = out_dir / "controller_state.json"
    cp = record.get("controller", {}).get("params", {})
    if state.exists() and "delta_q" in cp:
        import json

        st = json.loads(state.read_text())
        wq = np.abs(np.asarray(st.get("wq") or [], dtype=float))
        if len(wq):
            out["w_bound"] = float(np.mean(wq >= cp["delta_q"] * (1 - 1e-9)))
    return out


def _theta_bounds(record: dict[str, Any]) -> tuple[list[float], list[float]] | None:
    c = record.get("controller", {})
    try:
        cls = controller_class(c.get("name", ""))
        params = cls.Params(**c.get("params", {}))
    except Exception:  # noqa: BLE001 - a controller without θ bounds has none to report
        return None
    design = getattr(params, "theta_design", None)
    if design is None:
        return None
    _, lo, hi = design()
    return lo, hi


def physical_reason(sig: dict[str, Any], outcome: str, reason: str) -> str:
    """One line on what the run's signals show, most telling first (the rule of thumb is stated, not tuned)."""
    if outcome == "ERROR":
        return f"ended ERROR: {reason.split(' at t = ')[0]}" + (
            f" at t = {reason.split(' at t = ')[1]}" if " at t = " in reason else ""
        )
    if not sig:
        return "no signals"
    parts = []
    stop = max(sig.get("on_stop_low", 0.0), sig.get("on_stop_high", 0.0))
    if stop >= 0.01:
        where = "bottom" if sig.get("on_stop_low", 0) >= sig.get("on_stop_high", 0) else "top"
        parts.append(f"on the {where} cushion {stop:.0%} of the window")
    if sig.get("osc", 0.0) >= 0.2:
        parts.append(f"an oscillation at {sig['f_osc_hz']:.1f} Hz holds {sig['osc']:.0%} of the error's power")
    elif sig.get("hf", 0.0) >= 0.5:
        parts.append(f"{sig['hf']:.0%} of the error's power above 3 Hz, no single peak (noise, chatter)")
    sat = [f"θ̂{k[-1]} at its {b}" for k, (b, frac) in sig.get("theta_bound", {}).items() if frac >= 0.5]
    if sat:
        parts.append(", ".join(sat))
    if abs(sig.get("bias", 0.0)) >= 0.7:
        parts.append(f"a steady offset (mean s1 {sig['mean_mm']:+.2f} mm)")
    if sig.get("valve_sat", 0.0) >= 0.02:
        parts.append(f"valve saturated {sig['valve_sat']:.0%} of the window")
    if sig.get("w_bound", 0.0) >= 0.1:
        parts.append(f"{sig['w_bound']:.0%} of the q-network weights on their bound")
    if sig.get("hunt", 0.0) >= 0.05:
        parts.append(f"hunts while the reference rests (moving {sig['hunt']:.0%} of that time: stiction and integral)")
    if sig.get("stick", 0.0) >= 0.05:
        parts.append(f"stuck {sig['stick']:.0%} of the time the reference moves (stiction)")
    if sig.get("s3_rms_bar", 0.0) >= 0.1:
        parts.append(f"pressure error s3 {sig['s3_rms_bar']:.2f} bar rms")
    rp, rt = sig.get("reversal_power", 0.0), sig.get("reversal_time", 1.0)
    if rp >= 0.5 and rp >= 2 * rt:
        parts.append(
            f"{rp:.0%} of the error's power within {sig.get('reversal_half_s', 0.25):g} s of a velocity reversal "
            f"({rt:.0%} of the time): friction and the network at the reversals"
        )
    qp, qt = sig.get("rest_power", 0.0), sig.get("rest_time", 1.0)
    if qp >= 0.5 and qp >= 1.5 * qt:
        parts.append(f"{qp:.0%} of the error's power while the reference rests ({qt:.0%} of the time): settling")
    if not parts and sig.get("peak_at_reversal"):
        parts.append("the largest error at a velocity reversal (stick-slip)")
    if not parts:
        parts.append("a periodic residual error (no saturation, contact, oscillation or stick)")
    return "; ".join(parts)


def _study_job(
    profile_path: str,
    overrides: tuple[str, ...],
    controller: str,
    seed: int,
    out_dir: str,
    keep_signals: bool,
) -> dict[str, Any]:
    """One run (in a worker): its summary row plus its signature; the signals are dropped unless kept."""
    import json

    row = _job(profile_path, overrides, controller, seed, out_dir, rerun="off")
    od = Path(out_dir)
    rec_path = od / "record.json"
    sig: dict[str, Any] = {}
    if rec_path.exists():
        try:
            sig = signature(od, json.loads(rec_path.read_text()))
        except Exception as e:  # noqa: BLE001 - a signature is evidence, never a reason to lose the run
            sig = {"error": f"{type(e).__name__}: {e}"}
    row["signature"] = sig
    row["seed"] = seed
    row.pop("measurements", None)
    if not keep_signals:
        for name in ("signals.parquet", "timing.parquet"):
            with _suppress():
                (od / name).unlink()
    return row


class _suppress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return exc[0] is not None and issubclass(exc[0], OSError)


# ---------------------------------------------------------------------------------------------------------------
# planning and running


@dataclass(frozen=True)
class Task:
    section: str  # readings | variants | generalisation
    group: str  # the reading, variant or generalisation case
    case: str
    controller: str
    seed: int
    profile_path: str
    overrides: tuple[str, ...]
    role: str = ""  # warm_start: train | cold | warm
    warm_from: str = ""  # the key of the task whose learned state a warm run starts from

    @property
    def key(self) -> str:
        role = f"_{self.role}" if self.role else ""
        return f"{self.section}/{self.group}/{self.case}_{self.controller}_s{self.seed}{role}"


ALL_SECTIONS = ("readings", "variants", "generalisation", "warm_start")


def plan(study: Study, sections: tuple[str, ...] = ALL_SECTIONS) -> list[Task]:
    spec = study.spec
    tasks: list[Task] = []
    if "readings" in sections:
        for r in spec.readings:
            for prof in study.cases:
                over = tuple(reading_overrides(study, r, prof))
                for c in spec.controllers:
                    for s in spec.seeds:
                        tasks.append(Task("readings", r.name, prof.name, c, s, prof.source, over))
    if "variants" in sections and spec.variants:
        v = spec.variants
        for item in v.items:
            over = tuple(f"controller.params.{v.controller}.{k}={_yaml(val)}" for k, val in item.set.items())
            for prof in study.cases:
                for s in spec.seeds:
                    tasks.append(Task("variants", item.name, prof.name, v.controller, s, prof.source, over))
        for prof in study.cases:
            for c in v.compare:
                for s in spec.seeds:
                    tasks.append(Task("variants", "compare", prof.name, c, s, prof.source, ()))
        for case in v.extra_cases:
            src = study.source.parent / case.profile
            base = general_overrides([v.controller], case, src)
            for item in v.items:
                over = base + tuple(f"controller.params.{v.controller}.{k}={_yaml(x)}" for k, x in item.set.items())
                for s in v.extra_seeds:
                    tasks.append(Task("variants_extra", item.name, case.name, v.controller, s, str(src), over))
    if "generalisation" in sections and spec.generalisation:
        g = spec.generalisation
        for case in g.cases:
            src = study.source.parent / case.profile
            over = general_overrides(g.controllers, case, src)
            for c in g.controllers:
                for s in g.seeds:
                    tasks.append(Task("generalisation", case.name, case.name, c, s, str(src), over))
    if "warm_start" in sections and spec.warm_start:
        w = spec.warm_start
        by_name = {p.name: p for p in study.cases}
        for name in w.cases:
            prof = by_name[name]
            for c in w.controllers:
                for s in w.seeds:
                    train = Task("warm_start", "warm_start", name, c, s + w.train_seed_offset, prof.source, (), "train")
                    cold = Task("warm_start", "warm_start", name, c, s, prof.source, (), "cold")
                    warm = Task("warm_start", "warm_start", name, c, s, prof.source, (), "warm", train.key)
                    tasks += [train, cold, warm]
    return tasks


def run_study(
    study: Study,
    out_dir: Path,
    jobs: int = 2,
    sections: tuple[str, ...] = ALL_SECTIONS,
    keep_signals: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the study's tasks (``jobs`` worker processes) and write ``study.json`` and ``readings.md``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks = plan(study, sections)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    interrupted = False
    bar = tqdm(total=len(tasks), desc=f"study {study.spec.name}", unit="run", file=sys.stderr, disable=not progress)
    runs_dir = out_dir / "runs"

    def args_of(t: Task) -> tuple:
        over = t.overrides
        if t.warm_from:
            over = (*over, f"controller.warm_start={runs_dir / t.warm_from}")
        return (t.profile_path, over, t.controller, t.seed, str(runs_dir / t.key), keep_signals)

    by_dir = {str(runs_dir / t.key): t for t in tasks}

    def add(row: dict[str, Any]) -> None:
        t = by_dir.get(row["out_dir"])
        if t is not None:
            row.update(section=t.section, group=t.group, case=t.case, role=t.role)
        rows.append(row)
        bar.update(1)

    # warm runs start from a training run's learned state: they go in a second wave
    waves = [[t for t in tasks if not t.warm_from], [t for t in tasks if t.warm_from]]
    suite_mod._STOPPING = False
    try:
        for wave in waves:
            if interrupted or not wave:
                continue
            if jobs <= 1:
                with _stop_on_signals():
                    for t in wave:
                        try:
                            add(_study_job(*args_of(t)))
                        except KeyboardInterrupt:  # between two runs
                            interrupted = True
                            break
                        if suite_mod._STOPPING:
                            interrupted = True
                            break
            else:
                # the suite's own worker path: owned workers, Ctrl-C/SIGTERM end every run under way with its record
                interrupted = _run_in_workers([args_of(t) for t in wave], jobs, add, fn=_study_job)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    result = {
        "study": study.spec.name,
        "source": str(study.source),
        "seeds": study.spec.seeds,
        "controllers": study.spec.controllers,
        "rule": study.spec.rule,
        "jobs": jobs,
        "runs_planned": len(tasks),
        "runs": rows,
        "wall_s": wall,
        "run_wall_sum_s": float(sum(r.get("wall_s", 0.0) for r in rows)),
        "run_wall_median_s": float(np.median([r.get("wall_s", 0.0) for r in rows])) if rows else 0.0,
        "interrupted": interrupted,
        "started_utc": records.utc_now(),
        "host_cpus": os.cpu_count(),
    }
    result["analysis"] = analyse(study, rows)
    records.write_json(out_dir / STUDY_JSON, result)
    records.write_text(out_dir / READINGS_MD, readings_markdown(study, result))
    return result


def report_again(study: Study, out_dir: Path) -> dict[str, Any]:
    """Analyse an earlier study's ``study.json`` again (e.g. after editing the rule) and rewrite ``readings.md``;
    raises :class:`InputError` if there is none."""
    import json

    path = Path(out_dir) / STUDY_JSON
    if not path.is_file():
        raise InputError(f"--report {out_dir}: no {STUDY_JSON} there")
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"--report {path}: not a readable JSON file ({e})") from None
    result["analysis"] = analyse(study, result["runs"])
    result["rule"] = study.spec.rule
    records.write_json(path, result)
    records.write_text(Path(out_dir) / READINGS_MD, readings_markdown(study, result))
    return result


# ---------------------------------------------------------------------------------------------------------------
# analysis


def _paper(case: str, c: str) -> float | None:
    v = PAPER_TABLE3.get(case, {}).get(c)
    return v[0] if v else None


def _s1(row: dict[str, Any] | None) -> float | None:
    if row is None or row["outcome"] not in ("PASS", "FAIL"):
        return None
    return (row.get("metrics") or {}).get("s1rms_mm")


def reading_stats(rows: list[dict[str, Any]], cases: list[str], seeds: list[int], ctls: list[str]) -> dict[str, Any]:
    """Counts and per-case findings of one reading's runs (``rows``: case × controller × seed)."""
    idx = {(r["case"], r["controller"], r["seed"]): r for r in rows}
    order_per_seed = {}
    below_per_seed = {}
    within = 0
    total = 0
    errors = 0
    log_ratio = 0.0
    fails: dict[str, list[str]] = {}
    for s in seeds:
        order_per_seed[s] = 0
        below_per_seed[s] = 0
    for case in cases:
        for s in seeds:
            v = {c: _s1(idx.get((case, c, s))) for c in ctls}
            for c in ctls:
                r = idx.get((case, c, s))
                if r is None:
                    continue
                total += 1
                if r["outcome"] not in ("PASS", "FAIL"):
                    errors += 1
                    fails.setdefault(case, []).append(f"{c} s{s} {r['outcome']}")
                    log_ratio += math.log(1e3)
                    continue
                p = _paper(case, c)
                if p and v[c] is not None:
                    log_ratio += abs(math.log(v[c] / p))
                    within += v[c] <= 2 * p
            if all(c in v for c in PAPER_CONTROLLERS):
                a, b, d = v["arnnc"], v["arc"], v["drc"]
                if None not in (a, b, d) and a < b < d:
                    order_per_seed[s] += 1
                elif None not in (a, b, d):
                    fails.setdefault(case, []).append(f"s{s} order")
                pa = _paper(case, "arnnc")
                if v.get("arnnc") is not None and pa is not None:
                    if v["arnnc"] <= pa:
                        below_per_seed[s] += 1
    return {
        "ordering_per_seed": order_per_seed,
        "ordering": sum(order_per_seed.values()),
        "arnnc_at_or_below_paper_per_seed": below_per_seed,
        "arnnc_at_or_below_paper": sum(below_per_seed.values()),
        "within_2x": within,
        "runs": total,
        "errors": errors,
        "sum_log_ratio": log_ratio,
    }


def case_findings(rows: list[dict[str, Any]], case: str, seeds: list[int], ctls: list[str]) -> dict[str, Any] | None:
    """Why a case fails under one reading, or None if it does not: the failed checks and, for the run that fails
    worst, a physical reason from its signature."""
    idx = {(r["controller"], r["seed"]): r for r in rows if r["case"] == case}
    failed: list[str] = []
    worst: tuple[float, dict[str, Any]] | None = None
    for s in seeds:
        v = {c: _s1(idx.get((c, s))) for c in ctls}
        for c in ctls:
            r = idx.get((c, s))
            if r is None:
                continue
            p = _paper(case, c)
            if r["outcome"] not in ("PASS", "FAIL"):
                failed.append(f"{c.upper()} ERROR (s{s})")
                worst = (math.inf, r) if worst is None or worst[0] < math.inf else worst
                continue
            if p and v[c] is not None and v[c] > 2 * p:
                failed.append(f"{c.upper()} > 2× paper (s{s})")
                score = v[c] / p
                if worst is None or score > worst[0]:
                    worst = (score, r)
        if all(c in v for c in PAPER_CONTROLLERS) and None not in v.values():
            a, b, d = v["arnnc"], v["arc"], v["drc"]
            if not a < b < d:
                pair = "ARNNC ≥ ARC" if a >= b else "ARC ≥ DRC"
                failed.append(f"{pair} (s{s})")
                loser = "arnnc" if a >= b else "arc"
                if worst is None:
                    worst = (0.0, idx[(loser, s)])
        pa = _paper(case, "arnnc")
        if v.get("arnnc") is not None and pa is not None and v["arnnc"] > pa:
            failed.append(f"ARNNC > paper (s{s})")
            if worst is None:
                worst = (0.0, idx[("arnnc", s)])
    if not failed:
        return None
    r = worst[1] if worst else None
    why = physical_reason(r.get("signature", {}), r["outcome"], r.get("reason", "")) if r else ""
    return {
        "failed": _compress(failed),
        "run": f"{r['controller']} s{r['seed']}" if r else "",
        "s1rms_mm": _s1(r) if r else None,
        "paper_mm": _paper(case, r["controller"]) if r else None,
        "why": why,
    }


def _compress(items: list[str]) -> list[str]:
    """'ARNNC > paper (s1)', 'ARNNC > paper (s2)' -> 'ARNNC > paper (s1, s2)'."""
    groups: dict[str, list[str]] = {}
    for it in items:
        head, _, seed = it.rpartition(" (")
        groups.setdefault(head, []).append(seed.rstrip(")"))
    return [f"{h} ({', '.join(s)})" for h, s in groups.items()]


def rank_key(stats: dict[str, Any], rule: list[str]) -> tuple:
    """Sort key of a reading under ``rule`` (smaller is better)."""
    key = []
    for k in rule:
        if k == "no_error":
            key.append(stats["errors"])
        elif k == "sum_log_ratio":
            key.append(stats["sum_log_ratio"])
        else:
            key.append(-stats[k])
    return tuple(key)


def analyse(study: Study, rows: list[dict[str, Any]]) -> dict[str, Any]:
    spec = study.spec
    cases = [p.name for p in study.cases]
    out: dict[str, Any] = {"readings": {}, "variants": None, "generalisation": None}
    rr = [r for r in rows if r.get("section") == "readings"]
    for reading in spec.readings:
        mine = [r for r in rr if r.get("group") == reading.name]
        if not mine:
            continue
        stats = reading_stats(mine, cases, spec.seeds, spec.controllers)
        stats["cases"] = {c: case_findings(mine, c, spec.seeds, spec.controllers) for c in cases}
        stats["s1rms_median"] = {
            c: {k: _median([_s1(r) for r in mine if r["case"] == c and r["controller"] == k]) for k in spec.controllers}
            for c in cases
        }
        out["readings"][reading.name] = stats
    if out["readings"]:
        ranked = sorted(out["readings"], key=lambda n: rank_key(out["readings"][n], spec.rule))
        ranked = [n for n in ranked if not _reading(spec, n).shipped] + [n for n in ranked if _reading(spec, n).shipped]
        out["ranking"] = ranked
        out["winner"] = ranked[0]
        out["shipped_differs"] = shipped_differences(study, _reading(spec, ranked[0]))
    vr = [r for r in rows if r.get("section") == "variants"]
    if vr and spec.variants:
        out["variants"] = _variants(spec, cases, vr)
        xr = [r for r in rows if r.get("section") == "variants_extra"]
        out["variants_extra"] = {
            item.name: {
                c.name: _median([_s1(r) for r in xr if r["group"] == item.name and r["case"] == c.name])
                for c in spec.variants.extra_cases
            }
            for item in spec.variants.items
        }
    gr = [r for r in rows if r.get("section") == "generalisation"]
    if gr and spec.generalisation:
        out["generalisation"] = {
            g.name: {
                c: _median([_s1(r) for r in gr if r["group"] == g.name and r["controller"] == c])
                for c in spec.generalisation.controllers
            }
            | {
                "errors": [
                    f"{r['controller']} s{r['seed']}: "
                    + physical_reason(r.get("signature", {}), r["outcome"], r["reason"])
                    for r in gr
                    if r["group"] == g.name and r["outcome"] not in ("PASS", "FAIL")
                ]
            }
            for g in spec.generalisation.cases
        }
    wr = [r for r in rows if r.get("section") == "warm_start"]
    if wr and spec.warm_start:
        out["warm_start"] = _warm(spec.warm_start, wr)
    return out


def _warm(w: WarmStartSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    idx = {(r["case"], r["controller"], r["seed"], r.get("role")): r for r in rows}
    res: dict[str, Any] = {}
    for case in w.cases:
        for c in w.controllers:
            per_seed = []
            for s in w.seeds:
                cold, warm = idx.get((case, c, s, "cold")), idx.get((case, c, s, "warm"))
                if cold is None or warm is None or _s1(cold) is None or _s1(warm) is None:
                    per_seed.append({"seed": s, "error": (warm or cold or {}).get("reason", "missing")})
                    continue
                sc, sw = cold.get("signature", {}), warm.get("signature", {})
                fp_c, fp_w = sc.get("s1rms_first_period_mm"), sw.get("s1rms_first_period_mm")
                e_c, e_w = sc.get("s1rms_0_10s_mm"), sw.get("s1rms_0_10s_mm")
                fin_c, fin_w = _s1(cold), _s1(warm)
                per_seed.append(
                    {
                        "seed": s,
                        "first_period": [fp_c, fp_w],
                        "first_period_ratio": fp_c / fp_w if fp_c and fp_w else None,
                        "0_10s": [e_c, e_w],
                        "0_10s_ratio": e_c / e_w if e_c and e_w else None,
                        "final": [fin_c, fin_w],
                        "final_change": fin_w / fin_c - 1.0 if fin_c else None,
                    }
                )
            ok = [p for p in per_seed if "error" not in p]
            met = bool(ok) and len(ok) == len(per_seed)
            met = met and all((p["first_period_ratio"] or 0) >= w.goal_ratio for p in ok)
            met = met and all((p["final_change"] or 0) <= w.final_tolerance for p in ok)
            res[f"{case}|{c}"] = {"case": case, "controller": c, "seeds": per_seed, "goal_met": met}
    return res


def _reading(spec: StudySpec, name: str) -> ReadingSpec:
    return next(r for r in spec.readings if r.name == name)


def shipped_differences(study: Study, reading: ReadingSpec) -> list[str]:
    """Where the profiles as shipped differ from ``reading`` (controller parameters per case): empty when
    ``profiles/paper/`` ships it."""
    diffs = []
    for prof in study.cases:
        applied = load_profile(prof.source, reading_overrides(study, reading, prof))
        shipped = load_profile(prof.source)
        for c in study.spec.controllers:
            a = applied.params_for(c).model_dump()
            b = shipped.params_for(c).model_dump()
            for k in sorted(a):
                if a[k] != b[k]:
                    diffs.append(f"{prof.name}: {c}.{k} is {_yaml(b[k])}, the reading has {_yaml(a[k])}")
    return diffs


def _median(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.median(v)) if v else None


def _variants(spec: StudySpec, cases: list[str], rows: list[dict[str, Any]]) -> dict[str, Any]:
    v = spec.variants
    assert v is not None
    cmp = {(r["case"], r["controller"], r["seed"]): _s1(r) for r in rows if r["group"] == "compare"}
    res: dict[str, Any] = {}
    for item in v.items:
        per_case = {}
        goals = {"at_or_below_paper": 0, "below_arc": 0, "within_10pct_of_arnnc": 0, "errors": 0, "n": 0}
        for case in cases:
            vals = []
            for s in spec.seeds:
                r = next((x for x in rows if x["group"] == item.name and x["case"] == case and x["seed"] == s), None)
                if r is None:
                    continue
                x = _s1(r)
                goals["n"] += 1
                if x is None:
                    goals["errors"] += 1
                    vals.append(None)
                    continue
                pa = _paper(case, "arnnc")
                arc = cmp.get((case, "arc", s))
                arn = cmp.get((case, "arnnc", s))
                goals["at_or_below_paper"] += bool(pa is not None and x <= pa)
                goals["below_arc"] += bool(arc is not None and x < arc)
                goals["within_10pct_of_arnnc"] += bool(arn is not None and x <= 1.1 * arn)
                vals.append(x)
            per_case[case] = {
                "s1rms": vals,
                "median": _median(vals),
                "arnnc": _median([cmp.get((case, "arnnc", s)) for s in spec.seeds]),
                "arc": _median([cmp.get((case, "arc", s)) for s in spec.seeds]),
                "paper_arnnc": _paper(case, "arnnc"),
                "why": physical_reason(
                    (next((x for x in rows if x["group"] == item.name and x["case"] == case), {}) or {}).get(
                        "signature", {}
                    ),
                    "PASS",
                    "",
                ),
            }
        res[item.name] = {"goals": goals, "cases": per_case, "description": item.description, "set": item.set}
    return res


# ---------------------------------------------------------------------------------------------------------------
# readings.md


def _f(v: float | None, nd: int = 3) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def readings_markdown(study: Study, result: dict[str, Any]) -> str:
    spec = study.spec
    an = result["analysis"]
    cases = [p.name for p in study.cases]
    seeds = spec.seeds
    n_read = sum(1 for r in result["runs"] if r.get("section") == "readings")
    lines = [
        f"# Readings study `{spec.name}`",
        "",
        f"`rig study {result['source']}`: {len(result['runs'])} runs ({n_read} for the readings) in "
        f"{result['wall_s']:.0f} s wall, {result['jobs']} worker processes "
        f"(the runs' own wall times add up to {result.get('run_wall_sum_s', 0):.0f} s); seeds "
        f"{', '.join(map(str, seeds))}; cases of `{spec.suite}`; s1rms over the last 12 s from the measured position. "
        "Each reading is applied on a clean base: every parameter any reading sets is reset to the controller's "
        "default first (`shipped` applies nothing: the profiles as shipped).",
        "",
        "**Rule** (the defaults of `profiles/paper/` are the winner): readings ranked by "
        + ", then ".join(RULE_TEXT[k] for k in spec.rule)
        + ".",
        "",
    ]
    if result.get("interrupted"):
        lines += ["**Interrupted**: the figures below cover only the runs that finished.", ""]
    if an.get("readings"):
        n_cases = len(cases)
        lines += [
            "## Readings",
            "",
            f"Ordering: cases with ARNNC < ARC < DRC, per seed (of {n_cases}). ≤ paper: cases with ARNNC at or below "
            f"the paper's s1rms, per seed. Within 2×: runs (of all controllers) with s1rms ≤ 2× the paper's.",
            "",
            "| rank | reading | entry | literal | ordering per seed | ARNNC ≤ paper per seed | within 2× | ERROR |",
            "|---|---|---|---|---|---|---|---|",
        ]
        specs = {r.name: r for r in spec.readings}
        for i, name in enumerate(an["ranking"]):
            s = an["readings"][name]
            r = specs[name]
            lines.append(
                f"| {i + 1} | `{name}` | {r.label or '–'} | "
                f"{'(as shipped)' if r.shipped else ('yes' if r.literal else 'no')} | "
                f"{' / '.join(str(s['ordering_per_seed'][k]) for k in seeds)} | "
                f"{' / '.join(str(s['arnnc_at_or_below_paper_per_seed'][k]) for k in seeds)} | "
                f"{s['within_2x']}/{s['runs']} | {s['errors']} |"
            )
        lines += ["", f"**Winner under the rule: `{an['winner']}`.** "]
        diffs = an.get("shipped_differs", [])
        if diffs:
            lines[-1] += (
                f"The profiles as shipped differ from it in {len(diffs)} parameters, e.g. {diffs[0]}; "
                "`shipped` is ranked apart."
            )
        else:
            lines[-1] += "`profiles/paper/` ships exactly this reading (every controller parameter of every case)."
        lines.append("")
        for name in an["ranking"]:
            s = an["readings"][name]
            r = specs[name]
            lines += [f"### `{name}`", ""]
            if r.description:
                lines += [r.description, ""]
            if r.why:
                lines += [f"Why read it so: {r.why}", ""]
            sets = {**r.set}
            if sets or r.set_for:
                lines += [
                    "Sets: "
                    + ", ".join(f"`{k}: {_yaml(v)}`" for k, v in sets.items())
                    + "".join(
                        f"; for `{c}`: " + ", ".join(f"`{k}: {_yaml(v)}`" for k, v in d.items())
                        for c, d in r.set_for.items()
                    ),
                    "",
                ]
            lines += [
                "| case | DRC | ARC | ARNNC | paper D / A / N | fails | physical reason (worst run) |",
                "|---|---|---|---|---|---|---|",
            ]
            for case in cases:
                med = s["s1rms_median"].get(case, {})
                p = PAPER_TABLE3.get(case, {})
                f = s["cases"].get(case)
                lines.append(
                    f"| {CASE_TITLES.get(case, case)} | "
                    + " | ".join(_f(med.get(c)) for c in PAPER_CONTROLLERS)
                    + f" | {' / '.join(_f(p[c][0]) for c in PAPER_CONTROLLERS) if p else '–'} | "
                    + (("; ".join(f["failed"])) if f else "–")
                    + " | "
                    + ((f"{f['run']}: {f['why']}") if f else "")
                    + " |"
                )
            lines += ["", "s1rms in mm, median over the seeds.", ""]
    if an.get("variants"):
        v = spec.variants
        assert v is not None
        lines += [
            f"## `{v.controller}`: each modification's effect",
            "",
            f"On the profiles as shipped; `all` is `{v.controller}` with its defaults, every other row one change to "
            f"them. Goals per case × seed: at or below the paper's ARNNC, below the shipped `arc`, no more than 10 % "
            f"above the shipped `arnnc`.",
            "",
            "| variant | sets | ≤ paper ARNNC | < ARC | ≤ 1.1 × ARNNC | ERROR |",
            "|---|---|---|---|---|---|",
        ]
        for name, res in an["variants"].items():
            g = res["goals"]
            sets = ", ".join(f"`{k}: {_yaml(x)}`" for k, x in res["set"].items()) or "–"
            lines.append(
                f"| `{name}` | {sets} | {g['at_or_below_paper']}/{g['n']} | {g['below_arc']}/{g['n']} | "
                f"{g['within_10pct_of_arnnc']}/{g['n']} | {g['errors']} |"
            )
        first = next(iter(an["variants"]))
        res = an["variants"][first]
        lines += [
            "",
            f"Per case, `{first}` (s1rms mm, seeds {', '.join(map(str, seeds))}; median of the shipped `arnnc`, "
            "`arc`):",
            "",
            "| case | "
            + v.controller
            + " per seed | ARNNC | ARC | paper ARNNC | shortfall vs paper | what its signals show |",
            "|---|---|---|---|---|---|---|",
        ]
        for case in cases:
            c = res["cases"][case]
            short = f"{c['median'] / c['paper_arnnc']:.2f}×" if c["median"] is not None and c["paper_arnnc"] else "–"
            lines.append(
                f"| {CASE_TITLES.get(case, case)} | {' / '.join(_f(x) for x in c['s1rms'])} | {_f(c['arnnc'])} | "
                f"{_f(c['arc'])} | {_f(c['paper_arnnc'])} | {short} | {c['why']} |"
            )
        short_names = {c: c.replace("disturbance_", "dist_") for c in cases}
        lines += [
            "",
            "Each variant per case (s1rms mm, median over the seeds); the last column is the largest ratio to the "
            "paper's ARNNC:",
            "",
            "| variant | " + " | ".join(short_names[c] for c in cases) + " | worst / paper |",
            "|---|" + "---|" * (len(cases) + 1),
        ]
        for name, r in an["variants"].items():
            ratios = [
                r["cases"][c]["median"] / r["cases"][c]["paper_arnnc"]
                for c in cases
                if r["cases"][c]["median"] is not None and r["cases"][c]["paper_arnnc"]
            ]
            lines.append(
                f"| `{name}` | " + " | ".join(_f(r["cases"][c]["median"]) for c in cases) + f" | {max(ratios):.2f}× |"
                if ratios
                else f"| `{name}` | " + " | ".join("–" for _ in cases) + " | – |"
            )
        lines.append("")
    if an.get("variants_extra") and spec.variants and spec.variants.extra_cases:
        xc = spec.variants.extra_cases
        lines += [
            f"Each variant beyond the paper's cases (seeds {', '.join(map(str, spec.variants.extra_seeds))}; s1rms "
            "mm): what a switch is for may only show in a long run or under a heavy load.",
            "",
            "| variant | " + " | ".join(f"`{c.name}`" for c in xc) + " |",
            "|---|" + "---|" * len(xc),
        ]
        for name, res in an["variants_extra"].items():
            lines.append(f"| `{name}` | " + " | ".join(_f(res.get(c.name)) for c in xc) + " |")
        lines += [""] + [f"- `{c.name}`: {c.description}" for c in xc] + [""]
    if an.get("generalisation"):
        g = spec.generalisation
        assert g is not None
        lines += [
            "## Beyond the paper's cases",
            "",
            f"Controllers as shipped (no reading applied) on cases the defaults were not chosen on; seeds "
            f"{', '.join(map(str, g.seeds))}; s1rms mm (median).",
            "",
            "| case | what | " + " | ".join(g.controllers) + " |",
            "|---|---|" + "---|" * len(g.controllers),
        ]
        for case in g.cases:
            res = an["generalisation"][case.name]
            lines.append(
                f"| `{case.name}` | {case.description} | " + " | ".join(_f(res.get(c)) for c in g.controllers) + " |"
            )
        errs = [(c.name, e) for c in g.cases for e in an["generalisation"][c.name]["errors"]]
        if any(c.overrides for c in g.cases):
            lines += ["", "Overrides per case:", ""] + [
                f"- `{c.name}`: " + ", ".join(f"`{o}`" for o in c.overrides) for c in g.cases if c.overrides
            ]
        if errs:
            lines += ["", "Runs that ended ERROR:", ""] + [f"- `{n}` {e}" for n, e in errs]
        lines.append("")
    if an.get("warm_start"):
        w = spec.warm_start
        assert w is not None
        lines += [
            "## Warm start",
            "",
            f"Per case × controller × seed s: a training run (seed s + {w.train_seed_offset}) leaves its learned "
            "state; a cold run and a run warm-started from that state (both seed s) are compared. s1rms (mm) over "
            "the first reference period, over 0–10 s, and over the final metric window. Goal: the first period "
            f"≥ {w.goal_ratio:g}× lower warm on every seed, with the final window no more than "
            f"{w.final_tolerance:.0%} worse than cold.",
            "",
            "| case | controller | seed | first period cold / warm | ratio | 0–10 s cold / warm | ratio | "
            "final cold / warm | final change | goal |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for res in an["warm_start"].values():
            for i, p in enumerate(res["seeds"]):
                goal = ("met" if res["goal_met"] else "missed") if i == 0 else ""
                if "error" in p:
                    lines.append(
                        f"| {res['case']} | {res['controller']} | {p['seed']} | {p['error']} | | | | | | {goal} |"
                    )
                    continue
                lines.append(
                    f"| {res['case']} | {res['controller']} | {p['seed']} | "
                    f"{_f(p['first_period'][0])} / {_f(p['first_period'][1])} | {_f(p['first_period_ratio'], 1)}× | "
                    f"{_f(p['0_10s'][0])} / {_f(p['0_10s'][1])} | {_f(p['0_10s_ratio'], 1)}× | "
                    f"{_f(p['final'][0])} / {_f(p['final'][1])} | {p['final_change']:+.1%} | {goal} |"
                )
        lines.append("")
    return "\n".join(lines)
