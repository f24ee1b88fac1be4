"""DRC, ARC and ARNNC of Chen, Tao & Liu (2019): one backstepping core with switches (docs/controllers.md).

The core, per tick (docs/controllers.md#tick): Han's TD velocity from the measured position; sliding surfaces s1,
s2, s3; the virtual load pressure p with its analytic partial derivatives and the calculable part of ṗ; the virtual
pressure-rate control q; and the inversion of the controller's nominal valve model (paper eq. 3,
docs/controllers.md#valve-model) from q to a valve voltage clipped to [0, 10] V. The controllers differ only by
switches:

* ``drc``   — θ̂ fixed at θ̂(0); robust feedback only.
* ``arc``   — plus Yao's discontinuous projection adaptation of θ = [1/M, offset, two pressure-rate offsets].
* ``arnnc`` — plus two RBF networks on the reference (x1r, ẋ1r), centres spread along one reference period,
  weight laws driven by κ·s1 with element-wise projection.
* ``arnnc_plus`` — ARNNC with the modifications a practitioner makes, each a switch (``ARNNC_PLUS_SWITCHES``).

The controllers see only what a real rig measures (position, two pressures). Their model is the nominal one of
docs/controllers.md#nominal-values (polytropic temperatures, ideal linear valve, b·v + Af·tanh(v/vf) friction,
nominal dead volumes), never the plant's truth. Where the paper is ambiguous the recommended reading of
docs/readings.md is the default and the alternative is a parameter (A10 κ, A12 projection, A20 heat model, A25 NN
in x̂̇2, A26 friction at ẋ1r).

Modules: :mod:`.layout` (the flat arrays' layouts), :mod:`.kernels` (the numba tick), :mod:`.params` (gains,
bounds, readings, packing), :mod:`.laws` (the controller classes).
"""

from rig.controllers.backstepping.laws import ARC, ARNNC, DRC, ARNNCPlus, Backstepping
from rig.controllers.backstepping.params import ARNNC_PLUS_SWITCHES, ARNNCPlusParams, BacksteppingParams

__all__ = [
    "ARC",
    "ARNNC",
    "ARNNC_PLUS_SWITCHES",
    "DRC",
    "ARNNCPlus",
    "ARNNCPlusParams",
    "Backstepping",
    "BacksteppingParams",
]
