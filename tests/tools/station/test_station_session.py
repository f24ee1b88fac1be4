"""A bench utility's own backend (rig/tools/station/session.py): the CAN options from the station file and the
command line (which wins), the sensor offsets with or without the zero, the station's plant for the in-process
emulator, the refusals of a bench that is not a CAN DAQ, and the backend open for a block and closed — safe
command sent — however it ends. The DAQ is the emulator on python-can's in-process virtual bus."""

from __future__ import annotations

import itertools
import os

import pytest

from rig.core.errors import InputError
from rig.profile.stations import station_of
from rig.tools.station.session import EMULATOR_X0_M, bench_for, opened

_ch = itertools.count()


def _channel() -> str:
    return f"session-{next(_ch)}-{os.getpid()}"


def _station(tmp_path, text: str, name: str = "st"):
    p = tmp_path / f"{name}.yaml"
    p.write_text(f"schema_version: 1\nname: {name}\n{text}")
    return station_of(p)


def test_without_a_station_or_a_bus_it_asks_which_bus(tmp_path):
    with pytest.raises(InputError, match=r"^rig daq ping: which bus\? give --station FILE, or -i/--interface and "):
        bench_for(None, {}, "rig daq ping")


@pytest.mark.parametrize("backend", ["sim", "replay"])
def test_a_station_whose_backend_is_not_a_can_daq_is_refused_naming_it(tmp_path, backend):
    st = _station(tmp_path, f"backend: {{name: {backend}}}\n")
    with pytest.raises(InputError, match=rf"^rig jog: talks to a CAN DAQ; the station's backend is {backend}$"):
        bench_for(st, {}, "rig jog")


def test_bad_can_options_are_refused_before_anything_opens():
    with pytest.raises(InputError, match="bus load"):
        bench_for(None, {"interface": "virtual", "channel": _channel(), "bitrate": 7}, "rig daq ping")


def test_the_command_lines_options_win_over_the_stations_and_the_zero_is_applied_unless_measuring(tmp_path):
    st = _station(
        tmp_path,
        "backend: {interface: virtual, channel: from-file, emulator: true}\n"
        "zero: {position_m: 0.001, pa_pa: 500.0, pb_pa: -250.0}\n",
    )
    ch = _channel()
    b = bench_for(st, {"channel": ch}, "rig daq ping")
    assert b.name == "can" and b.station is st
    assert b.options == {
        "interface": "virtual",
        "channel": ch,
        "emulator": True,
        "sensor_offsets": {"position_m": 0.001, "pa_pa": 500.0, "pb_pa": -250.0},
    }
    assert b.what == f"station st (virtual/{ch})" and not b.plan.real_plant
    # rig daq zero measures the raw readings: the old offsets must not be subtracted
    assert "sensor_offsets" not in bench_for(st, {"channel": ch}, "rig daq zero", zero=False).options


def test_the_stations_plant_is_the_emulators_and_a_declared_real_plant_is_one(tmp_path):
    st = _station(
        tmp_path,
        f"simulated_plant: false\nbackend: {{interface: virtual, channel: {_channel()}, "
        "emulator: true}\nplant: {params: {u_null_v: 5.3}}\n",
        name="bench",
    )
    b = bench_for(st, {}, "rig jog")
    assert b.plant.u_null_v == 5.3
    assert b.plan.real_plant and b.plan.station_name == "bench"  # paced to the wall clock by the utilities
    assert bench_for(None, {"interface": "virtual", "channel": "x", "emulator": True}, "rig jog").plant.u_null_v != 5.3


def test_opened_gives_an_open_backend_that_reads_the_emulator_and_closes_it(tmp_path):
    b = bench_for(None, {"interface": "virtual", "channel": _channel(), "emulator": True}, "rig daq ping")
    with opened(b, 20) as backend:
        assert backend.state == "open" and backend.daq_status  # the DAQ's heartbeat was awaited
        x_m, pa_pa, pb_pa = backend.read(0)
        assert x_m == pytest.approx(EMULATOR_X0_M, abs=1e-3) and pa_pa > 1e5 and pb_pa > 1e5
        backend.hold_disabled()
    assert backend.state == "closed"


def test_opened_closes_an_armed_backend_with_the_safe_command_however_the_block_ends():
    b = bench_for(None, {"interface": "virtual", "channel": _channel(), "emulator": True}, "rig jog")
    with pytest.raises(ZeroDivisionError), opened(b, 20) as backend:
        backend.arm()
        backend.read(0)
        backend.write(6.5)
        raise ZeroDivisionError
    assert backend.state == "closed" and backend.safe_command_sent and backend.last_command_v == 5.0
