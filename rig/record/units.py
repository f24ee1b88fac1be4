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


#: what each signal column is, in words (docs/plant.md, docs/controllers.md#diagnostics); a column not named here
#: (a plug-in controller's diagnostic) has none
_WORDS = {
    "tick": "control tick k (t = k × period)",
    "t_s": "time since the run's first tick",
    "ref_x_m": "reference position x1r",
    "ref_v_mps": "reference velocity",
    "ref_a_mps2": "reference acceleration",
    "ref_j_mps3": "reference jerk",
    "y_x_m": "measured position (potentiometer, with the injected disturbance, quantised)",
    "y_pa_pa": "measured pressure of chamber A (absolute, with the sensor's offset and noise, quantised)",
    "y_pb_pa": "measured pressure of chamber B (absolute, with the sensor's offset and noise, quantised)",
    "dist_x_m": "sensor disturbance added to the measured position",
    "s1_mm": "tracking error s1 = measured position − reference (the metrics' signal)",
    "u_v": "valve command applied (V; 5 V centred), after the rig's clamp to [0, 10] V",
    "u_ctrl_v": "valve command the controller returned, before the rig's clamp",
    "true_x_m": "true piston position (simulated plant)",
    "true_v_mps": "true piston velocity",
    "true_pa_pa": "true pressure of chamber A (absolute)",
    "true_pb_pa": "true pressure of chamber B (absolute)",
    "true_ta_k": "true air temperature of chamber A",
    "true_tb_k": "true air temperature of chamber B",
    "true_z_m": "LuGre friction's bristle deflection z",
    "true_xi": "spool position, normalised to [−1, 1] (1: fully open towards chamber A)",
    "true_xid_per_s": "spool velocity, normalised",
    "true_s1_mm": "tracking error from the true position",
    # the backstepping controllers (DRC, ARC, ARNNC, arnnc_plus)
    "ctrl_s1_m": "position error s1 of the backstepping design",
    "ctrl_s2_mps": "velocity error s2 against the virtual velocity",
    "ctrl_s3_bar": "load-pressure error s3 against the virtual pressure",
    "ctrl_p_bar": "virtual load pressure p, after its clip",
    "ctrl_q_bar_s": "load-pressure rate q the valve is asked for, after its clip",
    "ctrl_theta1": "estimate θ1 (1/M) after this tick's update",
    "ctrl_theta2": "estimate θ2 (lumped force / M) after this tick's update",
    "ctrl_theta3": "estimate θ3 (chamber A's pressure-rate offset) after this tick's update",
    "ctrl_theta4": "estimate θ4 (chamber B's pressure-rate offset) after this tick's update",
    "ctrl_wp_norm": "norm of the p-network's weights after the update",
    "ctrl_wq_norm": "norm of the q-network's weights after the update",
    "ctrl_nnp_mps2": "p-network's output Wp·g before the update",
    "ctrl_nnq_bar_s": "q-network's output Wq·g before the update",
    "ctrl_td_v_mps": "velocity estimate of the tracking differentiator",
    "ctrl_td_x_m": "position of the tracking differentiator",
    "ctrl_pdot_c0_bar_s": "calculable part of the virtual pressure's rate",
    "ctrl_u_unclipped_v": "command the valve inversion asks for, before the valve's range limits it",
    "ctrl_nonfinite_ticks": "ticks whose command was non-finite so far",
    "ctrl_acc_mps2": "acceleration the pressure layer uses",
    "ctrl_p_clipped": "1 while the guard holds the virtual pressure",
    "ctrl_adapt_frozen": "1 while arnnc_plus holds its estimates (freeze)",
    "ctrl_ps_est_pa": "arnnc_plus's supply-pressure estimate",
    "ctrl_friction_af_n": "arnnc_plus's Coulomb friction amplitude estimate",
    # the baseline (PID with feed-forward)
    "ctrl_err_m": "position error (measured − reference)",
    "ctrl_p_term_v": "proportional term",
    "ctrl_i_term_v": "integral term (anti-windup)",
    "ctrl_d_term_v": "derivative term, on the differentiator's velocity",
    "ctrl_ff_term_v": "velocity and acceleration feed-forward",
    "ctrl_force_n": "net pneumatic force from the measured pressures",
    "ctrl_f_term_v": "force feedback term",
}


def words_of(column: str) -> str:
    """What a signal column is, in words (``""`` where the rig does not know: a plug-in's diagnostic)."""
    return _WORDS.get(column, "")


def field_metadata(column: str) -> dict[bytes, bytes] | None:
    """A signal column's Arrow field metadata: its ``unit`` and its ``description``, where known."""
    meta = {}
    if unit_of(column):
        meta[b"unit"] = unit_of(column).encode()
    if words_of(column):
        meta[b"description"] = words_of(column).encode()
    return meta or None
