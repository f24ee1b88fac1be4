"""Physics shared by the truth plant (:mod:`rig.plant.kernels`) and the controllers' nominal model.

Only laws of nature and standard constants live here: air as an ideal gas and the ISO 6358 flow function. What a
plant *is* (its parameters, friction, valve edges) stays in ``rig.drivers``; what a controller *assumes* stays in
``rig.controllers``. Both import this module and never each other (docs/plant.md#valve).
"""

from __future__ import annotations

import math

from numba import njit

from rig.core.constants import C1_SQRTK_S_M, G_MPS2, GAMMA, P_ATM_PA, PA_PER_BAR, R_J_KGK

__all__ = ["C1_SQRTK_S_M", "G_MPS2", "GAMMA", "PA_PER_BAR", "P_ATM_PA", "R_J_KGK", "flow_function"]


@njit(cache=True, error_model="numpy")
def flow_function(r, b, r_lam):
    """ISO 6358 / Sanville flow function φ(r) of the pressure ratio ``r`` = p_down / p_up (docs/plant.md#valve).

    1 below the critical ratio ``b`` (choked), an ellipse above it, and linear to 0 at r = 1 above ``r_lam`` so
    that the flow is laminar (and its derivative finite) for nearly equal pressures.
    """
    if r <= b:
        return 1.0
    if r <= r_lam:
        z = (r - b) / (1.0 - b)
        return math.sqrt(1.0 - z * z)
    z = (r_lam - b) / (1.0 - b)
    return math.sqrt(1.0 - z * z) * (1.0 - r) / (1.0 - r_lam)
