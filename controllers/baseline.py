"""Baseline: the controller a test engineer tries first on a servo-pneumatic axis.

PID on the position error with velocity and acceleration feed-forward from the reference, the derivative taken
on the TD velocity estimate (docs/controllers.md#tracking-differentiator) rather than on the raw quantised position,
and anti-windup by conditional integration plus a clamp on the integral term. It needs no plant model, so it runs
the whole rig path before the paper's controllers are tuned, and it is the yardstick they must beat.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydantic import Field

from rig.controllers.base import KERNEL_BASELINE, Controller, ControllerKernel, ControllerParams, Trajectory
from rig.controllers.td import td_track
from rig.core.physics import G_MPS2, P_ATM_PA

# state layout
S_TDX, S_TDV, S_INIT, S_INT = range(4)  # the first three are the TD's (td_track)
# params layout
(P_KP, P_KI, P_KD, P_KV, P_KA, P_ILIM, P_BIAS, P_TDR, P_TDH0, P_DT, P_KF, P_MFF, P_SA, P_SB, P_P0, P_G, P_FC, P_B) = (
    range(18)
)
DIAG = (
    "err_m",
    "td_x_m",
    "td_v_mps",
    "p_term_v",
    "i_term_v",
    "d_term_v",
    "ff_term_v",
    "force_n",
    "f_term_v",
    "u_unclipped_v",
)


@njit(cache=True)
def baseline_step(st, pr, meas, ref, diag):
    """One tick of the baseline; ``st`` (state) and ``diag`` are updated in place; returns u (V) in [0, 10]."""
    dt = pr[P_DT]
    y_x = meas[0]
    y_pa = meas[1]
    y_pb = meas[2]
    v_hat = td_track(st, y_x, pr[P_TDR], pr[P_TDH0], dt)
    e = ref[0] - y_x
    de = ref[1] - v_hat
    p_term = pr[P_KP] * e
    d_term = pr[P_KD] * de
    ff = pr[P_KV] * ref[1] + pr[P_KA] * ref[2]
    # net pneumatic force against the force the nominal mass needs: damps the pneumatic-spring resonance,
    # which a heavy payload pulls down towards the position loop's crossover; the integral takes up the rest
    force = y_pa * pr[P_SA] - y_pb * pr[P_SB] - pr[P_P0] * (pr[P_SA] - pr[P_SB])
    f_ref = pr[P_MFF] * (pr[P_G] + ref[2]) + pr[P_FC] * math.tanh(ref[1] / 0.01) + pr[P_B] * ref[1]
    f_term = -pr[P_KF] * (force - f_ref)
    u_free = 5.0 + pr[P_BIAS] + p_term + d_term + ff + f_term
    integ = st[S_INT]
    u = u_free + integ
    # conditional integration: hold the integral while the output is saturated in the error's direction
    if not ((u >= 10.0 and e > 0.0) or (u <= 0.0 and e < 0.0)):
        integ += pr[P_KI] * e * dt
        lim = pr[P_ILIM]
        if integ > lim:
            integ = lim
        elif integ < -lim:
            integ = -lim
        st[S_INT] = integ
    u = u_free + integ
    diag[0] = -e
    diag[1] = st[S_TDX]
    diag[2] = v_hat
    diag[3] = p_term
    diag[4] = integ
    diag[5] = d_term
    diag[6] = ff
    diag[7] = force
    diag[8] = f_term
    diag[9] = u
    return min(10.0, max(0.0, u))  # the contract's range; the unclipped value stays a diagnostic


class BaselineController(Controller):
    name = "baseline"
    description = "PID + velocity/acceleration feed-forward, anti-windup, TD velocity"
    diagnostic_names = DIAG

    class Params(ControllerParams):
        kp_v_per_m: float = Field(150.0, ge=0.0, le=1e5)
        ki_v_per_m_s: float = Field(1000.0, ge=0.0, le=1e6)
        kd_v_s_per_m: float = Field(0.5, ge=0.0, le=1e4)
        kv_ff_v_s_per_m: float = Field(3.0, ge=-1e3, le=1e3, description="velocity feed-forward")
        ka_ff_v_s2_per_m: float = Field(0.0, ge=-1e3, le=1e3, description="acceleration feed-forward")
        i_limit_v: float = Field(2.0, ge=0.0, le=5.0, description="clamp on the integral term")
        u_bias_v: float = Field(0.0, ge=-5.0, le=5.0, description="constant offset, e.g. a known valve null")
        td_r_mps2: float = Field(100.0, gt=0.0, le=1e5)
        td_h0_s: float = Field(0.03, gt=0.0, le=1.0)
        kf_v_per_n: float = Field(0.005, ge=0.0, le=1.0, description="net pneumatic force feedback")
        m_ff_kg: float = Field(1.5, ge=0.0, le=1000.0, description="nominal moving mass for the force reference")
        fc_ff_n: float = Field(35.0, ge=0.0, le=1e4, description="nominal Coulomb friction in the force reference")
        b_ff_ns_m: float = Field(50.0, ge=0.0, le=1e5, description="nominal viscous friction in the force reference")
        bore_m: float = Field(0.063, gt=0.0, le=0.5)
        rod_m: float = Field(0.020, gt=0.0, le=0.5)

    Params.__name__ = "BaselineParams"

    def __init__(
        self, params: BaselineController.Params, period_s: float, trajectory: Trajectory | None = None
    ) -> None:
        super().__init__(params, period_s, trajectory)
        p = params
        self._pr = np.array(
            [
                p.kp_v_per_m,
                p.ki_v_per_m_s,
                p.kd_v_s_per_m,
                p.kv_ff_v_s_per_m,
                p.ka_ff_v_s2_per_m,
                p.i_limit_v,
                p.u_bias_v,
                p.td_r_mps2,
                p.td_h0_s,
                self.period_s,
                p.kf_v_per_n,
                p.m_ff_kg,
                math.pi * p.bore_m**2 / 4,
                math.pi * (p.bore_m**2 - p.rod_m**2) / 4,
                P_ATM_PA,
                G_MPS2,
                p.fc_ff_n,
                p.b_ff_ns_m,
            ]
        )
        self._st = np.zeros(4)
        self._diag = np.zeros(len(DIAG))

    def reset(self) -> None:
        self._st[:] = 0.0
        self._diag[:] = 0.0

    def step(self, t_s: float, meas: np.ndarray, ref: np.ndarray) -> float:
        return baseline_step(self._st, self._pr, meas, ref, self._diag)

    def diagnostics(self) -> np.ndarray:
        return self._diag

    @classmethod
    def offers_kernel(cls) -> bool:
        # a subclass with its own tick or its own diagnostics (the compiled loop calls neither): the Python loop
        return cls.step is BaselineController.step and cls.diagnostics is BaselineController.diagnostics

    def kernel(self) -> ControllerKernel | None:
        if not self.offers_kernel():
            return None
        return ControllerKernel(KERNEL_BASELINE, self._st, self._pr, self._diag, len(self._diag))

    @classmethod
    def warm_up(cls) -> None:
        c = cls(cls.Params(), 1e-3)
        c.step(0.0, np.zeros(3), np.zeros(4))
