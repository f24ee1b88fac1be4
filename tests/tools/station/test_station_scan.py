"""``rig daq scan`` (rig/tools/station/scan.py) and ``rig daq ping`` on CANopen and DBC-mapped stations: the
emulated node found with its NMT state and identity, nothing started by the scan, the ping's node lines; one line
for a station that is not CANopen's."""

from __future__ import annotations

import itertools
import json

import yaml
from helpers import REPO, one_line, rig

from rig.tools.station.scan import format_scan

_ch = itertools.count()


def _station(tmp_path, name="canopen_demo.yaml", **backend):
    data = yaml.safe_load((REPO / "profiles/stations" / name).read_text())
    data["backend"].update(channel=f"scan-{next(_ch)}", **backend)
    p = tmp_path / f"st{next(_ch)}.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    return str(p)


def test_scan_finds_the_emulated_node_with_its_state_and_identity_and_starts_nothing(tmp_path):
    r = rig("daq", "scan", "--station", _station(tmp_path), "--listen-s", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    (node,) = json.loads(r.stdout)["nodes"]
    assert node["node_id"] == 5 and node["profile"] == "CiA 401" and node["product_code"] == "0x52494734"
    assert node["nmt_state"] == "PRE-OPERATIONAL"  # heard, probed, never started
    assert node["name"] == "rig CiA 401 DAQ emulator" and node["heartbeats"] >= 1
    text = format_scan(json.loads(r.stdout))
    assert "node   5  PRE-OPERATIONAL  CiA 401 (0x000C0191)" in text and "serial 0x00000401" in text


def test_scan_on_an_empty_bus_finds_none_and_exits_3(tmp_path):
    r = rig("daq", "scan", "--station", _station(tmp_path, emulator=False), "--listen-s", "0.2")
    assert r.returncode == 3 and ": 0" in r.stdout.splitlines()[0]


def test_scan_is_for_canopen_stations_only(tmp_path):
    assert "finds CANopen nodes; the station's backend is dbc" in one_line(
        rig("daq", "scan", "--station", _station(tmp_path, "dbc_demo.yaml")), 2
    )
    assert "--listen-s: expected seconds in (0, 60]" in one_line(
        rig("daq", "scan", "--station", _station(tmp_path), "--listen-s", "0"), 2
    )


def test_ping_shows_a_canopen_node_its_state_mapping_and_holds_the_valve_safe(tmp_path):
    r = rig("daq", "ping", "--station", _station(tmp_path), "--count", "5", "--json")
    assert r.returncode == 0, r.stderr
    p = json.loads(r.stdout)
    assert p["node"]["nmt_state"] == "OPERATIONAL" and p["node"]["identity"]["serial"] == "0x00000401"
    assert p["node"]["mapping"]["tpdo"]["1"]["cob_id"] == 0x185 and p["counts"]["stale_ticks"] == 0
    assert abs(p["sensor"]["position_mm"]) < 0.5  # the emulator's piston starts mid-stroke
    assert p["valve"] == "held at the safe command: every RPDO 0x205 centred (5.0 V)"
    text = rig("daq", "ping", "--station", _station(tmp_path), "--count", "5").stdout
    assert "CANopen node 5 (rig CiA 401 DAQ emulator, device type 0x000C0191), NMT state OPERATIONAL" in text
    assert "TPDO1 0x185 (type 1): 0x6401:1, 0x6401:2, 0x6401:3, 0x6401:4" in text


def test_ping_shows_a_dbc_device_and_its_status(tmp_path):
    r = rig("daq", "ping", "--station", _station(tmp_path, "dbc_demo.yaml"), "--count", "5")
    assert r.returncode == 0, r.stderr
    assert "DBC-mapped device (demo_io.dbc, trigger sync)" in r.stdout and "status IO_STATUS: {'state': 1}" in r.stdout
