"""The standard constants of the rig's physics (air as an ideal gas, gravity, the atmosphere), apart from the laws
in :mod:`rig.core.physics` so that what only needs a constant (a plant's parameters, a profile's validation) does not
import numba with them."""

from __future__ import annotations

import math

#: specific gas constant of air (J/(kg·K))
R_J_KGK = 287.0
#: ratio of specific heats of air
GAMMA = 1.4
#: standard gravity (m/s²)
G_MPS2 = 9.81
#: standard atmosphere (Pa)
P_ATM_PA = 1.013e5
#: pascal per bar: the paper writes pressures in bar
PA_PER_BAR = 1e5
#: the choked-flow constant C1 = sqrt(γ/R · (2/(γ+1))^((γ+1)/(γ−1))) of the mass-flow law, in sqrt(K)·s/m
C1_SQRTK_S_M = math.sqrt(GAMMA / R_J_KGK * (2.0 / (GAMMA + 1.0)) ** ((GAMMA + 1.0) / (GAMMA - 1.0)))
