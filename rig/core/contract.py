"""What both sides of the 1 kHz loop agree on: the measurement vector, the reference row and the valve command.

The backends (``rig.drivers``) deliver measurements and accept commands; the controllers (``rig.controllers``) turn
one into the other. Neither imports the other: both import this module.
"""

from __future__ import annotations

#: the measurement every backend delivers each tick, in this order: position (m), chamber pressures (Pa, absolute)
MEASUREMENT_NAMES = ("y_x_m", "y_pa_pa", "y_pb_pa")
#: the reference row a controller gets each tick: position, velocity, acceleration and jerk
REF_COLUMNS = ("ref_x_m", "ref_v_mps", "ref_a_mps2", "ref_j_mps3")
#: the valve command range (MPYE proportional valve, 0–10 V)
U_MIN_V = 0.0
U_MAX_V = 10.0
#: the command that holds the cylinder safely: valve centred
SAFE_COMMAND_V = 5.0

#: the loops a run can take: ``compiled`` (rig.run.compiled, lockstep runs whose backend and controller have
#: kernels), ``python`` (rig.run.loop's, the reference: every run), ``auto`` the compiled one wherever it serves
LOOP_ENGINES = ("auto", "compiled", "python")
