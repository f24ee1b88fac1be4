"""``rig daq ping`` (rig/tools/station/ping.py): what it reports of a DAQ that answers — the heartbeat, the sample
with its status bits and the station's offsets applied, the counters, the round trips — with the valve never
enabled; what it says of the bus for a SocketCAN interface (the operating system's words, given here) and for the
others; and the lines it prints for given figures. The DAQ is the emulator on python-can's virtual bus."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
from types import SimpleNamespace

import pytest

from rig.profile.stations import station_of
from rig.tools.station import ping as ping_mod
from rig.tools.station.ping import HB_STATES, bus_state, format_ping, ping
from rig.tools.station.session import bench_for

_ch = itertools.count()


def test_ping_reports_the_daq_its_sample_with_the_zero_applied_and_never_enables_the_valve(tmp_path):
    ch = f"ping-{next(_ch)}-{os.getpid()}"
    st = tmp_path / "st.yaml"
    st.write_text(
        f"schema_version: 1\nname: st\nbackend: {{interface: virtual, channel: {ch}, emulator: true}}\n"
        "zero: {position_m: 0.002, pa_pa: 1000.0, pb_pa: 0.0}\n"
    )
    r = ping(bench_for(station_of(st), {}, "rig daq ping"), count=6)
    assert (r["where"], r["station"], r["syncs"]) == (f"virtual/{ch}", "st", 6)
    assert r["heartbeat_state"] in HB_STATES.values() and r["heartbeat_state"] != "watchdog_tripped"
    assert r["sensor_offsets_applied"] == {"position_m": 0.002, "pa_pa": 1000.0, "pb_pa": 0.0}
    # the emulator's piston is mid-stroke (x = 0): the zero's 2 mm are subtracted from what it reads
    assert r["sensor"]["position_mm"] == pytest.approx(-2.0, abs=0.5)
    assert r["sensor"]["status_valve_enabled"] == 0 and r["sensor"]["status_watchdog"] == 0
    assert r["counts"]["stale_ticks"] == 0 and r["counts"]["frames_rx"] >= 6
    rt = r["round_trip_us"]
    assert 0 < rt["min"] <= rt["median"] <= rt["max"]
    assert r["bus"] == {"interface": "virtual", "channel": ch, "state": "not reported by this interface"}
    assert r["valve"] == "never enabled: every VALVE_CMD centred (5.0 V) with enable 0"
    json.dumps(r)  # --json prints it as it is


def test_the_bus_of_an_interface_other_than_socketcan_is_python_cans_to_report():
    assert bus_state({"interface": "pcan", "channel": "PCAN_USBBUS1"}) == {
        "interface": "pcan",
        "channel": "PCAN_USBBUS1",
        "state": "not reported by this interface",
    }


def test_a_socketcan_interface_is_reported_as_the_kernel_and_ip_say(monkeypatch, tmp_path):
    net = tmp_path / "net"
    (net / "can0").mkdir(parents=True)
    (net / "can0" / "operstate").write_text("up\n")
    (net / "can0" / "flags").write_text("0x40081\n")
    link = [
        {
            "ifname": "can0",
            "linkinfo": {
                "info_kind": "can",
                "info_data": {"state": "ERROR-PASSIVE", "berr_counter": {"tx": 128, "rx": 0}},
            },
        }
    ]
    ran = []

    def run(cmd, **kw):
        ran.append(cmd)
        return subprocess.CompletedProcess(cmd, 0, json.dumps(link), "")

    monkeypatch.setattr(ping_mod, "Path", lambda p: net)
    monkeypatch.setattr(ping_mod, "subprocess", SimpleNamespace(run=run, SubprocessError=subprocess.SubprocessError))
    assert bus_state({"interface": "socketcan", "channel": "can0"}) == {
        "interface": "socketcan",
        "channel": "can0",
        "operstate": "up",
        "up": True,
        "kind": "can",
        "can_state": "ERROR-PASSIVE",
        "berr_counter": {"tx": 128, "rx": 0},
    }
    assert ran == [["ip", "-details", "-statistics", "-json", "link", "show", "can0"]]


def test_a_socketcan_interface_the_system_does_not_know_is_said_so_without_ip(monkeypatch, tmp_path):
    def no_ip(cmd, **kw):
        raise FileNotFoundError(2, "No such file or directory: 'ip'")

    monkeypatch.setattr(ping_mod, "Path", lambda p: tmp_path)
    monkeypatch.setattr(ping_mod, "subprocess", SimpleNamespace(run=no_ip, SubprocessError=subprocess.SubprocessError))
    assert bus_state({"interface": "socketcan", "channel": "vcan9"}) == {
        "interface": "socketcan",
        "channel": "vcan9",
        "operstate": "unknown (no /sys entry)",
    }


def _figures(bus: dict) -> dict:
    return {
        "where": "socketcan/can0",
        "station": "bench",
        "heartbeat": {"state": 1, "counter": 7, "watchdog_trips": 0, "rx_errors": 2},
        "heartbeat_state": "running",
        "sensor": {
            "position_mm": -1.23456,
            "pa_kpa": 451.049,
            "pb_kpa": 485.5,
            "counter": 4,
            "status_watchdog": 0,
            "status_sensor_fault": 1,
            "status_valve_enabled": 0,
        },
        "syncs": 20,
        "round_trip_us": {"min": 150.4, "median": 242.6, "max": 980.0},
        "counts": {
            "frames_tx": 40,
            "frames_rx": 21,
            "stale_ticks": 0,
            "late_frames": 1,
            "counter_jumps": 0,
            "checksum_failures": 0,
            "error_frames": 3,
            "foreign_frames": 5,
        },
        "bus": bus,
        "valve": "never enabled: every VALVE_CMD centred (5.0 V) with enable 0",
    }


def test_format_ping_prints_the_daq_the_sample_the_round_trips_the_counters_and_the_bus():
    bus = {
        "interface": "socketcan",
        "channel": "can0",
        "operstate": "up",
        "kind": "can",
        "can_state": "ERROR-ACTIVE",
        "berr_counter": {"tx": 0, "rx": 1},
    }
    assert format_ping(_figures(bus)).splitlines() == [
        "DAQ on socketcan/can0 (bench): heartbeat running (counter 7, watchdog trips 0, rx errors 2)",
        "  SENSOR   x -1.235 mm, pa 451.05 kPa, pb 485.50 kPa, counter 4; status watchdog 0, sensor fault 1, valve "
        "enabled 0",
        "  SYNC → SENSOR round trip over 20 SYNCs: min 150 µs, median 243 µs, max 980 µs",
        "  counters frames sent 40, received 21; stale 0, late 1, counter jumps 0, checksum failures 0, error frames "
        "3, foreign frames 5",
        "  bus      socketcan/can0: ERROR-ACTIVE (can), error counters {'tx': 0, 'rx': 1}",
        "  valve    never enabled: every VALVE_CMD centred (5.0 V) with enable 0",
    ]


@pytest.mark.parametrize(
    ("bus", "line"),
    [
        ({"interface": "socketcan", "channel": "can0", "operstate": "down", "kind": None}, "socketcan/can0: down"),
        (
            {"interface": "virtual", "channel": "demo", "state": "not reported by this interface"},
            "virtual/demo: not reported by this interface",
        ),
    ],
)
def test_the_bus_line_says_the_best_word_there_is_for_its_state(bus, line):
    assert f"  bus      {line}" in format_ping(_figures(bus)).splitlines()
