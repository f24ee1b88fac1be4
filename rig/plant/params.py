"""Parameters of the simulated cylinder (docs/plant.md), their presets, and their packing into a flat array.

Every field has its unit in its name. The defaults are the ``faithful`` preset; ``rig/plant/presets/*.yaml`` hold
the named presets as overrides of these defaults. The numba kernels in :mod:`rig.plant.kernels` read the packed
array through the index constants ``I_*`` defined here, so the order below is the array's layout.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from rig.core.constants import C1_SQRTK_S_M

PRESET_DIR = Path(__file__).resolve().parent / "presets"


class PlantParams(BaseModel):
    """The truth model of docs/plant.md. Field names carry units; ``faithful`` values are the defaults."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    # geometry, FESTO DNC-63-200-P (docs/plant.md#geometry)
    bore_m: float = Field(0.063, gt=0.0, le=0.5)
    rod_m: float = Field(0.020, gt=0.0, le=0.5)
    stroke_m: float = Field(0.200, gt=0.0, le=5.0)
    v0a_m3: float = Field(3.0e-5, gt=0.0, le=1e-2)
    v0b_m3: float = Field(3.0e-5, gt=0.0, le=1e-2)
    # mechanics (docs/plant.md#mechanics)
    m0_kg: float = Field(1.5, gt=0.0, le=1000.0)
    payload_kg: float = Field(0.0, ge=0.0, le=1000.0)
    mass_variation_per_m: float = Field(
        0.0,
        ge=-10.0,
        le=10.0,
        description="optional position-dependent inertia M(x) = M·(1 + c·x); 1.11 mimics the 3-RPS leg",
    )
    g_mps2: float = Field(9.81, ge=0.0, le=20.0)
    # gas and supply (docs/plant.md#conventions, #thermodynamics, #valve)
    t_supply_k: float = Field(293.15, gt=150.0, le=500.0)
    t_wall_k: float = Field(293.15, gt=150.0, le=500.0)
    p0_pa: float = Field(1.013e5, gt=1e4, le=2e5)
    ps_pa: float = Field(6.0e5, gt=1.2e5, le=1.2e6)
    heat_transfer_w_m2k: float = Field(30.0, ge=0.0, le=1e4)
    # valve, FESTO MPYE-5-1/4 (docs/plant.md#valve)
    amax_m2: float = Field(22e-6, gt=0.0, le=1e-3)
    alk_m2: float = Field(0.15e-6, ge=0.0, le=1e-4)
    overlap: float = Field(0.03, ge=0.0, lt=0.5)
    shape_exp: float = Field(1.0, gt=0.1, le=5.0)
    b_crit: float = Field(0.528, gt=0.05, lt=0.95)
    r_lam: float = Field(0.999, gt=0.95, lt=1.0)
    u_null_v: float = Field(5.02, ge=4.0, le=6.0)
    spool_hz: float = Field(500.0, gt=1.0, le=5000.0)
    spool_zeta: float = Field(0.7, gt=0.0, le=5.0)
    # LuGre friction (docs/plant.md#friction); ext = extending (v > 0), ret = retracting
    fc_ext_n: float = Field(40.0, ge=0.0, le=1e4)
    fc_ret_n: float = Field(32.0, ge=0.0, le=1e4)
    fs_ext_n: float = Field(60.0, ge=0.0, le=1e4)
    fs_ret_n: float = Field(50.0, ge=0.0, le=1e4)
    vs_mps: float = Field(0.01, gt=0.0, le=10.0)
    sigma0_n_m: float = Field(2e5, gt=0.0, le=1e9)
    sigma1_ns_m: float = Field(400.0, ge=0.0, le=1e6)
    sigma2_ns_m: float = Field(60.0, ge=0.0, le=1e6)
    friction_p_coeff_per_bar: float = Field(
        0.0, ge=0.0, le=1.0, description="optional pressure dependence Fc, Fs × (1 + c·(pa + pb − 2p0)/1e5)"
    )
    # elastic end stops (docs/plant.md#end-stops)
    stop_k_n_m: float = Field(5e6, gt=0.0, le=1e10)
    stop_c_ns_m: float = Field(2e3, ge=0.0, le=1e7)
    # sensors (docs/plant.md#sensors)
    x_quant_m: float = Field(75e-6, ge=0.0, le=1e-2)
    x_noise_m: float = Field(1e-5, ge=0.0, le=1e-2)
    p_quant_pa: float = Field(50.0, ge=0.0, le=1e5)
    p_noise_pa: float = Field(500.0, ge=0.0, le=1e5)
    p_offset_max_pa: float = Field(1000.0, ge=0.0, le=1e5)
    # integration (docs/plant.md#integration)
    h_sim_s: float = Field(1e-4, gt=1e-7, le=1e-3)
    # initial conditions (docs/plant.md#initial-conditions); None = start at the reference's initial position
    x0_m: Optional[float] = Field(None, ge=-2.5, le=2.5)
    pb0_over_ps: float = Field(0.8077, gt=0.0, le=1.0)

    @model_validator(mode="after")
    def _consistent(self) -> PlantParams:
        if self.rod_m >= self.bore_m:
            raise ValueError(f"rod_m ({self.rod_m}) must be smaller than bore_m ({self.bore_m})")
        if self.x0_m is not None and abs(self.x0_m) > self.stroke_m / 2:
            raise ValueError(f"x0_m ({self.x0_m}) must lie within ±stroke_m/2 = ±{self.stroke_m / 2}")
        return self

    # derived quantities, in SI
    @property
    def sa_m2(self) -> float:
        return math.pi * self.bore_m**2 / 4.0

    @property
    def sb_m2(self) -> float:
        return math.pi * (self.bore_m**2 - self.rod_m**2) / 4.0

    @property
    def mass_kg(self) -> float:
        return self.m0_kg + self.payload_kg


def preset_names() -> list[str]:
    """Names of the shipped presets (``rig/plant/presets/NAME.yaml``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def preset_overrides(name: str) -> dict:
    """The overrides a preset applies to the defaults.

    Raises:
        KeyError: no preset of that name (the caller turns it into a user-facing error).
    """
    path = PRESET_DIR / f"{name}.yaml"
    if not path.is_file():
        raise KeyError(name)
    data = yaml.safe_load(path.read_text()) or {}
    return dict(data.get("params", {}))


# Flat array layout for the kernels. Order matters: I_* are the indices.
_ARRAY_FIELDS = (
    "sa_m2",
    "sb_m2",
    "stroke_m",
    "v0a_m3",
    "v0b_m3",
    "mass_kg",
    "mass_variation_per_m",
    "g_mps2",
    "t_supply_k",
    "t_wall_k",
    "p0_pa",
    "ps_pa",
    "heat_transfer_w_m2k",
    "amax_m2",
    "alk_m2",
    "overlap",
    "shape_exp",
    "b_crit",
    "r_lam",
    "u_null_v",
    "spool_w_rad_s",
    "spool_zeta",
    "fc_ext_n",
    "fc_ret_n",
    "fs_ext_n",
    "fs_ret_n",
    "vs_mps",
    "sigma0_n_m",
    "sigma1_ns_m",
    "sigma2_ns_m",
    "friction_p_coeff_per_bar",
    "stop_k_n_m",
    "stop_c_ns_m",
    "c1",
    "aw_a_end_m2",
    "aw_b_end_m2",
    "perimeter_m",
)
(
    I_SA,
    I_SB,
    I_L,
    I_V0A,
    I_V0B,
    I_M,
    I_MVAR,
    I_G,
    I_TS,
    I_TW,
    I_P0,
    I_PS,
    I_HT,
    I_AMAX,
    I_ALK,
    I_OL,
    I_NA,
    I_B,
    I_RLAM,
    I_U0,
    I_WV,
    I_ZV,
    I_FCE,
    I_FCR,
    I_FSE,
    I_FSR,
    I_VS,
    I_S0,
    I_S1,
    I_S2,
    I_FPC,
    I_KS,
    I_CS,
    I_C1,
    I_AWA,
    I_AWB,
    I_PERIM,
) = range(len(_ARRAY_FIELDS))
N_PARAMS = len(_ARRAY_FIELDS)


def pack(p: PlantParams) -> np.ndarray:
    """Pack the parameters into the float64 array the kernels read (layout ``_ARRAY_FIELDS``)."""
    values = {
        "sa_m2": p.sa_m2,
        "sb_m2": p.sb_m2,
        "mass_kg": p.mass_kg,
        "spool_w_rad_s": 2.0 * math.pi * p.spool_hz,
        "c1": C1_SQRTK_S_M,
        # wall area of the end faces; the barrel part grows with the chamber length (docs/plant.md#thermodynamics)
        "aw_a_end_m2": 2.0 * p.sa_m2,
        "aw_b_end_m2": 2.0 * p.sb_m2,
        "perimeter_m": math.pi * p.bore_m,
    }
    out = np.empty(N_PARAMS, dtype=np.float64)
    for i, name in enumerate(_ARRAY_FIELDS):
        out[i] = values[name] if name in values else float(getattr(p, name))
    return out
