"""The bench a run drives (rig/run/station.py): whether its plant is real and why, whether it must run in real
time (refused before anything opens, naming the fix), whether it outlives the run and so starts from the station's
declared start, the record's ``bench`` section, and the options and offsets a station file contributes. Backends
are the CAN backend judging its options, and classes that answer as the test says."""

from __future__ import annotations

import pytest

from rig.core.errors import InputError
from rig.drivers.base import Backend
from rig.drivers.can.backend import CANBackend
from rig.profile.stations import StartSpec, station_of
from rig.run.station import StationPlan, resolve_station, station_options, where_of


class Outside(Backend):
    """A simulated plant that outlives the run (as an external ``rig daq-emulator`` is)."""

    name = "outside"

    @classmethod
    def external_plant(cls, options):
        return True

    @classmethod
    def create(cls, setup):
        raise AssertionError("nothing opens while a bench is judged")


def _station(tmp_path, text: str = "", name: str = "st"):
    """A station file of ``text`` (its backend: the sim's, unless ``text`` names one)."""
    p = tmp_path / f"{name}.yaml"
    backend = "" if "backend:" in text else "backend: {name: sim}\n"
    p.write_text(f"schema_version: 1\nname: {name}\n{backend}{text}")
    return station_of(p)


def test_where_is_interface_and_channel_for_a_bus_else_the_backends_name():
    assert where_of("can", {"interface": "socketcan", "channel": "can0"}) == "socketcan/can0"
    assert where_of("can", {"channel": "can1"}) == "?/can1"
    assert where_of("sim", {}) == "sim"


def test_the_sim_is_a_simulated_plant_of_the_run_with_nothing_required():
    plan = resolve_station("sim", Backend, {}, None, realtime=False)
    assert plan == StationPlan("sim", False, False, False, "a simulated plant", None, None, {})
    assert not plan.serialised and plan.station_name == "(no station file)"
    assert plan.describe() == {
        "where": "sim",
        "plant": "simulated",
        "plant_why": "a simulated plant",
        "external_plant": False,
        "realtime_required": False,
        "station": None,
    }


def test_a_can_bus_other_than_the_virtual_one_is_a_real_plant_refused_without_realtime():
    opts = {"interface": "socketcan", "channel": "can0"}
    with pytest.raises(InputError) as e:
        resolve_station("can", CANBackend, opts, None, realtime=False)
    assert str(e.value).startswith(
        "socketcan/can0: a real plant runs only in real time: add --realtime (lockstep "
        "would drive it at whatever rate the DAQ answers; any CAN interface but "
    )
    plan = resolve_station("can", CANBackend, opts, None, realtime=True)
    assert plan.real_plant and plan.realtime_required and plan.external_plant and plan.serialised
    assert plan.start == StartSpec()  # a plant outside the run starts at rest: the default settle
    assert plan.describe()["plant"] == "real" and plan.options == opts


def test_the_in_process_emulator_on_the_virtual_bus_is_the_runs_own_simulated_plant():
    opts = {"interface": "virtual", "channel": "x", "emulator": True}
    plan = resolve_station("can", CANBackend, opts, None, realtime=False)
    assert not plan.real_plant and not plan.external_plant and plan.start is None
    # the same bus without the emulator: a DAQ outside the run (rig daq-emulator), simulated, started at rest
    plan = resolve_station("can", CANBackend, {"interface": "virtual", "channel": "x"}, None, realtime=False)
    assert not plan.real_plant and plan.external_plant and plan.start == StartSpec()


def test_a_station_may_declare_its_bus_plant_simulated_and_its_start(tmp_path):
    st = _station(tmp_path, "simulated_plant: true\nstart: {kind: home, home_m: 0.01}\n", name="vcan")
    plan = resolve_station("can", CANBackend, {"interface": "socketcan", "channel": "vcan0"}, st, realtime=False)
    assert not plan.real_plant and plan.why == "station vcan declares simulated_plant: true"
    assert plan.start.kind == "home" and plan.start.home_m == 0.01 and plan.station_name == "vcan"
    assert plan.describe()["station"] == st.describe()


def test_a_station_may_declare_a_virtual_plant_real_which_then_needs_realtime(tmp_path):
    st = _station(tmp_path, "simulated_plant: false\n", name="real")
    opts = {"interface": "virtual", "channel": "x", "emulator": True}
    with pytest.raises(
        InputError,
        match=r"^virtual/x: a real plant runs only in real time: add --realtime .*station "
        r"real declares simulated_plant: false\)$",
    ):
        resolve_station("can", CANBackend, opts, st, realtime=False)
    assert resolve_station("can", CANBackend, opts, st, realtime=True).real_plant


def test_a_station_that_requires_real_time_is_refused_in_lockstep_naming_itself(tmp_path):
    st = _station(tmp_path, "realtime: required\n", name="rt")
    with pytest.raises(InputError) as e:
        resolve_station("sim", Backend, {}, st, realtime=False)
    assert str(e.value) == "sim: station rt declares realtime: required: add --realtime"
    plan = resolve_station("sim", Backend, {}, st, realtime=True)
    assert plan.realtime_required and not plan.real_plant


def test_realtime_optional_over_a_real_plant_is_refused_whatever_the_flag(tmp_path):
    st = _station(tmp_path, "realtime: optional\n", name="opt")
    for realtime in (False, True):
        with pytest.raises(InputError, match=r"opt\.yaml: realtime: optional, but its plant is real \(any CAN "):
            resolve_station("can", CANBackend, {"interface": "pcan", "channel": "PCAN_USBBUS1"}, st, realtime)


def test_a_plant_outside_the_run_starts_as_its_station_declares_or_at_once_with_kind_none(tmp_path):
    none = _station(tmp_path, "start: {kind: none}\n", name="n")
    assert resolve_station("outside", Outside, {}, none, realtime=False).start is None
    settle = _station(tmp_path, "start: {hold_s: 1, timeout_s: 3}\n", name="s")
    plan = resolve_station("outside", Outside, {}, settle, realtime=False)
    assert plan.serialised and plan.start == StartSpec(hold_s=1, timeout_s=3)


def test_a_station_gives_its_backend_options_beneath_the_command_lines_and_its_zero(tmp_path):
    st = _station(
        tmp_path,
        "backend: {name: can, interface: virtual, channel: demo, emulator: true}\n"
        "zero: {position_m: 0.001, pa_pa: 200.0, pb_pa: -100.0, measured_utc: now}\n",
    )
    assert station_options(st) == {
        "interface": "virtual",
        "channel": "demo",
        "emulator": True,
        "sensor_offsets": {"position_m": 0.001, "pa_pa": 200.0, "pb_pa": -100.0},
    }
    assert "sensor_offsets" not in station_options(st, zero=False) and station_options(None) == {}
