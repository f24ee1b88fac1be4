"""A deliberately simple simulated cylinder, as an outside backend plugs into the rig.

Isothermal chambers filled and vented through a valve whose mass flow is proportional to the spool opening and to
the pressure drop, a piston with viscous friction and end stops, a position sensor with seeded noise. It is much
cruder than the rig's own ``sim`` backend (rig.plant.kernels) and is here to show the contract
(rig.drivers.base): a class method ``create(setup)``, the private hooks ``_open``, ``_read``, ``_write``, and
``observed_command_v`` so that ``rig check backend`` can see the safe command arrive.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rig.core.errors import InputError
from rig.drivers.base import Backend, RunSetup

R_T_J_KG = 287.0 * 293.15  # isothermal air at 20 °C
P0_PA = 1.013e5
PS_PA = 6.0e5
G_MPS2 = 9.81


class LinearCylinder(Backend):
    name = "linear_cylinder"
    description = "example plugin: isothermal chambers, a linear valve, viscous friction (crude on purpose)"
    truth_names = ("true_x_m", "true_v_mps", "true_pa_pa", "true_pb_pa")
    injects_sensor_disturbance = True

    #: valve conductance (kg/(s·Pa)) at full opening, viscous friction (N·s/m), integration substeps per tick
    KV = 1.2e-8
    B_NS_M = 150.0
    SUBSTEPS = 10

    def __init__(self, setup: RunSetup) -> None:
        super().__init__()
        p = setup.plant
        self.setup = setup
        self.aa = math.pi * p.bore_m**2 / 4
        self.ab = math.pi * (p.bore_m**2 - p.rod_m**2) / 4
        self.half = p.stroke_m / 2
        self.v0a, self.v0b = p.v0a_m3, p.v0b_m3
        self.m = p.m0_kg + p.payload_kg
        rng = np.random.default_rng(setup.seed)
        self._noise = rng.standard_normal(setup.n_ticks + 1) * p.x_noise_m
        self._dist = np.zeros(setup.n_ticks + 1)
        self._dist[: len(setup.dist_x_m)] = setup.dist_x_m[: setup.n_ticks + 1]
        self._meas = np.zeros(3)
        self._x = np.zeros(4)
        self._u = self.safe_command()
        self._tick = 0

    @classmethod
    def create(cls, setup: RunSetup) -> LinearCylinder:
        cls.check_options(setup)
        return cls(setup)

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:
        if setup.options:
            raise InputError(f"linear_cylinder backend: takes no options, got {', '.join(sorted(setup.options))}")

    def _open(self) -> None:
        x0 = self.setup.x0_m
        pb = 0.8 * PS_PA
        pa = (self.m * G_MPS2 + pb * self.ab + P0_PA * (self.aa - self.ab)) / self.aa  # at rest
        self._x[:] = (x0, 0.0, pa, pb)
        self._u = self.safe_command()
        self._tick = 0

    def _advance(self, n_ticks: int) -> None:
        h = self.setup.period_s / self.SUBSTEPS
        s = min(1.0, max(-1.0, (self._u - 5.0) / 5.0))
        x, v, pa, pb = self._x
        for _ in range(n_ticks * self.SUBSTEPS):
            if s >= 0.0:
                ma, mb = self.KV * s * (PS_PA - pa), -self.KV * s * (pb - P0_PA)
            else:
                ma, mb = self.KV * s * (pa - P0_PA), -self.KV * s * (PS_PA - pb)
            va = self.v0a + self.aa * (self.half + x)
            vb = self.v0b + self.ab * (self.half - x)
            pa += h * (R_T_J_KG * ma - pa * self.aa * v) / va
            pb += h * (R_T_J_KG * mb + pb * self.ab * v) / vb
            force = pa * self.aa - pb * self.ab - P0_PA * (self.aa - self.ab) - self.B_NS_M * v - self.m * G_MPS2
            v += h * force / self.m  # semi-implicit Euler: velocity first, then position with the new velocity
            x += h * v
            if abs(x) > self.half:  # an end stop: the piston stops there
                x, v = math.copysign(self.half, x), 0.0
        self._x[:] = (x, v, pa, pb)

    def _read(self, tick: int) -> np.ndarray:
        if tick > self.setup.n_ticks:
            raise IndexError(f"linear_cylinder: tick {tick} beyond the {self.setup.n_ticks} ticks of the run")
        self._advance(max(0, tick - self._tick))
        self._tick = tick
        self._meas[0] = self._x[0] + self._noise[tick] + self._dist[tick]
        self._meas[1] = self._x[2]
        self._meas[2] = self._x[3]
        return self._meas

    def _write(self, u_v: float) -> None:
        self._u = float(u_v)

    def truth(self) -> np.ndarray:
        return self._x

    def observed_command_v(self) -> float:
        return self._u

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "model": "isothermal chambers, linear valve, viscous friction",
            "kv_kg_s_pa": self.KV,
            "b_ns_m": self.B_NS_M,
            "mass_kg": self.m,
        }
