"""Station files: a bench's set-up kept apart from the test profiles, so one profile runs on every bench
(``rig run PROFILE --station profiles/stations/can0.yaml``).

A station file holds ``schema_version: 1`` (optional), ``name``, ``description``, a ``backend:`` mapping with the
keys a profile's ``backend:`` section takes (interface, channel, bitrate, emulator, ...) and/or a ``plant:`` overlay
(``plant: {params: {...}}``, as ``rig identify`` writes for this bench's cylinder), and what the bench is:

* ``simulated_plant``: whether the plant behind the bus is simulated. Default: only on python-can's in-process
  ``virtual`` bus (every node on it lives in the rig's process); any other interface drives a real cylinder unless
  the station says ``simulated_plant: true`` (an external ``rig daq-emulator`` on ``vcan0``). Declaring a plant real
  (``false``) is always allowed: the bench procedures then run on the emulator exactly as on the cylinder.
* ``realtime``: ``required`` (a run without ``--realtime`` is refused) or ``optional``; a real plant always requires
  it.
* ``start``: the declared start of every run whose plant outlives the run (:class:`StartSpec`).
* ``scheduling``: the loop thread's CPU, real-time priority and policy (:class:`SchedulingSpec`).
* ``zero``: the sensor offsets ``rig daq zero`` measured (:class:`ZeroSpec`), subtracted from every reading.
* ``dut``: the serial of the unit under test mounted on the bench, recorded in every run's ``uut`` section
  (``--dut`` wins); the station's ``name`` (default: the file's stem) is the bench's id there.

``rig validate`` checks one like a profile: the backend options by the backend they name (``can`` unless said
otherwise) without opening anything, the plant overlay field by field.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Optional

import numpy as np
from pydantic import BeforeValidator, Field, model_validator

from rig.core.errors import BackendUnavailableError, InputError
from rig.core.uut import uut_text_problem
from rig.core.yamlio import short_repr
from rig.drivers import ALIASES, BUILTIN, backend_class
from rig.drivers.base import RunSetup
from rig.plant.params import PlantParams
from rig.profile.models import StrictModel
from rig.profile.overlays import plant_overlay_from_data
from rig.profile.specfile import read_spec, validate_spec

DEFAULT_BACKEND = "can"


class StartSpec(StrictModel):
    """The declared start of a run on a bench whose cylinder outlives the run (a real one, or an external emulator):
    before the loop the valve is centred and the rig waits until the position and both pressures have settled —
    the means of ten slices of the last ``hold_s`` within ``position_tol_m`` and ``pressure_tol_pa`` of each other
    — giving up after ``timeout_s`` (the run then ends ERROR, an error of the bench). ``kind: home`` first moves the
    piston to ``home_m`` (default: where the run's reference starts) under the baseline controller and every
    interlock, on a jerk-limited trajectory at ``speed_mps``, then settles; ``none`` starts at once."""

    kind: Literal["settle", "home", "none"] = "settle"
    hold_s: float = Field(0.5, gt=0.0, le=60.0, description="how long the plant must stay settled (s)")
    timeout_s: float = Field(10.0, gt=0.0, le=600.0, description="give up settling after this long (s)")
    position_tol_m: float = Field(2e-4, gt=0.0, le=0.05, description="spread of the position's slice means (m)")
    pressure_tol_pa: float = Field(2000.0, gt=0.0, le=1e5, description="spread of each pressure's slice means (Pa)")
    home_m: Optional[float] = Field(
        None, ge=-1.0, le=1.0, description="kind home: where to (m); default: where the reference starts"
    )
    speed_mps: float = Field(0.02, gt=0.0, le=0.2, description="kind home: the move's top speed (m/s)")

    @model_validator(mode="after")
    def _hold_within_timeout(self) -> StartSpec:
        if self.hold_s > self.timeout_s:
            raise ValueError(f"hold_s ({self.hold_s:g}) must be <= timeout_s ({self.timeout_s:g})")
        return self


class ZeroSpec(StrictModel):
    """Sensor offsets measured at rest with the valve centred (``rig daq zero``): subtracted from every reading of
    the position (m) and of each chamber pressure (Pa) by later runs, which record them."""

    position_m: float = Field(0.0, ge=-0.05, le=0.05)
    pa_pa: float = Field(0.0, ge=-1e5, le=1e5)
    pb_pa: float = Field(0.0, ge=-1e5, le=1e5)
    measured_utc: str = ""
    note: str = ""


class SchedulingSpec(StrictModel):
    """How the loop thread of a real-time run on this bench is scheduled: its CPU (default: chosen away from IRQs
    and other real-time tasks, an isolated one first), its real-time priority (default: an outside chrt's, else 50;
    99 is left to the kernel's migration and watchdog threads) and policy (fifo or rr)."""

    cpu: Optional[int] = Field(None, ge=0, le=4095, description="the loop's CPU")
    priority: Optional[int] = Field(None, ge=1, le=98, description="the loop's real-time priority")
    policy: Optional[Literal["fifo", "rr"]] = None


def _uut_text(value: Any) -> str:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        # YAML reads dut: 1234 as a number: a serial is text, and a number's leading zeros would be lost
        raise ValueError(f'expected a string, got the number {value!r}; quote a serial of digits: dut: "{value}"')
    problem = uut_text_problem(value)
    if problem is not None:
        raise ValueError(problem)
    return value


#: a DUT serial as a station file gives it (:func:`rig.core.uut.uut_text_problem`)
UutText = Annotated[str, BeforeValidator(_uut_text)]


class StationSpec(StrictModel):
    """A station file's top level; the backend options are checked by the backend they name, the plant overlay
    field by field (:func:`check_station`)."""

    schema_version: Literal[1] = 1
    name: str = ""
    description: str = ""
    backend: Optional[dict[str, Any]] = None
    plant: Any = None
    simulated_plant: Optional[bool] = None
    realtime: Optional[Literal["required", "optional"]] = None
    start: StartSpec = Field(default_factory=StartSpec)
    zero: Optional[ZeroSpec] = None
    scheduling: Optional[SchedulingSpec] = None
    dut: Optional[UutText] = None


@dataclass(frozen=True)
class Station:
    """A station file, validated: where it is, its name and what it declares about its bench."""

    path: str
    name: str
    backend: dict[str, Any]  # the backend: section as written (with name when it names one)
    simulated_plant: bool | None
    realtime: str | None
    start: StartSpec
    zero: ZeroSpec | None
    scheduling: SchedulingSpec | None = None
    #: the serial of the unit under test on this bench (``dut:``), None when the file names none
    dut: str | None = None

    def describe(self) -> dict[str, Any]:
        """The station as a run's record names it."""
        return {
            "file": self.path,
            "name": self.name,
            "simulated_plant": self.simulated_plant,
            "realtime": self.realtime,
            "start": self.start.model_dump(),
            "zero": None if self.zero is None else self.zero.model_dump(),
            **({} if self.scheduling is None else {"scheduling": self.scheduling.model_dump()}),
        }


#: the top-level keys of a station file
STATION_KEYS = frozenset(StationSpec.model_fields)


def is_station(data: object) -> bool:
    """A station file's content: a ``backend:`` mapping or a ``plant:`` overlay, and nothing else a profile holds."""
    return isinstance(data, dict) and ("backend" in data or "plant" in data) and set(data) <= STATION_KEYS


def read_station(path: Path) -> dict[str, Any]:
    """A station file's data, its top level validated (:class:`StationSpec`, ``schema_version`` optional); raises
    :class:`~rig.core.errors.ProfileError` (an InputError) with one line naming the file."""
    data = read_spec(path)
    if not (isinstance(data.get("backend"), dict) or "plant" in data):
        raise InputError(f"{path}: expected a station file with a backend: mapping (and/or a plant: overlay)")
    spec = validate_spec(StationSpec, data, str(path), version_required=False)
    name = (spec.backend or {}).get("name", DEFAULT_BACKEND)
    if not isinstance(name, str):
        raise InputError(f"{path}: backend.name: expected a backend name, got {short_repr(name)}")
    try:
        if name not in BUILTIN and name not in ALIASES:  # a known name needs no import (rig list stays light)
            backend_class(name)  # an unknown name was reported later, without the file it came from
    except InputError as e:
        raise InputError(f"{path}: backend.name: {e}") from None
    except BackendUnavailableError:
        pass  # a known backend this machine cannot load: the command that opens it says so
    return data


#: backend options that name a file: a relative name is the station file's neighbour when one is there
FILE_OPTIONS = ("eds", "dbc")


def _backend_section(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The backend section with its file options resolved against the station file's folder (a station and its EDS
    or DBC travel together), else left as written (the working directory, or a file the rig ships)."""
    backend = dict(data.get("backend") or {})
    for key in FILE_OPTIONS:
        value = backend.get(key)
        if isinstance(value, str) and value and "\0" not in value and not Path(value).expanduser().is_absolute():
            beside = Path(path).parent / value
            if beside.is_file():
                backend[key] = str(beside)
    return backend


def station_of(path: Path) -> Station:
    """The station file at ``path``, validated (:func:`read_station`); raises InputError naming the file."""
    data = read_station(path)
    spec = validate_spec(StationSpec, data, str(path), version_required=False)
    return Station(
        path=str(path),
        name=spec.name or Path(path).stem,
        backend=_backend_section(data, path),
        simulated_plant=spec.simulated_plant,
        realtime=spec.realtime,
        start=spec.start,
        zero=spec.zero,
        scheduling=spec.scheduling,
        dut=spec.dut,
    )


def load_station(path: Path) -> dict[str, Any]:
    """A station file's ``backend:`` options (with ``name`` if it names a backend; empty when it has none)."""
    return _backend_section(read_station(path), path)


def check_station(path: Path) -> tuple[str, dict[str, Any]]:
    """Validate a station file: its backend options with the backend it names, its plant overlay field by field;
    returns (backend, options). Raises InputError naming the file."""
    data = read_station(path)
    if "plant" in data:
        plant_overlay_from_data(data["plant"], str(path))
    options = _backend_section(data, path)
    name = str(options.pop("name", DEFAULT_BACKEND))
    if not data.get("backend"):
        return name, options
    cls = backend_class(name)
    setup = RunSetup(plant=PlantParams(), period_s=1e-3, n_ticks=1, seed=0, x0_m=0.0, dist_x_m=np.zeros(1),
                     options=options)  # fmt: skip
    try:
        cls.check_options(setup)
    except InputError as e:
        raise InputError(f"{path}: backend: {e}") from None
    return name, options
