"""The controller contract.

A controller is built with its validated ``Params``, the fixed control period and the profile's reference; it
never reads a clock. Each tick the loop calls ``step(t_s, meas, ref)`` with the measurement
``[y_x_m, y_pa_pa, y_pb_pa]`` and the reference ``[x_m, v_mps, a_mps2, j_mps3]`` and writes the returned valve
command (V), clamped to [0, 10] V by the loop. ``diagnostics()`` returns the internal signals of the last step,
named by ``diagnostic_names``, as a float64 array reused every tick.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict


class ControllerParams(BaseModel):
    """Base of every controller's gains: unknown names are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Controller(ABC):
    name: ClassVar[str] = "?"
    description: ClassVar[str] = ""
    Params: ClassVar[type[ControllerParams]] = ControllerParams
    diagnostic_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: ControllerParams, period_s: float, reference: Any) -> None:
        """``period_s`` is the fixed control period (s); ``reference`` the profile's reference spec."""
        self.params = params
        self.period_s = float(period_s)
        self.reference = reference

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial state; the same inputs afterwards give the same outputs."""

    @abstractmethod
    def step(self, t_s: float, meas: np.ndarray, ref: np.ndarray) -> float:
        """One control period: the valve command (V) for measurement ``meas`` and reference row ``ref``."""

    @abstractmethod
    def diagnostics(self) -> np.ndarray:
        """Internal signals of the last step, in the order of ``diagnostic_names``."""

    def describe(self) -> dict[str, Any]:
        """Name and parameters for the run record."""
        return {"name": self.name, "params": self.params.model_dump()}

    @classmethod
    def warm_up(cls) -> None:
        """Compile (or load from cache) any kernels before a timed loop starts."""
