"""A small state-feedback position law, as an outside controller plugs into the rig.

u = u_null + k_ff·ẋr + k_x·(xr − y) + k_v·(ẋr − v̂) − k_p·(pa − pb·Ab/Aa − p_hold)

A proportional valve sets a flow, and a flow a velocity, so the velocity feed-forward does most of the work; the
position and velocity errors correct it and the pressure term damps the pneumatic spring. v̂ is a first-order
filtered difference of the measured position. The command is clipped to the valve's 0–10 V, as the contract asks
(rig.controllers.base); the unclipped value is a diagnostic. No clock is read: the period is given at construction.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from rig.controllers.base import Controller, ControllerParams, Trajectory


class StateFeedback(Controller):
    name = "state_feedback"
    description = "example plugin: velocity feed-forward plus position, velocity and pressure feedback"
    diagnostic_names = ("err_m", "v_hat_mps", "u_unclipped_v")

    class Params(ControllerParams):
        u_null_v: float = Field(5.0, ge=4.0, le=6.0, description="the valve's centre")
        k_ff_v_s_per_m: float = Field(16.0, ge=0.0, le=1e3, description="velocity feed-forward")
        k_x_v_per_m: float = Field(400.0, ge=0.0, le=1e5, description="position error gain")
        k_v_v_s_per_m: float = Field(2.0, ge=0.0, le=1e3, description="velocity error gain")
        k_p_v_per_pa: float = Field(2e-6, ge=0.0, le=1e-3, description="net pressure damping")
        area_ratio: float = Field(0.9, gt=0.0, le=1.0, description="annulus over piston area, Ab/Aa")
        velocity_filter_hz: float = Field(30.0, gt=0.0, le=500.0)

    def __init__(self, params: Params, period_s: float, trajectory: Trajectory | None = None) -> None:
        super().__init__(params, period_s, trajectory)
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * params.velocity_filter_hz * self.period_s)
        self._diag = np.zeros(len(self.diagnostic_names))
        self.reset()

    def reset(self) -> None:
        self._y_prev: float | None = None
        self._v_hat = 0.0
        self._p_hold: float | None = None
        self._diag[:] = 0.0

    def step(self, t_s: float, meas: np.ndarray, ref: np.ndarray) -> float:
        p = self.params
        y, pa, pb = float(meas[0]), float(meas[1]), float(meas[2])
        if self._y_prev is None:
            self._y_prev = y
            self._p_hold = pa - p.area_ratio * pb  # what holds the piston where it starts
        raw_v = (y - self._y_prev) / self.period_s
        self._v_hat += self._alpha * (raw_v - self._v_hat)
        self._y_prev = y
        err = float(ref[0]) - y
        u = (
            p.u_null_v
            + p.k_ff_v_s_per_m * float(ref[1])
            + p.k_x_v_per_m * err
            + p.k_v_v_s_per_m * (float(ref[1]) - self._v_hat)
            - p.k_p_v_per_pa * (pa - p.area_ratio * pb - self._p_hold)
        )
        self._diag[0] = err
        self._diag[1] = self._v_hat
        self._diag[2] = u
        return min(10.0, max(0.0, u))

    def diagnostics(self) -> np.ndarray:
        return self._diag
