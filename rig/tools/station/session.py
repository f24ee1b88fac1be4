"""A bench utility's own backend: the station's CAN options (the command line's over them), its plant for an
in-process emulator, paced to the wall clock on a real plant and at once on a simulated one."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.core.errors import InputError
from rig.drivers import backend_class
from rig.drivers.base import RunSetup
from rig.drivers.can.backend import CANBackend
from rig.plant.params import PlantParams
from rig.profile.overlays import plant_overlay_from_data
from rig.profile.specfile import read_spec
from rig.profile.stations import Station
from rig.run.station import StationPlan, resolve_station, station_options

PERIOD_S = 1e-3
#: where the in-process emulator's piston starts for a utility (m): mid-stroke
EMULATOR_X0_M = 0.0


@dataclass
class Bench:
    """What a utility needs of its bench: the backend's name and options, and what the station says of it."""

    name: str
    options: dict[str, Any]
    plan: StationPlan
    station: Station | None
    plant: PlantParams

    @property
    def what(self) -> str:
        """The bench in words, for messages: ``station can0 (socketcan/can0)``."""
        return f"station {self.plan.station_name} ({self.plan.where})"


def bench_for(station: Station | None, cli_options: dict[str, Any], command: str, zero: bool = True) -> Bench:
    """The CAN bench of a utility from the station file and the command line (which wins); ``zero``: apply the
    station's sensor offsets (``rig daq zero`` measures without them). Raises InputError for options that do not
    name a CAN bus, or are bad."""
    opts = {**station_options(station, zero=zero), **cli_options}
    name = str((station.backend.get("name") if station is not None else None) or "can")
    cls = backend_class(name)
    if not issubclass(cls, CANBackend) or cls.name == "replay":
        raise InputError(f"{command}: talks to a CAN DAQ; the station's backend is {name}")
    if not opts.get("interface") and not opts.get("config"):
        raise InputError(f"{command}: which bus? give --station FILE, or -i/--interface and -c/--channel")
    plant = PlantParams()
    if station is not None:
        data = read_spec(station.path)
        if "plant" in data:
            overlay = plant_overlay_from_data(data["plant"], station.path)
            plant = PlantParams(**{**plant.model_dump(), **overlay.params})
    cls.check_options(_setup(opts, plant, 10))
    plan = resolve_station(name, cls, opts, station, realtime=True)
    return Bench(name, opts, plan, station, plant)


def _setup(options: dict[str, Any], plant: PlantParams, n_ticks: int) -> RunSetup:
    return RunSetup(plant=plant, period_s=PERIOD_S, n_ticks=n_ticks, seed=1, x0_m=EMULATOR_X0_M,
                    dist_x_m=np.zeros(n_ticks), options=dict(options), realtime=False)  # fmt: skip


@contextlib.contextmanager
def opened(bench: Bench, n_ticks: int) -> Iterator[CANBackend]:
    """The bench's CAN backend, open (the DAQ's heartbeat awaited), for ``n_ticks`` ticks at most (an in-process
    emulator's plant lasts that long); closed — safe command sent if it was armed — however the block ends."""
    cls = backend_class(bench.name)
    cls.warm_up()  # an in-process emulator's kernels, before the first SYNC is timed
    backend = cls.create(_setup(bench.options, bench.plant, n_ticks))
    assert isinstance(backend, CANBackend)
    try:
        backend.open()
        yield backend
    finally:
        backend.close()
