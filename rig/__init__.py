"""Supervisor and runtime of the servo-pneumatic HIL rig: profiles, the 1 kHz loop, safety, metrics, records, CLI."""

__version__ = "0.1.0"
