"""DRC, ARC, ARNNC and arnnc_plus as controllers: the kernel with its switches, the RBF centres, learned state."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from rig.controllers.backstepping.kernels import bs_step
from rig.controllers.backstepping.layout import (
    DIAG,
    DIAG_PLUS,
    N_NN,
    N_ST,
    NN_WP,
    NN_WQ,
    ST_AF,
    ST_PS,
    ST_TH1,
    ST_TH4,
)
from rig.controllers.backstepping.params import ARNNCPlusParams, BacksteppingParams, pack_params
from rig.controllers.base import (
    KERNEL_BACKSTEPPING,
    Controller,
    ControllerKernel,
    Trajectory,
    sinusoid_trajectory,
)


def rbf_centres(trajectory: Trajectory | None, n: int, mode: str = "auto") -> np.ndarray:
    """``n`` RBF centres (x1r, ẋ1r) spread evenly along one period of the reference, shape (n, 2).

    ``time``: at equal time steps; ``arc_length``: at equal distances along the (x1r, ẋ1r) curve, so that a step
    reference's long plateaus do not take every centre (docs/controllers.md#rbf-networks). An aperiodic reference
    spreads them over the whole run.
    """
    if trajectory is None:
        return np.zeros((n, 2))
    span = trajectory.span_s
    if mode == "auto":
        mode = "time" if trajectory.kind == "sinusoid" else "arc_length"
    if mode == "time":
        t = np.arange(n) * span / n
        return np.ascontiguousarray(trajectory.sample(t)[:, :2])
    t = np.linspace(0.0, span, 200_001)
    r = trajectory.sample(t)[:, :2]
    seg = np.hypot(np.diff(r[:, 0]), np.diff(r[:, 1]))
    s = np.concatenate(([0.0], np.cumsum(seg)))
    targets = np.arange(n) * s[-1] / n
    idx = np.searchsorted(s, targets, side="left").clip(0, len(s) - 1)
    return np.ascontiguousarray(r[idx])


# ---- controllers -----------------------------------------------------------------------------------------------------
class Backstepping(Controller):
    """The backstepping core as a controller: the kernel :func:`bs_step` with the class's two switches (``adapt``:
    θ̂ adapts; ``use_nn``: the RBF networks run), the parameter array packed once, and the learned state."""

    adapt: ClassVar[bool] = False
    use_nn: ClassVar[bool] = False
    Params = BacksteppingParams
    diagnostic_names = DIAG
    params: BacksteppingParams  # the base class's, as __init__ takes it

    def __init__(self, params: BacksteppingParams, period_s: float, trajectory: Trajectory | None = None) -> None:
        super().__init__(params, period_s, trajectory)
        self._pr = pack_params(params, self.period_s, self.adapt, self.use_nn)
        n = params.neurons
        self.centres = rbf_centres(trajectory, n, params.rbf_centres) if self.use_nn else np.zeros((n, 2))
        self._nn = np.zeros((N_NN, n))
        self._st = np.zeros(N_ST)
        # the kernel writes every diagnostic slot; a controller shows its own (a view, made once: no allocation in
        # the tick)
        self._diag = np.zeros(len(DIAG_PLUS))
        self._shown = self._diag[: len(self.diagnostic_names)]
        self.reset()

    def reset(self) -> None:
        self._st[:] = 0.0
        self._st[ST_TH1 : ST_TH4 + 1] = self.params.theta_design()[0]
        self._st[ST_PS] = self.params.ps_pa  # arnnc_plus's supply estimate starts from the nominal supply
        self._st[ST_AF] = self.params.friction_af_n  # and its friction estimate from the nominal friction
        self._nn[:] = 0.0
        self._diag[:] = 0.0

    def step(self, t_s: float, meas: np.ndarray, ref: np.ndarray) -> float:
        return bs_step(self._st, self._pr, meas, ref, self.centres, self._nn, self._diag)

    def diagnostics(self) -> np.ndarray:
        return self._shown

    @classmethod
    def offers_kernel(cls) -> bool:
        # a subclass with its own tick or its own diagnostics (the compiled loop calls neither): the Python loop
        return cls.step is Backstepping.step and cls.diagnostics is Backstepping.diagnostics

    def kernel(self) -> ControllerKernel | None:
        if not self.offers_kernel():
            return None
        return ControllerKernel(
            KERNEL_BACKSTEPPING, self._st, self._pr, self._diag, len(self._shown), self.centres, self._nn
        )

    # learned state, for warm starts ----------------------------------------------------------------------------------
    def learned_state(self) -> dict[str, Any] | None:
        """θ̂ and the network weights now, with what they depend on (None for DRC: it learns nothing)."""
        if not self.adapt:
            return None
        return {
            "controller": self.name,
            "theta": self._st[ST_TH1 : ST_TH4 + 1].tolist(),
            "neurons": self.params.neurons,
            "wp": self._nn[NN_WP].tolist(),
            "wq": self._nn[NN_WQ].tolist(),
            "centres": self.centres.tolist() if self.use_nn else None,
        }

    def load_learned_state(self, state: dict[str, Any]) -> None:
        """Start from an earlier run's θ̂ (and weights); raises ValueError if they do not fit this controller."""
        theta = np.asarray(state.get("theta", []), dtype=float)
        if theta.shape != (4,) or not np.all(np.isfinite(theta)):
            raise ValueError("its theta is not four finite numbers")
        _, lo, hi = self.params.theta_design()
        self._st[ST_TH1 : ST_TH4 + 1] = np.clip(theta, lo, hi)
        if self.use_nn:
            wp = np.asarray(state.get("wp") or [], dtype=float)
            wq = np.asarray(state.get("wq") or [], dtype=float)
            n = self.params.neurons
            if wp.shape != (n,) or wq.shape != (n,):
                raise ValueError(f"it has {len(wp)} neurons, this controller {n}")
            c = state.get("centres")
            if c is None or not np.allclose(np.asarray(c), self.centres, atol=1e-9):
                raise ValueError("its RBF centres differ (a different reference trajectory)")
            self._nn[NN_WP] = np.clip(wp, -self.params.delta_p, self.params.delta_p)
            self._nn[NN_WQ] = np.clip(wq, -self.params.delta_q, self.params.delta_q)

    @classmethod
    def warm_up(cls) -> None:
        c = cls(cls.Params(), 1e-3, sinusoid_trajectory())
        c.step(0.0, np.array([-0.09, 4.6e5, 4.9e5]), np.array([-0.09, 0.0, 0.2, 0.0]))


class DRC(Backstepping):
    name = "drc"
    description = "deterministic robust control: the backstepping core with θ̂ fixed (paper's baseline 1)"


class ARC(Backstepping):
    name = "arc"
    description = "adaptive robust control: DRC plus projection adaptation of θ (paper's baseline 2)"
    adapt = True


class ARNNC(Backstepping):
    name = "arnnc"
    description = "adaptive robust neural network control: ARC plus two 48-neuron RBF networks (the paper's)"
    adapt = True
    use_nn = True


class ARNNCPlus(Backstepping):
    name = "arnnc_plus"
    description = (
        "ARNNC with a practitioner's modifications (stiffer loops, faster TD, load-aware bounds, valve dead band, "
        "leakage, freeze on a cushion or saturation, supply and friction estimates, spool-lag inversion), each a switch"
    )
    adapt = True
    use_nn = True
    Params = ARNNCPlusParams
    diagnostic_names = DIAG_PLUS
