"""Bench utilities: ``rig daq ping`` (is the DAQ there, nothing moves), ``rig daq zero`` (sensor offsets at rest) and
``rig jog`` (a guarded move, or a bounded valve pulse)."""
