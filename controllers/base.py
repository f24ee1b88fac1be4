"""The controller contract.

A controller is built with its validated ``Params``, the fixed control period and a :class:`Trajectory` (plain data
about the reference: no profile types); it never reads a clock. Each tick the loop calls ``step(t_s, meas, ref)``
with the measurement ``[y_x_m, y_pa_pa, y_pb_pa]`` and the reference row ``[x_m, v_mps, a_mps2, j_mps3]``; the
returned valve command (V) must be finite and within [0, 10] V (the loop clamps it again as a last line of defence
and records what was returned as ``u_ctrl_v``). ``diagnostics()`` returns the internal signals of the last step,
named by ``diagnostic_names``, as a float64 array of that length reused every tick.

Controllers that learn (ARC, ARNNC) also implement :class:`LearningController`: their learned state can be saved
after a run and loaded into a new one (``--warm-start``). :func:`rig.tools.check.check_controller` tests all of this for
any controller, shipped or plugged in.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict

from rig.core.contract import U_MAX_V, U_MIN_V

__all__ = [
    "KERNEL_BACKSTEPPING",
    "KERNEL_BASELINE",
    "Controller",
    "ControllerKernel",
    "ControllerParams",
    "LearningController",
    "Trajectory",
    "U_MAX_V",
    "U_MIN_V",
    "learned_state_of",
    "sinusoid_trajectory",
]


class ControllerParams(BaseModel):
    """Base of every controller's gains: unknown names are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


@dataclass(frozen=True)
class Trajectory:
    """What a controller may know of its reference before the run starts.

    ``sample(t_s)`` returns the (N, 4) array ``[x_m, v_mps, a_mps2, j_mps3]`` at the times ``t_s`` (s);
    ``period_s`` is the period of a periodic reference (None if it has none); ``duration_s`` the time the run
    covers; ``kind`` the reference's kind as the profile names it (``sinusoid``, ``smoothed_step``, ...).
    """

    kind: str
    period_s: float | None
    duration_s: float
    sample: Callable[[np.ndarray], np.ndarray]

    @property
    def span_s(self) -> float:
        """One period of a periodic reference, else the whole run (s)."""
        return self.period_s if self.period_s else self.duration_s


def sinusoid_trajectory(
    amplitude_m: float = 0.09, frequency_hz: float = 0.25, phase_rad: float = -math.pi / 2, duration_s: float = 40.0
) -> Trajectory:
    """A sinusoid as a :class:`Trajectory` (warm-ups and conformance checks; profiles build their own)."""
    w = 2.0 * math.pi * frequency_hz

    def sample(t_s: np.ndarray) -> np.ndarray:
        ph = w * np.asarray(t_s, dtype=np.float64) + phase_rad
        s, c = np.sin(ph), np.cos(ph)
        return np.column_stack(
            [amplitude_m * s, amplitude_m * w * c, -amplitude_m * w * w * s, -amplitude_m * w**3 * c]
        )

    return Trajectory("sinusoid", 1.0 / frequency_hz, duration_s, sample)


#: the tick functions the compiled lockstep loop (:mod:`rig.run.compiled`) can call, by :attr:`ControllerKernel.kind`
KERNEL_BASELINE = 0  # rig.controllers.baseline.baseline_step(st, pr, meas, ref, diag)
KERNEL_BACKSTEPPING = 1  # rig.controllers.backstepping.kernels.bs_step(st, pr, meas, ref, centres, nn, diag)


@dataclass(frozen=True)
class ControllerKernel:
    """A controller's tick as a numba kernel and its arrays, for the compiled lockstep loop to call directly.

    The arrays are the controller's own, updated in place by the kernel: after the loop the controller is exactly as
    if its :meth:`Controller.step` had run each tick (learned state, diagnostics). ``diag[:n_diag]`` is what
    :meth:`Controller.diagnostics` returns. ``centres`` (n, 2) and ``nn`` (rows, n) are the RBF networks' (unused,
    but typed the same, by the baseline). Every array is float64 and C-contiguous.
    """

    kind: int
    st: np.ndarray
    pr: np.ndarray
    diag: np.ndarray
    n_diag: int
    centres: np.ndarray = field(default_factory=lambda: np.zeros((1, 2)))
    nn: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))


class Controller(ABC):
    name: ClassVar[str] = "?"
    description: ClassVar[str] = ""
    Params: ClassVar[type[ControllerParams]] = ControllerParams
    diagnostic_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: ControllerParams, period_s: float, trajectory: Trajectory | None) -> None:
        """``period_s`` is the fixed control period (s); ``trajectory`` what is known of the reference."""
        self.params = params
        self.period_s = float(period_s)
        self.trajectory = trajectory

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial state; the same inputs afterwards give the same outputs."""

    @abstractmethod
    def step(self, t_s: float, meas: np.ndarray, ref: np.ndarray) -> float:
        """One control period: the valve command (V, finite, in [0, 10]) for ``meas`` and reference row ``ref``."""

    @abstractmethod
    def diagnostics(self) -> np.ndarray:
        """Internal signals of the last step, in the order of ``diagnostic_names``."""

    def describe(self) -> dict[str, Any]:
        """Name and parameters for the run record."""
        return {"name": self.name, "params": self.params.model_dump()}

    @classmethod
    def offers_kernel(cls) -> bool:
        """Whether :meth:`kernel` gives a kernel (False, the default: a plug-in's controller runs on the Python
        loop). A built-in's subclass that overrides :meth:`step` offers none."""
        return False

    def kernel(self) -> ControllerKernel | None:
        """This controller's tick as a kernel the compiled lockstep loop calls, or None (:meth:`offers_kernel`)."""
        return None

    @classmethod  # noqa: B027 - an optional hook: most controllers compile nothing
    def warm_up(cls) -> None:
        """Compile (or load from cache) any kernels before a timed loop starts."""


@runtime_checkable
class LearningController(Protocol):
    """A controller whose learned state outlives a run (``controller_state.json``, ``--warm-start``)."""

    def learned_state(self) -> dict[str, Any] | None:
        """The learned state now, JSON-serialisable; None when this configuration learns nothing."""

    def load_learned_state(self, state: dict[str, Any]) -> None:
        """Start from ``state``; raises ValueError if it does not fit this controller."""


def learned_state_of(controller: Controller) -> dict[str, Any] | None:
    """The controller's learned state, or None if it does not learn."""
    return controller.learned_state() if isinstance(controller, LearningController) else None
