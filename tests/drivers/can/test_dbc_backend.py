"""The ``dbc`` backend on python-can's virtual bus: a device with its own DBC (the demo I/O box) gives the rig's
results through its calibration, sync-triggered and free-running; the rig's own protocol as a mapping gives the
``can`` backend's signals byte for byte; faults end the run ERROR naming them."""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

import pytest
import yaml
from helpers import REPO, rig

from rig.drivers.can import device_emulator
from rig.drivers.can.dbc_backend import DbcBackend
from rig.drivers.can.mapping import checksum_of

PROFILE = str(REPO / "profiles/paper/sine_025hz.yaml")
SHORT = ["--set", "duration_s=2", "--set", "metrics.window_s=1"]
_ch = itertools.count()


def _station(tmp_path: Path, name: str = "dbc_demo.yaml", **backend) -> Path:
    data = yaml.safe_load((REPO / "profiles/stations" / name).read_text())
    data["backend"].update(channel=f"dbc-{next(_ch)}", **backend)
    data["backend"] = {k: v for k, v in data["backend"].items() if v is not None}
    p = tmp_path / f"station{next(_ch)}.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    return p


def _run(tmp_path, station, *args, name="r"):
    out = tmp_path / name
    return rig("run", PROFILE, "--station", str(station), "--out", str(out), *args), out


def _rec(out: Path) -> dict:
    return json.loads((out / "record.json").read_text())


def test_a_device_with_its_own_dbc_gives_the_rigs_result_through_its_calibration(tmp_path):
    # 8 s judged on the last 4: within 1 % (over the full 40 s: 0.3 % for ARNNC, 0.7 % for ARC)
    args = ("--controller", "arnnc", "--set", "duration_s=8", "--set", "metrics.window_s=4")
    dbc, dbc_dir = _run(tmp_path, _station(tmp_path), *args, name="dbc")
    free, free_dir = _run(tmp_path, _station(tmp_path, trigger="free", sync_message=None), *args, name="free")
    can, can_dir = _run(tmp_path, REPO / "profiles/stations/virtual_demo.yaml", *args, name="can")
    assert dbc.returncode == free.returncode == can.returncode == 0, dbc.stdout + free.stdout + can.stdout
    assert _rec(dbc_dir)["metrics"]["s1rms_mm"] == pytest.approx(_rec(can_dir)["metrics"]["s1rms_mm"], rel=0.01)
    # free-running, clocked by the commands: the same samples as triggered ones
    assert (free_dir / "signals.parquet").read_bytes() == (dbc_dir / "signals.parquet").read_bytes()
    rec = _rec(dbc_dir)["backend"]
    assert rec["dbc"] == "demo_io.dbc" and rec["channels"]["u_v"] == {
        "source": "IO_ANALOG_OUT.valve_volts",
        "range": "±10V",
        "raw": [-10.0, 10.0],
    }
    assert rec["counts"]["stale_ticks"] == rec["counts"]["checksum_failures"] == rec["counts"]["counter_jumps"] == 0


def test_the_rigs_own_protocol_as_a_mapping_gives_the_can_backends_signals_byte_for_byte(tmp_path):
    a, a_dir = _run(tmp_path, _station(tmp_path, "dbc_daq.yaml"), *SHORT, "--controller", "arc", name="a")
    b, b_dir = _run(tmp_path, REPO / "profiles/stations/virtual_demo.yaml", *SHORT, "--controller", "arc", name="b")
    assert a.returncode == b.returncode == 0, a.stdout
    assert (a_dir / "signals.parquet").read_bytes() == (b_dir / "signals.parquet").read_bytes()


@pytest.mark.parametrize(
    "station, fault, status, words",
    [
        ("dbc_demo.yaml", "drop@500:5", 3, r"no fresh IO_ANALOG_IN \(0x3A1\) frame .* for 3 ticks"),
        ("dbc_demo.yaml", "rail@500", 3, r"sensor fault: x_m reads raw 65535 from IO_ANALOG_IN\.pot_counts"),
        ("dbc_demo.yaml", "checksum@500", 0, None),
        ("dbc_daq.yaml", "nocmd@500", 3, r"SENSOR\.status_watchdog = 1 \(trip_on\)"),
    ],
)
def test_device_faults_are_counted_or_end_the_run_naming_them(tmp_path, station, fault, status, words):
    r, out = _run(tmp_path, _station(tmp_path, station), *SHORT, "--fault", fault)
    assert r.returncode == status, r.stdout + r.stderr
    rec = _rec(out)
    if words:
        assert rec["outcome"] == "ERROR" and re.search(words, rec["outcome_reason"]), rec["outcome_reason"]
        # the last command on the wire: the valve centred (0 V of the box's ±10 V; 5.0 V in daq.dbc's 0.2 mV steps)
        cmd_id, safe = ("200", 25000) if station == "dbc_daq.yaml" else ("2B1", 0)
        last = [ln for ln in (out / "bus.log").read_text().splitlines() if f" {cmd_id}#" in ln][-1]
        assert int.from_bytes(bytes.fromhex(last.split("#")[1].split()[0])[:2], "little", signed=True) == safe
    else:
        assert rec["backend"]["counts"]["checksum_failures"] == 1 and rec["backend"]["counts"]["stale_ticks"] == 1


def _validate(tmp_path, **backend) -> str:
    r = rig("validate", str(_station(tmp_path, **backend)))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    return r.stderr


@pytest.mark.parametrize(
    "backend, words",
    [
        ({"dbc": "nowhere.dbc"}, r"backend\.dbc nowhere\.dbc: no such file .*shipped: daq\.dbc, demo_io\.dbc"),
        ({"trigger": "edge"}, r"backend\.trigger: expected sync .* or free"),
        ({"sync_message": "IO_SYNC"}, r"backend\.sync_message: no message IO_SYNC in demo_io\.dbc \(its messages"),
        ({"trigger": "free"}, r"sync_message: only with trigger sync"),
        ({"max_age_ticks": 0}, r"max_age_ticks: expected ticks \(1\.\.1000\)"),
        ({"inputs": {"IO_STATUS": {}}}, r"inputs\.IO_STATUS: no channel is a signal of it"),
        ({"inputs": {"IO_ANALOG_IN": {"checksum": "pa_volts"}}}, r"IO_ANALOG_IN\.pa_volts must be one whole byte"),
        ({"inputs": {"IO_ANALOG_IN": {"counter": "nope"}}}, r"no signal nope in IO_ANALOG_IN .*its signals"),
        ({"inputs": {"IO_ANALOG_IN": {"checksum_rule": "crc32"}}}, r"checksum_rule: expected one of xor8, sum8"),
        ({"command": {"message": "IO_STATUS"}}, r"command\.message: IO_STATUS, but channels\.u_v is a signal of"),
        ({"command": {"message": "IO_ANALOG_OUT", "fixed": {"enable": "on"}}}, r"fixed\.enable: expected a number"),
        ({"trip_on": {"IO_ANALOG_IN.nothing": 1}}, r"trip_on\.IO_ANALOG_IN\.nothing: not a signal"),
    ],
)
def test_a_bad_dbc_station_is_one_line_naming_the_key(tmp_path, backend, words):
    assert re.search(words, _validate(tmp_path, **backend))


def test_a_channel_naming_a_missing_signal_or_a_bad_calibration_is_one_line(tmp_path):
    channels = device_emulator.demo_options()["channels"]
    bad = {**channels, "pa_pa": {"source": "IO_ANALOG_IN.pa_bar", "calibration": {"gain": 1}}}
    assert "channels.pa_pa.source: no signal pa_bar in IO_ANALOG_IN" in _validate(tmp_path, channels=bad)
    bad = {**channels, "x_m": {**channels["x_m"], "calibration": {"points": [[0, 0.1], [9, 0.1]]}}}
    assert "channels.x_m.calibration.points: not monotonic" in _validate(tmp_path, channels=bad)
    assert "expected MESSAGE.signal" in _validate(tmp_path, channels={**channels, "pb_pa": {"source": "pb"}})


def test_a_dbc_that_does_not_parse_is_one_line_and_its_run_opens_nothing(tmp_path):
    dbc = tmp_path / "broken.dbc"
    dbc.write_text('VERSION ""\nBO_ 12 X: 8 N\n SG_ a : 0|99@1+ (1,0) [0|1] "" N\n')
    assert "not a usable DBC file" in _validate(tmp_path, dbc=str(dbc))
    r, out = _run(tmp_path, _station(tmp_path, dbc=str(dbc)), *SHORT)
    assert r.returncode == 2 and not out.exists()


def test_the_emulator_is_refused_for_a_device_the_rig_does_not_know(tmp_path):
    own = tmp_path / "own.dbc"
    own.write_text(device_emulator.DEMO_DBC.read_text())
    assert "the rig emulates the devices of daq.dbc and demo_io.dbc only, not own.dbc's" in _validate(
        tmp_path, dbc=str(own)
    )


def test_checksum_rules():
    data = bytearray(b"\xff\x01\x03\x80\x80\x10\x00\x00")  # carries: the sum and the XOR differ
    assert checksum_of("xor8", 0x3A1, data, 7) == 0xFF ^ 0x01 ^ 0x03 ^ 0x80 ^ 0x80 ^ 0x10 == 0xED
    assert checksum_of("sum8", 0x3A1, data, 7) == (0xFF + 0x01 + 0x03 + 0x80 + 0x80 + 0x10) & 0xFF == 0x13
    assert checksum_of("rig", 0x123, data, 7) == 0xFF ^ ((0x13 + 0x23 + 0x01) & 0xFF)
    assert checksum_of("xor8", 0x3A1, data, 0) == 0x01 ^ 0x03 ^ 0x80 ^ 0x80 ^ 0x10  # the checksum's byte left out
    assert DbcBackend.real_plant({"interface": "socketcan", "channel": "can0", "dbc": "demo_io.dbc"})
