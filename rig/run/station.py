"""The bench a run drives: whether its plant is real, whether it must run in real time, whether it outlives the run
(and so starts from the station's declared start), and the sensor offsets it applies.

One place decides, before anything opens: :func:`resolve_station` — for ``rig run`` (through the plan), for a
suite, a campaign or a tune before their first run, and for the bench utilities. A plant is real when the backend
says so for its options (:meth:`rig.drivers.base.Backend.real_plant`: the CAN backend on any interface but python-can's
in-process ``virtual`` bus) unless the station file declares ``simulated_plant: true``; a real plant runs only with
``--realtime`` (refused here, naming the fix), and so does any run on a station that declares ``realtime:
required``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rig.core.errors import InputError
from rig.drivers.base import Backend
from rig.profile.stations import StartSpec, Station


@dataclass(frozen=True)
class StationPlan:
    """What a run (or a bench utility) may do on its bench: resolved once by :func:`resolve_station`."""

    where: str  # interface/channel, or the backend's name
    real_plant: bool
    external_plant: bool  # the plant outlives the run: its declared start applies, and runs are serialised
    realtime_required: bool
    why: str  # why the plant counts as real or simulated, in words
    start: StartSpec | None  # the declared start of each run (None: the run starts at once)
    station: Station | None = None
    options: dict[str, Any] = field(default_factory=dict)  # the backend options, as resolved

    @property
    def serialised(self) -> bool:
        """One plant outside the run: one run at a time may drive it (a batch runs them in its own process)."""
        return self.external_plant

    @property
    def station_name(self) -> str:
        return self.station.name if self.station is not None else "(no station file)"

    def describe(self) -> dict[str, Any]:
        """The record's ``bench`` section, before the run adds its start phase."""
        return {
            "where": self.where,
            "plant": "real" if self.real_plant else "simulated",
            "plant_why": self.why,
            "external_plant": self.external_plant,
            "realtime_required": self.realtime_required,
            "station": None if self.station is None else self.station.describe(),
        }


def where_of(backend_name: str, options: dict[str, Any]) -> str:
    """``interface/channel`` for a bus backend, else the backend's name."""
    if options.get("interface") or options.get("channel"):
        return f"{options.get('interface', '?')}/{options.get('channel', '?')}"
    return backend_name


def resolve_station(
    backend_name: str,
    backend_cls: type[Backend],
    options: dict[str, Any],
    station: Station | None,
    realtime: bool,
) -> StationPlan:
    """Judge the bench of a run with these (validated) backend options.

    Raises InputError — before anything opens — when the plant is real (or the station requires real time) and
    ``realtime`` is False, naming ``--realtime``; and for a station that declares ``realtime: optional`` over a real
    plant.
    """
    where = where_of(backend_name, options)
    declared = station.simulated_plant if station is not None else None
    if declared is None:
        real = bool(backend_cls.real_plant(options))
        why = (
            "any CAN interface but python-can's in-process virtual bus may carry a real DAQ, unless a station file "
            "declares simulated_plant: true"
            if real
            else "a simulated plant"
        )
    else:
        real = not declared
        why = f"station {station.name} declares simulated_plant: {str(declared).lower()}"  # type: ignore[union-attr]
    if station is not None and station.realtime == "optional" and real:
        raise InputError(
            f"{station.path}: realtime: optional, but its plant is real ({why}): a real cylinder runs only in real "
            "time; remove the line, or declare simulated_plant: true if an emulator is behind the bus"
        )
    required = real or (station is not None and station.realtime == "required")
    if required and not realtime:
        if real:
            raise InputError(
                f"{where}: a real plant runs only in real time: add --realtime (lockstep would drive it at whatever "
                f"rate the DAQ answers; {why})"
            )
        raise InputError(
            f"{where}: station {station.name} declares realtime: required: add --realtime"  # type: ignore[union-attr]
        )
    external = bool(backend_cls.external_plant(options))
    start = None
    if external:
        spec = station.start if station is not None else StartSpec()
        start = None if spec.kind == "none" else spec
    return StationPlan(where, real, external, required, why, start, station, dict(options))


def station_options(station: Station | None, zero: bool = True) -> dict[str, Any]:
    """The backend options a station file contributes (its ``backend:`` section without ``name``, and its
    sensor offsets as ``sensor_offsets``), beneath the command line's."""
    if station is None:
        return {}
    opts = {k: v for k, v in station.backend.items() if k != "name"}
    if zero and station.zero is not None:
        opts["sensor_offsets"] = {
            "position_m": station.zero.position_m,
            "pa_pa": station.zero.pa_pa,
            "pb_pa": station.zero.pb_pa,
        }
    return opts
