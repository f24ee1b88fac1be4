"""rig identify: fit the simulated plant's parameters to recorded runs (output error, multiple shooting;
docs/identification.md).
"""

from rig import _legacy

# rig 0.1's names of the module this package replaced, for one release (deprecated)
__getattr__ = _legacy.attributes(
    __name__,
    (
        "rig.identify.fit",
        "rig.identify.params",
        "rig.identify.recordings",
        "rig.identify.base",
        "rig.identify.problem",
        "rig.identify.stats",
        "rig.identify.validate",
    ),
)
