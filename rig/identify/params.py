"""What ``rig identify`` may fit: the default group, the fields that are not plant physics, their bounds and
scales, and the ``--params`` list (docs/identification.md).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import cast

import annotated_types as at

from rig.core.errors import InputError
from rig.core.formats import comma_names
from rig.plant.params import PlantParams

#: the default group: friction per direction, viscous friction, dead volumes, valve null, overlap, A_max, spool
#: bandwidth and wall heat transfer
DEFAULT_PARAMS = (
    "fc_ext_n",
    "fc_ret_n",
    "fs_ext_n",
    "fs_ret_n",
    "sigma2_ns_m",
    "v0a_m3",
    "v0b_m3",
    "u_null_v",
    "overlap",
    "amax_m2",
    "spool_hz",
    "heat_transfer_w_m2k",
)
#: fields that are not plant physics (sensors, integration, initial conditions, the test case's payload)
NOT_FITTABLE = (
    "payload_kg",
    "x_quant_m",
    "x_noise_m",
    "p_quant_pa",
    "p_noise_pa",
    "p_offset_max_pa",
    "h_sim_s",
    "x0_m",
    "pb0_over_ps",
)
#: the scale of a parameter whose value says nothing of its resolution (the null sits near 5 V; an offset is 0)
TYPICAL_SCALE = {
    "u_null_v": 0.05,
    "overlap": 0.03,
    "mass_variation_per_m": 1.0,
    "friction_p_coeff_per_bar": 0.05,
    "alk_m2": 1e-7,
    "heat_transfer_w_m2k": 30.0,
}
OFFSET_SCALE_PA = 1000.0
OFFSET_BOUND_PA = 5e4
#: segments start only where the piston moves at least this fast (see segment_starts)
START_SPEED_MPS = 0.02
#: a parameter whose standard error exceeds this fraction of its scale is reported as not determined
UNDETERMINED_REL_SE = 0.5
#: singular values below this fraction of the largest (scaled Jacobian) are a rank deficiency
RCOND = 1e-9
SIGNALS = ("x", "pa", "pb")
#: the signals.parquet column of each signal
SIGNAL_COLUMNS = {"x": "y_x_m", "pa": "y_pa_pa", "pb": "y_pb_pa"}

Say = Callable[[str], None]


def say_stderr(msg: str) -> None:
    """How ``rig identify`` reports progress: ``rig identify: MSG`` on stderr, at once."""
    print(f"rig identify: {msg}", file=sys.stderr, flush=True)


def fittable_params() -> list[str]:
    """PlantParams fields ``--params`` may name."""
    return [n for n, f in PlantParams.model_fields.items() if n not in NOT_FITTABLE and f.annotation is float]


def field_bounds(name: str, exclusive_step: float = 1e-9) -> tuple[float, float]:
    """The field's own validation bounds; an exclusive bound is moved inwards by ``exclusive_step`` relative to it
    (or, for a bound of 0, to the field's default value)."""
    lo, hi = -math.inf, math.inf
    f = PlantParams.model_fields[name]
    ref = abs(float(f.default)) if isinstance(f.default, (int, float)) and f.default else 1.0
    for m in f.metadata:
        # annotated-types types a bound as merely comparable; PlantParams' bounds are numbers
        if isinstance(m, at.Ge):
            lo = float(cast(float, m.ge))
        elif isinstance(m, at.Gt):
            gt = float(cast(float, m.gt))
            lo = gt + exclusive_step * (abs(gt) or ref)
        elif isinstance(m, at.Le):
            hi = float(cast(float, m.le))
        elif isinstance(m, at.Lt):
            lt = float(cast(float, m.lt))
            hi = lt - exclusive_step * (abs(lt) or ref)
    return lo, hi


def parse_params(text: str | None) -> list[str]:
    """``--params a,b,c`` (or the default group); raises InputError naming a field that cannot be fitted."""
    if text is None or text.strip() == "default":
        return list(DEFAULT_PARAMS)
    names = comma_names(text, "--params", "PlantParams fields (rig identify --list-params)")
    ok = fittable_params()
    for n in names:
        if n not in ok:
            why = "is not plant physics (sensor, integration or initial condition)" if n in NOT_FITTABLE else ""
            raise InputError(
                f"--params {n}: {why or 'no such PlantParams field'}; fittable: {', '.join(ok)}"
                if not why
                else f"--params {n}: {why}"
            )
    if len(set(names)) != len(names):
        raise InputError("--params: a field is named twice")
    if not names:
        raise InputError("--params: name at least one field")
    return names
