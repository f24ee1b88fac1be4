"""Test profiles and station files: the one boundary where YAML and --set become validated objects, and the
references as arrays.

What a script uses: ``load_profile`` (a file, with ``--set``-style overrides: a validated :class:`Profile`),
``shipped`` (a shipped profile's path by name), ``station_of`` (a station file).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rig.core.exports import lazy_exports

if TYPE_CHECKING:  # the names as static tools and editors see them; at run time each is imported when first used
    from rig.profile.catalog import shipped, shipped_files
    from rig.profile.load import Profile, load_profile, load_profile_text, profile_from_data
    from rig.profile.models import ProfileSpec
    from rig.profile.stations import Station, station_of

__all__ = [
    "Profile",
    "ProfileSpec",
    "Station",
    "load_profile",
    "load_profile_text",
    "profile_from_data",
    "shipped",
    "shipped_files",
    "station_of",
]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rig.profile.load": ("Profile", "load_profile", "load_profile_text", "profile_from_data"),
        "rig.profile.models": ("ProfileSpec",),
        "rig.profile.catalog": ("shipped", "shipped_files"),
        "rig.profile.stations": ("Station", "station_of"),
    },
)
