"""The base plant a fit starts from: the recordings' own profile (or one given), its parameters and sensor noise."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig.core.errors import InputError
from rig.identify.recordings import Recording
from rig.plant.params import PlantParams, preset_overrides
from rig.profile.load import load_profile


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
    section = loaded.get("plant") or {}
    return Base(f"{rec.path}/record.json", section.get("preset", "faithful"), dict(section.get("params") or {}))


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
