"""Plugins for the campaign and tune tests, named by module:Class (workers import them as a user's plugin).

* ``Exploding``: the baseline, raising at ``explode_at_s`` when set: a point whose run raises.
* ``Toy`` + ``Echo``: a controller and a static "plant" whose tracking error is a known function of two gains,
  ``e = ((a − 0.3)² + (b + 0.2)² + 0.01) mm``: a tuning problem with a known optimum at a = 0.3, b = −0.2.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
from pydantic import Field

from rig.controllers.base import Controller, ControllerParams
from rig.controllers.baseline import BaselineController
from rig.drivers.base import Backend, RunSetup

GAIN_M_PER_V = 0.02  # the echo plant: position = (u − 5 V) × 20 mm/V
OPTIMUM = (0.3, -0.2)


class ExplodingParams(BaselineController.Params):  # type: ignore[name-defined,misc]
    explode_at_s: Optional[float] = None


class Exploding(BaselineController):
    name = "exploding"
    description = "test: the baseline, raising at explode_at_s"
    Params = ExplodingParams

    def step(self, t_s, meas, ref):
        at = self.params.explode_at_s
        if at is not None and t_s >= at:
            raise RuntimeError(f"boom at {t_s:.3f} s")
        return super().step(t_s, meas, ref)


class ToyParams(ControllerParams):
    a: float = Field(0.0, ge=-10, le=10)
    b: float = Field(0.0, ge=-10, le=10)


def toy_error_m(a: float, b: float) -> float:
    return ((a - OPTIMUM[0]) ** 2 + (b - OPTIMUM[1]) ** 2 + 0.01) * 1e-3


class Toy(Controller):
    name = "toy"
    description = "test: commands the reference plus a known error through the echo plant"
    Params = ToyParams

    def reset(self) -> None:
        self._e = toy_error_m(self.params.a, self.params.b)

    def step(self, t_s, meas, ref):
        return 5.0 + (ref[0] + self._e) / GAIN_M_PER_V

    def diagnostics(self):
        return np.zeros(0)


class Echo(Backend):
    """A static plant: the position is the last command mapped linearly; pressures stay at 3 bar."""

    name = "echo"

    def __init__(self, setup: RunSetup) -> None:
        super().__init__()
        self.setup = setup
        self._u = self.safe_command()
        self._meas = np.array([setup.x0_m, 3e5, 3e5])

    @classmethod
    def create(cls, setup: RunSetup) -> Echo:
        return cls(setup)

    def _open(self) -> None:
        self._u = self.safe_command()

    def _read(self, tick: int) -> np.ndarray:
        self._meas[0] = (self._u - 5.0) * GAIN_M_PER_V
        return self._meas

    def _write(self, u_v: float) -> None:
        self._u = float(u_v)

    def observed_command_v(self) -> float:
        return self._u

    def describe(self) -> dict[str, Any]:
        return {"name": self.name}
