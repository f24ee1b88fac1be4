"""The unit of each signal column, from its name (units are in every name: ``y_pa_pa`` is in Pa), for the files
that carry them: ``signals.parquet``'s field metadata, the exports' headers, ``rig show``."""

from __future__ import annotations

#: units of the columns whose names do not end in one (the adaptive estimates, counters, plant internals)
_UNIT_OF = {
    "tick": "1",
    "ctrl_theta1": "1/kg",
    "ctrl_theta2": "m/s^2",
    "ctrl_theta3": "bar/s",
    "ctrl_theta4": "bar/s",
    "ctrl_wp_norm": "1",
    "ctrl_wq_norm": "1",
    "ctrl_nonfinite_ticks": "1",
    "ctrl_p_clipped": "1",  # flags: 1 on a tick where the pressure demand was clipped, 0 otherwise
    "ctrl_adapt_frozen": "1",  # 1 on a tick where the adaptation was held (freeze)
    "true_xi": "1",
}
#: name endings and their units, longest first (``_bar_s`` before ``_s``)
_SUFFIX_UNITS = (
    ("_per_s", "1/s"),
    ("_bar_s", "bar/s"),
    ("_mps3", "m/s^3"),
    ("_mps2", "m/s^2"),
    ("_mps", "m/s"),
    ("_kpa", "kPa"),
    ("_pa", "Pa"),
    ("_bar", "bar"),
    ("_mm", "mm"),
    ("_um", "um"),
    ("_us", "us"),
    ("_ms", "ms"),
    ("_kg", "kg"),
    ("_pct", "%"),
    ("_hz", "Hz"),
    ("_rad", "rad"),
    ("_m", "m"),
    ("_s", "s"),
    ("_v", "V"),
    ("_k", "K"),
    ("_n", "N"),
)


def unit_of(column: str) -> str:
    """The unit of a signal column, from its name (``y_pa_pa`` -> ``Pa``); ``1`` for counts and dimensionless
    values, ``""`` where the name does not say."""
    if column in _UNIT_OF:
        return _UNIT_OF[column]
    for suffix, unit in _SUFFIX_UNITS:
        if column.endswith(suffix):
            return unit
    return ""
