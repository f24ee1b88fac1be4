"""The controllers' parameters: Table 2's gains and bounds, the nominal model, the readings as options
(docs/readings.md), arnnc_plus's switches, and their packing into the kernel's parameter array.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from rig.controllers.backstepping.layout import PR_LAYOUT, THETA1MIN_TABLE2, PackInputs
from rig.controllers.base import ControllerParams


def _vec4(default):
    return Field(default=list(default), min_length=4, max_length=4)


class BacksteppingParams(ControllerParams):
    """Gains and bounds of Table 2 [P], the controller's nominal model (docs/controllers.md#nominal-values) and the
    readings of docs/readings.md as options."""

    # Table 2
    theta0: list[float] = _vec4([0.66, -9.8, 0.0, 0.0])
    theta_min: list[float] = _vec4([0.41, -10.5, -7.5, -7.5])
    theta_max: list[float] = _vec4([0.91, 10.5, 7.5, 7.5])
    k1_per_s: float = Field(25.0, gt=0.0, le=1e4)
    k2: float = Field(1000.0, gt=0.0, le=1e6)
    k3_per_s: float = Field(100.0, gt=0.0, le=1e6)
    w2: float = Field(1.0, gt=0.0, le=1e6)
    w3: float = Field(1.0, gt=0.0, le=1e6)
    sigma: list[float] = Field(
        default=[0.015, 5.0, 150.0, 150.0],
        min_length=4,
        max_length=4,
        description="adaptation rates Σ (diagonal); all zero = no adaptation",
    )
    neurons: int = Field(48, ge=1, le=1000)
    rbf_width: float = Field(0.015, gt=0.0, le=10.0, description="d, in SI (m and m/s; A11)")
    lambda_p: float = Field(0.5, ge=0.0, le=1e6)
    lambda_q: float = Field(50.0, ge=0.0, le=1e6)
    delta_p: float = Field(0.35, ge=0.0, le=1e6, description="weight bound of the p-network (element-wise, A12)")
    delta_q: float = Field(30.0, ge=0.0, le=1e6)
    kappa: float = Field(1000.0, gt=0.0, le=1e6, description="s1 scale in the weight laws: 1000 = mm (A10)")
    # the readings of docs/readings.md, as options
    weight_projection: Literal["element", "norm"] = Field("element", description="A12")
    nn_in_acceleration: bool = Field(False, description="A25: add Ŵpᵀg to the model acceleration x̂̇2")
    friction_at_reference: bool = Field(
        False, description="A26 (docs/controllers.md#alternative-p-dot, 3): Coulomb term at ẋ1r, F' = b"
    )
    heat_model: Literal["nominal", "none"] = Field("nominal", description="A20: Q = h·Aw·(Tr − T) or 0")
    acceleration_source: Literal["model", "td", "reference", "zero", "model_clamped"] = Field(
        "model",
        description="A7 (docs/controllers.md#alternative-p-dot, 1): the acceleration in the calculable ṗ. model: "
        "x̂̇2 = θ̂1(S̄a·PL − F) + θ̂2, carried by θ̂ through ψ3 (the paper's); td: a second TD on x̂2; "
        "reference: ẍ1r; zero; model_clamped: x̂̇2 clipped to ẍ1r ± acceleration_clamp_mps2. "
        "Every source but model enters ṗc directly and drops the acceleration entries of ψ3 (docs/readings.md#a7)",
    )
    acceleration_clamp_mps2: float = Field(
        2.0, gt=0.0, le=1e4, description="half-width of the band around ẍ1r for acceleration_source: model_clamped"
    )
    declared_payload_kg: float = Field(
        0.0,
        ge=0.0,
        le=1000.0,
        description="the payload the test declares bolted on (kg; set by the profile, never read from the plant): "
        "θ1 = 1/M of θ0, theta_min and theta_max become 1/(1/θ1 + payload)",
    )
    k2_scaling: Literal["none", "theta1min"] = Field(
        "none",
        description="none: k2 as given; theta1min: k2 was designed for Table 2's θ1min = 0.41, so the robust gain "
        "k2/θ1min is kept when the θ1 bound moves (theta_min or declared_payload_kg)",
    )
    rbf_centres: Literal["auto", "time", "arc_length"] = Field(
        "auto", description="even in time (sinusoid) or in arc length (step); auto picks by reference kind"
    )
    # TD (A24)
    td_r_mps2: float = Field(100.0, gt=0.0, le=1e6)
    td_h0_s: float = Field(
        0.01,
        gt=0.0,
        le=1.0,
        description="A24: 0.01 s, not the usual reading's 0.03 s (docs/readings.md#td-filter-factor)",
    )
    # nominal model (docs/controllers.md#nominal-values)
    bore_m: float = Field(0.063, gt=0.0, le=0.5)
    rod_m: float = Field(0.020, gt=0.0, le=0.5)
    stroke_m: float = Field(0.2, gt=0.0, le=5.0)
    v0a_m3: float = Field(2.5e-5, gt=0.0, le=1e-2)
    v0b_m3: float = Field(2.5e-5, gt=0.0, le=1e-2)
    ps_pa: float = Field(6.0e5, gt=1.2e5, le=1.2e6)
    p0_pa: float = Field(1.013e5, gt=1e4, le=2e5)
    t_supply_k: float = Field(293.15, gt=150.0, le=500.0)
    b_crit: float = Field(0.528, gt=0.05, lt=0.95)
    r_lam: float = Field(0.999, gt=0.95, lt=1.0)
    se_max_m2: float = Field(22e-6, gt=0.0, le=1e-3)
    u_db_v: float = Field(0.0, ge=0.0, lt=5.0, description="valve deadband in the inversion (A19)")
    friction_b_ns_m: float = Field(50.0, ge=0.0, le=1e5)
    friction_af_n: float = Field(35.0, ge=0.0, le=1e5)
    friction_vf_mps: float = Field(0.01, gt=0.0, le=10.0)
    n_polytropic: float = Field(1.35, ge=1.0, le=1.67)
    peb_over_ps: float = Field(0.8077, gt=0.0, le=1.0)
    h_nom_w_m2k: float = Field(30.0, ge=0.0, le=1e4)
    p_limit_bar: float = Field(5.0, gt=0.0, le=100.0)
    q_limit_bar_s: float = Field(500.0, gt=0.0, le=1e6)

    @model_validator(mode="after")
    def _bounds(self):
        for i in range(4):
            if not self.theta_min[i] <= self.theta0[i] <= self.theta_max[i]:
                raise ValueError(
                    f"theta0[{i}] ({self.theta0[i]}) must lie in [theta_min, theta_max] = "
                    f"[{self.theta_min[i]}, {self.theta_max[i]}]"
                )
        if self.theta_min[0] <= 0:
            raise ValueError("theta_min[0] (the lower bound of 1/M) must be > 0")
        if any(s < 0 for s in self.sigma):
            raise ValueError("sigma entries must be >= 0")
        if self.rod_m >= self.bore_m:
            raise ValueError("rod_m must be smaller than bore_m")
        if self.nn_in_acceleration and self.acceleration_source != "model":
            raise ValueError(
                "nn_in_acceleration adds the network's estimate to the model acceleration: it needs "
                f"acceleration_source: model, got {self.acceleration_source}"
            )
        return self

    def theta_design(self) -> tuple[list[float], list[float], list[float]]:
        """θ̂(0), θmin, θmax as the kernel uses them: with a declared payload, the θ1 = 1/M entries describe the
        cylinder plus the payload, 1/(1/θ1 + m). Without one they are the fields, bit for bit."""
        t0, lo, hi = list(self.theta0), list(self.theta_min), list(self.theta_max)
        m = self.declared_payload_kg
        if m > 0.0:
            t0[0], lo[0], hi[0] = (1.0 / (1.0 / v + m) for v in (t0[0], lo[0], hi[0]))
        return t0, lo, hi

    def k2_design(self) -> float:
        """k2 as the kernel uses it (``k2_scaling``)."""
        if self.k2_scaling == "theta1min":
            return self.k2 * (self.theta_design()[1][0] / THETA1MIN_TABLE2)
        return self.k2


def pack_inputs(p: BacksteppingParams, dt_s: float, adapt: bool, use_nn: bool) -> PackInputs:
    """What :data:`PR_LAYOUT` fills the parameter array from: ``p``, the period ``dt_s`` (s), the switches, and the
    piston areas (m²), the θ bounds and the (mass-scheduled) gains derived from ``p``."""
    sa = math.pi * p.bore_m**2 / 4
    sb = math.pi * (p.bore_m**2 - p.rod_m**2) / 4
    t0, lo, hi = p.theta_design()
    k1, k3 = p.k1_per_s, p.k3_per_s
    if getattr(p, "gain_schedule", "none") == "mass":
        # the pneumatic spring's natural frequency falls as 1/√M: keep the loops at the same fraction of it
        f = math.sqrt(t0[0] / p.theta0[0]) if p.declared_payload_kg > 0.0 else 1.0
        k1, k3 = k1 * f, k3 * f
    return PackInputs(p, dt_s, adapt, use_nn, sa, sb, lo, hi, k1, k3)


def pack_params(p: BacksteppingParams, dt_s: float, adapt: bool, use_nn: bool) -> np.ndarray:
    """The float64 parameter array of :func:`bs_step`, slot by slot as :data:`PR_LAYOUT` declares it."""
    return PR_LAYOUT.pack(pack_inputs(p, dt_s, adapt, use_nn))


#: arnnc_plus's modifications: name -> (the fields it sets, their values with the modification switched off, i.e.
#: arnnc's defaults). docs/controllers.md#arnnc_plus says why each is there; readings.md measures each.
ARNNC_PLUS_SWITCHES: dict[str, dict[str, Any]] = {
    "stiff_position_loop": {"k1_per_s": 25.0},
    "stiff_pressure_loop": {"k3_per_s": 100.0},
    "fast_td": {"td_h0_s": 0.01},
    "soft_velocity_loop": {"k2": 1000.0},
    "fast_learning": {"lambda_p": 0.5, "lambda_q": 50.0},
    "coulomb_at_reference": {"friction_at_reference": False},
    "load_aware_bounds": {"k2_scaling": "none"},
    "valve_deadband": {"u_db_v": 0.0},
    "leakage": {"w_leakage_per_s": 0.0},
    "freeze": {"freeze_on_saturation": False, "freeze_pressure_margin_pa": 0.0, "freeze_margin_m": 0.0},
    "networks_take_offsets": {"sigma": [0.015, 5.0, 150.0, 150.0]},
    "supply_estimate": {"ps_est_tau_s": 0.0},
    "spool_lag": {"tau_spool_s": 0.0},
    "friction_estimate": {"friction_adapt_n_per_m": 0.0},
}


class ARNNCPlusParams(BacksteppingParams):
    """ARNNC's parameters with the modifications of ``arnnc_plus`` switched on (docs/controllers.md#arnnc_plus).

    Each modification is a switch (:data:`ARNNC_PLUS_SWITCHES` lists the values that switch it off); with every
    switch off and no declared payload, ``arnnc_plus`` is bit-identical to ``arnnc``. The gains were chosen by a
    search over the robustness campaign's tolerances (a Latin hypercube, seed 7) and six load and step cases that
    are not the paper's, under a stability rule: the linearised pressure loop keeps a 6 dB valve-gain margin with
    the slowest spool of the range, 250 Hz (docs/controllers.md#arnnc_plus). The mass schedule (``gain_schedule``)
    is an option, off: with these gains it costs the loaded cases accuracy.
    """

    # the networks, not θ̂2..θ̂4, take the offsets (on: Σ2 = Σ3 = Σ4 = 0; off: Table 2's 5, 150, 150)
    sigma: list[float] = Field(
        default=[0.015, 0.0, 0.0, 0.0],
        min_length=4,
        max_length=4,
        description="adaptation rates Σ: θ̂2..θ̂4 adapt on s3, which the q-network creates on purpose to move the "
        "piston, so offsets learned twice drift against each other to their bounds in long or warm-started runs",
    )
    # a stiff position loop, a soft velocity loop and a fast velocity estimate (on: 230 / 150 / 130 and 1.6 ms;
    # off: Table 2's 25 / 1000 / 100 and 10 ms). Table 2's k2 puts the pressure loop's gain at ≈ 1800 1/s, which
    # a 250-400 Hz spool and the 1 kHz hold cannot follow: it limit-cycles at ≈ 200 Hz with the valve slamming
    k1_per_s: float = Field(230.0, gt=0.0, le=1e4)
    k2: float = Field(150.0, gt=0.0, le=1e6)
    k3_per_s: float = Field(130.0, gt=0.0, le=1e6)
    td_h0_s: float = Field(0.0016, gt=0.0, le=1.0, description="TD filter factor: 1.6 ms (arnnc: 10 ms)")
    # the networks learn faster (on: 0.55 / 120; off: Table 2's 0.5 / 50): with a soft velocity loop they carry the
    # repetitive part of the error (friction at the reversals, the valve's flow shape, the thermal error)
    lambda_p: float = Field(0.55, ge=0.0, le=1e6)
    lambda_q: float = Field(120.0, ge=0.0, le=1e6)
    friction_at_reference: bool = Field(
        True,
        description="A26: the Coulomb term at ẋ1r, F' = b. At the measured velocity its slope makes ∂p/∂x2 > 0 near "
        "rest, a positive pressure feedback",
    )
    gain_schedule: Literal["none", "mass"] = Field(
        "none",
        description="mass: k1 and k3 scaled by √(M/(M + declared payload)), M = 1/θ1(0): the pneumatic spring's "
        "natural frequency falls as 1/√M, so the loops keep the same fraction of it (off: with these gains it costs "
        "the loaded cases accuracy)",
    )
    k2_scaling: Literal["none", "theta1min"] = Field(
        "theta1min", description="load-aware θ1 bounds keep the robust gain k2/θ1min (see BacksteppingParams)"
    )
    u_db_v: float = Field(
        0.14, ge=0.0, lt=5.0, description="valve dead band jumped by the inversion (V): just under a 0.15 V overlap"
    )
    w_leakage_per_s: float = Field(
        0.22,
        ge=0.0,
        le=1e3,
        description="σ-modification of both weight laws, −σ·Ŵ (1/s; 0: off): what a disturbance taught is "
        "forgotten once it stops (in 4.5 s)",
    )
    freeze_margin_m: float = Field(
        0.002, ge=0.0, le=1.0, description="hold θ̂ and Ŵ while |y| >= stroke/2 − margin, on a cushion (m; 0: off)"
    )
    freeze_pressure_margin_pa: float = Field(
        2.0e4,
        ge=0.0,
        le=2e5,
        description="hold θ̂ and Ŵ while a chamber is within this of atmosphere or supply, where the valve has no "
        "authority left (Pa; 0: off)",
    )
    freeze_on_saturation: bool = Field(
        True, description="hold θ̂ and Ŵ for the tick after the valve could not deliver q (anti-windup)"
    )
    ps_est_tau_s: float = Field(
        2.0,
        ge=0.0,
        le=1e3,
        description="estimate the supply pressure as the mean of the two chamber pressures over the valve's centre "
        "equilibrium ratio peb_over_ps, low-pass filtered with this time constant, starting from ps_pa (s; 0: off, "
        "the nominal ps_pa). The rig measures no supply pressure",
    )
    friction_adapt_n_per_m: float = Field(
        16000.0,
        ge=0.0,
        le=1e8,
        description="adapt the Coulomb amplitude of the friction model, Âf' = −γ·w2·Sf·s2 within "
        "[friction_af_min_n, friction_af_max_n], starting from friction_af_n; Sf = tanh(ẋ1r/vf) with A26, else "
        "tanh(x̂2/vf) (γ in N/m; 0: off, the nominal Af)",
    )
    friction_af_min_n: float = Field(10.0, ge=0.0, le=1e5, description="lower bound of the friction estimate (N)")
    friction_af_max_n: float = Field(90.0, ge=0.0, le=1e5, description="upper bound of the friction estimate (N)")
    tau_spool_s: float = Field(
        0.0007,
        ge=0.0,
        le=0.1,
        description="time constant of a first-order spool model whose lag the command inverts over one tick "
        "(s; 0: off, the paper's ideal valve): 0.7 ms, a 250-500 Hz spool's lag plus half the 1 ms hold",
    )

    @model_validator(mode="after")
    def _schedule(self):
        if self.gain_schedule == "mass" and self.theta0[0] <= 0:
            raise ValueError("gain_schedule: mass needs theta0[0] > 0")
        if self.friction_af_min_n > self.friction_af_max_n:
            raise ValueError("friction_af_min_n must be <= friction_af_max_n")
        return self
