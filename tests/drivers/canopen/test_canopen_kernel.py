"""CANopen on a real kernel CAN stack (``make test-can`` runs these in its QEMU guest, ``RIG_TEST_CAN_CHANNEL``
vcan0): the rig's master and the CiA 401 emulator on SocketCAN sockets of their own, ``candump`` of SYNC, the PDOs,
the heartbeat, SDO and NMT; and ``rig daq-emulator --canopen`` as a process of its own, found by ``rig daq scan``
and driven by a run. Lockstep on stations that declare their plant simulated, with the timeouts relaxed for
emulation (~25× slower): functional checks, not timing figures."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import yaml
from helpers import REPO, RIG, Capture, rig_env

from rig.cli import main
from rig.drivers.canopen.emulator import demo_channels

CHANNEL = os.environ.get("RIG_TEST_CAN_CHANNEL", "")
pytestmark = [
    pytest.mark.kernel_can,
    pytest.mark.skipif(not CHANNEL, reason="set RIG_TEST_CAN_CHANNEL=vcan0 to run (make test-can does)"),
]
PROFILE = str(REPO / "profiles/paper/sine_025hz.yaml")


def _station(tmp_path: Path, node_id: int, emulator: bool) -> Path:
    data = {
        "name": "kernel-canopen",
        "simulated_plant": True,
        "start": {"kind": "none"},
        "backend": {
            "name": "canopen", "interface": "socketcan", "channel": CHANNEL, "emulator": emulator,
            "node_id": node_id, "channels": demo_channels(), "sensor_timeout_s": 5.0, "boot_timeout_s": 60,
            "sdo_timeout_s": 10.0, "heartbeat_timeout_ms": 30000,
        },
    }  # fmt: skip
    p = tmp_path / f"co{node_id}.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


@pytest.mark.system(serial=True)
@pytest.mark.skipif(not shutil.which("candump"), reason="can-utils")
def test_a_canopen_run_on_socketcan_and_what_candump_sees_of_it(tmp_path, capsys):
    out = tmp_path / "run"
    with Capture(CHANNEL, tmp_path / "candump.log") as cap:
        status = main(["run", PROFILE, "--station", str(_station(tmp_path, 5, True)), "--set", "duration_s=0.3",
                       "--set", "metrics.window_s=0.1", "--out", str(out)])  # fmt: skip
    assert status in (0, 1), capsys.readouterr()  # PASS or FAIL by the criteria of a 0.3 s case: it ran
    frames = cap.frames()
    ids = [i for i, _ in frames]
    assert (0x000, bytes((0x01, 5))) in frames  # NMT start
    assert 0x605 in ids and 0x585 in ids  # SDO: the identity read, the PDOs mapped
    assert any(i == 0x705 and d == b"\x05" for i, d in frames)  # an OPERATIONAL heartbeat
    n_ticks = 301  # 0.3 s: ticks 0 .. 300
    assert ids.count(0x080) == n_ticks and ids.count(0x185) == n_ticks and ids.count(0x205) >= n_ticks
    assert int.from_bytes([d for i, d in frames if i == 0x205][-1], "little") == 16384  # the safe 5.0 V last
    assert frames[-1] == (0x000, bytes((0x80, 5)))  # then pre-operational
    rec = json.loads((out / "record.json").read_text())
    assert rec["backend"]["canopen"]["identity"]["product_code"] == "0x52494734"


@pytest.mark.system(serial=True)
def test_the_canopen_emulator_as_a_process_found_by_scan_and_driven_by_a_run(tmp_path, capsys):
    log = tmp_path / "emulator.log"
    with open(log, "w") as err:
        proc = subprocess.Popen([str(RIG), "daq-emulator", "--canopen", "-i", "socketcan", "-c", CHANNEL, "--node-id",
                                 "7", "--x0-m", "0.0"], stderr=err, env=rig_env())  # fmt: skip
    try:
        end = time.monotonic() + 600
        while "daq-emulator on socketcan/" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < end, log.read_text()
            threading.Event().wait(0.2)  # its imports take ~40 s under emulation: poll its log
        st = _station(tmp_path, 7, False)
        assert main(["daq", "scan", "--station", str(st), "--listen-s", "2", "--json"]) == 0
        nodes = json.loads(capsys.readouterr().out)["nodes"]
        assert [(n["node_id"], n["profile"], n["serial"]) for n in nodes] == [(7, "CiA 401", "0x00000401")]
        out = tmp_path / "run"
        status = main(["run", PROFILE, "--station", str(st), "--set", "duration_s=0.3", "--set",
                       "metrics.window_s=0.1", "--out", str(out)])  # fmt: skip
        rec = json.loads((out / "record.json").read_text())
        assert status in (0, 1), rec.get("outcome_reason")
        assert rec["backend"]["counts"]["stale_ticks"] == 0 and rec["backend"]["canopen"]["node_id"] == 7
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)
