"""Test profiles and station files: the one boundary where YAML and --set become validated objects, and the
references as arrays.
"""

from rig import _legacy

# rig 0.1's names of the module this package replaced, for one release (deprecated)
__getattr__ = _legacy.attributes(
    __name__,
    (
        "rig.profile.load",
        "rig.profile.models",
        "rig.profile.overrides",
        "rig.profile.overlays",
        "rig.profile.messages",
    ),
)
