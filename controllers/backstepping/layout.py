"""The flat arrays the backstepping kernel works on: the parameter, state, network and diagnostic layouts.

Each layout is declared here once, slot by slot in index order: ``K1 = PR_LAYOUT.slot("k1", fill)`` makes ``K1`` the
index of the slot named ``k1``, and ``fill`` says how :func:`~rig.controllers.backstepping.params.pack_params`
computes its value. The index constants stay plain module-level ints, which numba freezes into the kernels as
compile-time constants (a constant index into ``pr``, exactly as when the indices were spelled out by hand).

numba's on-disk cache (``cache=True``) does not see a change in this module: after moving or inserting a slot, touch
the kernels (or clear ``__pycache__``) so that they are compiled with the new indices.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rig.core.physics import C1_SQRTK_S_M, PA_PER_BAR

if TYPE_CHECKING:
    from rig.controllers.backstepping.params import BacksteppingParams

EPS_G = 1e-9

#: codes of ``acceleration_source`` in the parameter array (A7; docs/controllers.md#alternative-p-dot, 1)
ACC_SOURCES = ("model", "td", "reference", "zero", "model_clamped")
#: Table 2's lower bound of θ1 = 1/M, for which k2 = 1000 was designed (``k2_scaling: theta1min``)
THETA1MIN_TABLE2 = 0.41


@dataclass(frozen=True)
class PackInputs:
    """What the parameter array is computed from: the controller's params, the control period and the controller's
    switches, and what is derived from the params once (built by ``params.pack_inputs``)."""

    p: BacksteppingParams
    dt_s: float  # the control period
    adapt: bool  # θ̂ adapts (ARC, ARNNC, arnnc_plus)
    use_nn: bool  # the RBF networks run (ARNNC, arnnc_plus)
    sa_m2: float  # piston area, chamber A
    sb_m2: float  # annulus area, chamber B
    theta_min: list[float]  # θ bounds as the kernel uses them (θ1 with the declared payload)
    theta_max: list[float]
    k1_per_s: float  # k1 and k3 after arnnc_plus's mass schedule
    k3_per_s: float


Fill = Callable[[PackInputs], float]


class Layout:
    """The named slots of one flat float64 array, declared in index order."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._names: list[str] = []
        self._fills: list[Fill | None] = []

    def slot(self, name: str, fill: Fill | None = None) -> int:
        """Declare the next slot, named ``name`` and (parameter array) filled by ``fill``; returns its index.

        Raises ValueError for a name declared twice.
        """
        if name in self._names:
            raise ValueError(f"{self.what} layout: slot {name!r} declared twice")
        self._names.append(name)
        self._fills.append(fill)
        return len(self._names) - 1

    @property
    def names(self) -> tuple[str, ...]:
        """The slots' names, by index."""
        return tuple(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def pack(self, inputs: PackInputs) -> np.ndarray:
        """The float64 array, each slot computed by its ``fill``; raises TypeError for a layout without fills."""
        fills = [f for f in self._fills if f is not None]
        if len(fills) != len(self._fills):
            raise TypeError(f"the {self.what} layout is not filled from parameters")
        return np.array([float(fill(inputs)) for fill in fills])

    def as_dict(self, array: np.ndarray) -> dict[str, float]:
        """``array``'s values by slot name (for reading a packed array; raises ValueError for a wrong length)."""
        if len(array) != len(self._names):
            raise ValueError(f"{self.what} layout: {len(self._names)} slots, the array has {len(array)}")
        return dict(zip(self._names, (float(v) for v in array), strict=True))


def _with_friction_estimate(d: PackInputs, field: str) -> float:
    """A field of arnnc_plus's friction estimate, 0 while it is off: switched off, the array is arnnc's."""
    return getattr(d.p, field) if getattr(d.p, "friction_adapt_n_per_m", 0.0) > 0.0 else 0.0


# ---- parameter array: index constant = PR_LAYOUT.slot(name, how pack_params computes it) ----------------------------
PR_LAYOUT = Layout("parameter")
# gains and adaptation rates (Table 2)
K1 = PR_LAYOUT.slot("k1", lambda d: d.k1_per_s)
K2 = PR_LAYOUT.slot("k2", lambda d: d.p.k2_design())
K3 = PR_LAYOUT.slot("k3", lambda d: d.k3_per_s)
W2 = PR_LAYOUT.slot("w2", lambda d: d.p.w2)
W3 = PR_LAYOUT.slot("w3", lambda d: d.p.w3)
SIG1 = PR_LAYOUT.slot("sig1", lambda d: d.p.sigma[0])
SIG2 = PR_LAYOUT.slot("sig2", lambda d: d.p.sigma[1])
SIG3 = PR_LAYOUT.slot("sig3", lambda d: d.p.sigma[2])
SIG4 = PR_LAYOUT.slot("sig4", lambda d: d.p.sigma[3])
# θ bounds (θ1 = 1/M with the declared payload)
TH1MIN = PR_LAYOUT.slot("th1min", lambda d: d.theta_min[0])
TH2MIN = PR_LAYOUT.slot("th2min", lambda d: d.theta_min[1])
TH3MIN = PR_LAYOUT.slot("th3min", lambda d: d.theta_min[2])
TH4MIN = PR_LAYOUT.slot("th4min", lambda d: d.theta_min[3])
TH1MAX = PR_LAYOUT.slot("th1max", lambda d: d.theta_max[0])
TH2MAX = PR_LAYOUT.slot("th2max", lambda d: d.theta_max[1])
TH3MAX = PR_LAYOUT.slot("th3max", lambda d: d.theta_max[2])
TH4MAX = PR_LAYOUT.slot("th4max", lambda d: d.theta_max[3])
# the controller's switches, the networks and the readings as options (docs/readings.md)
ADAPT = PR_LAYOUT.slot("adapt", lambda d: d.adapt)
NN = PR_LAYOUT.slot("nn", lambda d: d.use_nn)
LAMP = PR_LAYOUT.slot("lam_p", lambda d: d.p.lambda_p)
LAMQ = PR_LAYOUT.slot("lam_q", lambda d: d.p.lambda_q)
DELP = PR_LAYOUT.slot("del_p", lambda d: d.p.delta_p)
DELQ = PR_LAYOUT.slot("del_q", lambda d: d.p.delta_q)
KAPPA = PR_LAYOUT.slot("kappa", lambda d: d.p.kappa)
RBFD = PR_LAYOUT.slot("rbf_d", lambda d: d.p.rbf_width)
NORMPROJ = PR_LAYOUT.slot("norm_proj", lambda d: d.p.weight_projection == "norm")
NNINACC = PR_LAYOUT.slot("nn_in_acc", lambda d: d.p.nn_in_acceleration)
FATREF = PR_LAYOUT.slot("f_at_ref", lambda d: d.p.friction_at_reference)
# the TD and the period
TDR = PR_LAYOUT.slot("td_r", lambda d: d.p.td_r_mps2)
TDH0 = PR_LAYOUT.slot("td_h0", lambda d: d.p.td_h0_s)
DT = PR_LAYOUT.slot("dt", lambda d: d.dt_s)
# the nominal model (docs/controllers.md#nominal-values), SI unless the name says bar
SA = PR_LAYOUT.slot("sa", lambda d: d.sa_m2)
SB = PR_LAYOUT.slot("sb", lambda d: d.sb_m2)
KR = PR_LAYOUT.slot("k", lambda d: d.sb_m2 / d.sa_m2)  # area ratio
SABAR = PR_LAYOUT.slot("sabar", lambda d: d.sa_m2 * PA_PER_BAR)  # N per bar
STROKE = PR_LAYOUT.slot("stroke", lambda d: d.p.stroke_m)
V0A = PR_LAYOUT.slot("v0a", lambda d: d.p.v0a_m3)
V0B = PR_LAYOUT.slot("v0b", lambda d: d.p.v0b_m3)
PS = PR_LAYOUT.slot("ps", lambda d: d.p.ps_pa)
P0 = PR_LAYOUT.slot("p0", lambda d: d.p.p0_pa)
TR = PR_LAYOUT.slot("tr", lambda d: d.p.t_supply_k)
BCRIT = PR_LAYOUT.slot("b_crit", lambda d: d.p.b_crit)
RLAM = PR_LAYOUT.slot("r_lam", lambda d: d.p.r_lam)
SEMAX = PR_LAYOUT.slot("se_max", lambda d: d.p.se_max_m2)
UDB = PR_LAYOUT.slot("u_db", lambda d: d.p.u_db_v)
FB = PR_LAYOUT.slot("fb", lambda d: d.p.friction_b_ns_m)
FAF = PR_LAYOUT.slot("faf", lambda d: d.p.friction_af_n)
FVF = PR_LAYOUT.slot("fvf", lambda d: d.p.friction_vf_mps)
NPOLY = PR_LAYOUT.slot("n_poly", lambda d: d.p.n_polytropic)
PEB = PR_LAYOUT.slot("peb", lambda d: d.p.peb_over_ps * d.p.ps_pa)  # Pa
HNOM = PR_LAYOUT.slot("h_nom", lambda d: d.p.h_nom_w_m2k if d.p.heat_model == "nominal" else 0.0)
PERIM = PR_LAYOUT.slot("perim", lambda d: math.pi * d.p.bore_m)  # m
AWAE = PR_LAYOUT.slot("awa_end", lambda d: 2 * d.sa_m2)  # wall area of chamber A's ends, m²
AWBE = PR_LAYOUT.slot("awb_end", lambda d: 2 * d.sb_m2)
PLIM = PR_LAYOUT.slot("p_lim", lambda d: d.p.p_limit_bar)
QLIM = PR_LAYOUT.slot("q_lim", lambda d: d.p.q_limit_bar_s)
C1 = PR_LAYOUT.slot("c1", lambda d: C1_SQRTK_S_M)
ACCSRC = PR_LAYOUT.slot("acc_src", lambda d: ACC_SOURCES.index(d.p.acceleration_source))
ACCCLAMP = PR_LAYOUT.slot("acc_clamp", lambda d: d.p.acceleration_clamp_mps2)
# arnnc_plus's modifications; the paper's controllers have no such field (0: off)
LEAKW = PR_LAYOUT.slot("leak_w", lambda d: getattr(d.p, "w_leakage_per_s", 0.0))
FREEZEX = PR_LAYOUT.slot("freeze_x", lambda d: getattr(d.p, "freeze_margin_m", 0.0))
FREEZESAT = PR_LAYOUT.slot("freeze_sat", lambda d: getattr(d.p, "freeze_on_saturation", False))
FREEZEP = PR_LAYOUT.slot("freeze_p", lambda d: getattr(d.p, "freeze_pressure_margin_pa", 0.0))
# spool lag: the first-order spool model's decay over one tick, exp(-T/τ); 0 = no spool model
SPA = PR_LAYOUT.slot(
    "sp_a", lambda d: math.exp(-d.dt_s / tau_s) if (tau_s := getattr(d.p, "tau_spool_s", 0.0)) else 0.0
)
PSTAU = PR_LAYOUT.slot("ps_tau", lambda d: getattr(d.p, "ps_est_tau_s", 0.0))  # supply estimate's time constant, s
AFGAM = PR_LAYOUT.slot("af_gam", lambda d: getattr(d.p, "friction_adapt_n_per_m", 0.0))  # friction estimate's γ, N/m
AFMIN = PR_LAYOUT.slot("af_min", lambda d: _with_friction_estimate(d, "friction_af_min_n"))  # its bounds, N
AFMAX = PR_LAYOUT.slot("af_max", lambda d: _with_friction_estimate(d, "friction_af_max_n"))

# ---- state array ---------------------------------------------------------------------------------------------------
ST_LAYOUT = Layout("state")
# the TD on the measured position: td_track works on st[0:3], so these three come first and in this order
ST_TDX = ST_LAYOUT.slot("td_x_m")
ST_TDV = ST_LAYOUT.slot("td_v_mps")
ST_INIT = ST_LAYOUT.slot("td_started")
ST_TH1 = ST_LAYOUT.slot("theta1")  # θ̂1..θ̂4: contiguous, read and written as st[ST_TH1 : ST_TH4 + 1]
ST_TH2 = ST_LAYOUT.slot("theta2")
ST_TH3 = ST_LAYOUT.slot("theta3")
ST_TH4 = ST_LAYOUT.slot("theta4")
ST_BAD = ST_LAYOUT.slot("nonfinite_ticks")
# the second TD, on x̂2 (only with acceleration_source: td): contiguous, st[ST_TD2X : ST_TD2INIT + 1]
ST_TD2X = ST_LAYOUT.slot("td2_x_mps")
ST_TD2V = ST_LAYOUT.slot("td2_v_mps2")
ST_TD2INIT = ST_LAYOUT.slot("td2_started")
ST_SAT = ST_LAYOUT.slot("saturated")  # the last command saturated the valve
# arnnc_plus: the opening of the controller's first-order spool model, normalised to [-1, 1]; the supply pressure
# the controller works with (Pa: the nominal one, or its estimate); the Coulomb friction amplitude (N: the nominal
# one, or its estimate)
ST_XI = ST_LAYOUT.slot("spool_model_opening")
ST_PS = ST_LAYOUT.slot("supply_pa")
ST_AF = ST_LAYOUT.slot("friction_af_n")
N_ST = len(ST_LAYOUT)

# ---- network array: its rows -----------------------------------------------------------------------------------------
NN_LAYOUT = Layout("network")
NN_WP = NN_LAYOUT.slot("wp")  # weights of the p-network
NN_WQ = NN_LAYOUT.slot("wq")  # weights of the q-network
NN_G = NN_LAYOUT.slot("g")  # scratch: g
NN_GD = NN_LAYOUT.slot("g_dot")  # scratch: ġ, then Ẇp
N_NN = len(NN_LAYOUT)

# ---- diagnostic array (the controller's diagnostic_names) ------------------------------------------------------------
DIAG_LAYOUT = Layout("diagnostic")
D_S1 = DIAG_LAYOUT.slot("s1_m")
D_S2 = DIAG_LAYOUT.slot("s2_mps")
D_S3 = DIAG_LAYOUT.slot("s3_bar")
D_P = DIAG_LAYOUT.slot("p_bar")
D_Q = DIAG_LAYOUT.slot("q_bar_s")
D_TH1 = DIAG_LAYOUT.slot("theta1")
D_TH2 = DIAG_LAYOUT.slot("theta2")
D_TH3 = DIAG_LAYOUT.slot("theta3")
D_TH4 = DIAG_LAYOUT.slot("theta4")
D_WPN = DIAG_LAYOUT.slot("wp_norm")
D_WQN = DIAG_LAYOUT.slot("wq_norm")
D_NNP = DIAG_LAYOUT.slot("nnp_mps2")
D_NNQ = DIAG_LAYOUT.slot("nnq_bar_s")
D_TDV = DIAG_LAYOUT.slot("td_v_mps")
D_TDX = DIAG_LAYOUT.slot("td_x_m")
D_PDC = DIAG_LAYOUT.slot("pdot_c0_bar_s")
D_U = DIAG_LAYOUT.slot("u_unclipped_v")
D_BAD = DIAG_LAYOUT.slot("nonfinite_ticks")
D_ACC = DIAG_LAYOUT.slot("acc_mps2")
D_PCLIP = DIAG_LAYOUT.slot("p_clipped")
D_FROZEN = DIAG_LAYOUT.slot("adapt_frozen")
#: the paper's controllers' diagnostics end here; arnnc_plus has the slots below too (its estimates), so the signals
#: of DRC, ARC and ARNNC keep their columns
DIAG = DIAG_LAYOUT.names
D_PS = DIAG_LAYOUT.slot("ps_est_pa")
D_AF = DIAG_LAYOUT.slot("friction_af_n")
DIAG_PLUS = DIAG_LAYOUT.names
