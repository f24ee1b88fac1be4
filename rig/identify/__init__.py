"""rig identify: fit the simulated plant's parameters to recorded runs (output error, multiple shooting;
docs/identification.md).
"""
