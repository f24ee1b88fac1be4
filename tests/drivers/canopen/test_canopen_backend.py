"""The ``canopen`` backend against the CANopen DAQ emulator on python-can's virtual bus: the same results as the
rig's own protocol, every node fault ending the run ERROR with the valve's safe command on the wire, and bad
stations refused in one line before anything opens."""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

import pytest
import yaml
from helpers import REPO, one_line, read_signals, rig

from rig.drivers.canopen.backend import CANopenBackend
from rig.drivers.canopen.cia301 import emcy_words
from rig.drivers.canopen.emulator import RAW_FULL, demo_channels
from rig.drivers.canopen.options import canopen_config
from rig.drivers.canopen.setup import STRUCT_CODES

DEMO = REPO / "profiles/stations/canopen_demo.yaml"
PROFILE = str(REPO / "profiles/paper/sine_025hz.yaml")
SHORT = ["--set", "duration_s=2", "--set", "metrics.window_s=1"]
_ch = itertools.count()
SAFE_RAW = round(RAW_FULL / 2)  # 5.0 V on the module's 0..32767 output


def _station(tmp_path: Path, **backend) -> Path:
    data = yaml.safe_load(DEMO.read_text())
    data["backend"].update(channel=f"co-{next(_ch)}", **backend)
    data["backend"] = {k: v for k, v in data["backend"].items() if v is not None}
    p = tmp_path / f"station{next(_ch)}.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _run(tmp_path, station, *args, name="r"):
    out = tmp_path / name
    r = rig("run", PROFILE, "--station", str(station), *SHORT, "--out", str(out), *args)
    return r, out


def _frames(run_dir: Path) -> list[tuple[int, bytes]]:
    """bus.log's frames as (id, data), in order."""
    out = []
    for line in (run_dir / "bus.log").read_text().splitlines():
        cob, _, data = line.split()[2].partition("#")
        out.append((int(cob, 16), bytes.fromhex(data)))
    return out


def test_the_same_run_over_canopen_as_over_the_rigs_protocol_and_bit_reproducible(tmp_path):
    # 8 s judged on its last 4 (a 2 s run is its transient: ARC differs by 4 % there, by 0.6 % over the full 40 s)
    args = ("--controller", "arnnc", "--set", "duration_s=8", "--set", "metrics.window_s=4")
    co, co_dir = _run(tmp_path, _station(tmp_path), *args, name="co")
    co2, co2_dir = _run(tmp_path, _station(tmp_path), *args, name="co2")
    can, can_dir = _run(tmp_path, REPO / "profiles/stations/virtual_demo.yaml", *args, name="can")
    assert co.returncode == can.returncode == 0, co.stdout + co.stderr + can.stderr
    s_co = json.loads((co_dir / "record.json").read_text())["metrics"]["s1rms_mm"]
    s_can = json.loads((can_dir / "record.json").read_text())["metrics"]["s1rms_mm"]
    assert s_co == pytest.approx(s_can, rel=0.01)
    assert (co_dir / "signals.parquet").read_bytes() == (co2_dir / "signals.parquet").read_bytes()
    assert read_signals(co_dir)["y_x_m"].shape == read_signals(can_dir)["y_x_m"].shape


def test_the_record_names_the_node_its_mapping_calibration_dut_and_operator(tmp_path):
    r, out = _run(
        tmp_path, _station(tmp_path), "--dut", "SN-7", "--operator", "alice", "--junit", str(tmp_path / "j.xml")
    )
    assert r.returncode == 0, r.stderr
    rec = json.loads((out / "record.json").read_text())
    co = rec["backend"]["canopen"]
    assert co["device_type"] == "0x000C0191" and co["identity"]["product_code"] == "0x52494734"
    assert co["mapping"]["tpdo"]["1"]["objects"] == ["0x6401:1", "0x6401:2", "0x6401:3", "0x6401:4"]
    assert co["mapping"]["rpdo"]["1"] == {"cob_id": 0x205, "trans_type": 255, "objects": ["0x6411:1"]}
    assert rec["backend"]["channels"]["x_m"]["calibration"]["offset"] == -0.1
    assert rec["backend"]["daq_identity"]["serial"] == "0x00000401"
    assert rec["uut"] == {"dut": "SN-7", "operator": "alice", "station": "canopen_demo"}
    assert rec["backend"]["counts"]["stale_ticks"] == 0 and co["end_state"] == "pre-operational"
    assert rec["backend"]["last_inputs"]["ps_pa"] == pytest.approx(6.0e5, abs=50)  # the supply, recorded only
    shown = rig("show", str(out)).stdout
    assert "DUT SN-7" in shown and "node 5: rig CiA 401 DAQ emulator" in shown
    junit = (tmp_path / "j.xml").read_text()
    assert "daq = CANopen CiA 301/401 node 5: rig CiA 401 DAQ emulator (vendor 0x00000000" in junit
    assert rig("report", str(out), "--out", str(tmp_path / "page.html")).returncode == 0
    assert "<td>DAQ</td><td>CANopen CiA 301/401 node 5" in (tmp_path / "page.html").read_text()


@pytest.mark.parametrize(
    "fault, cause",
    [
        ("hbloss@500", r"heartbeat lost: none from node 5 \(0x705\).*limit 250 ms"),
        ("emcy@500", r"EMCY from node 5 .* at tick 500: error code 0x7300 \(sensor\), error register 0x81 \(generic"),
        ("nmtstop@500", r"NMT command 0x02 \(stop\) for node 5 from another master .* at tick 500"),
        ("drop@500:5", r"stale sensor data: no fresh TPDO \(0x185\) of node 5 .* for 3 ticks"),
        ("rail@500", r"sensor fault: x_m reads raw 32767 from 0x6401:1 of node 5 at tick 500"),
    ],
)
def test_a_node_fault_ends_the_run_error_naming_it_with_the_valve_safe_on_the_wire(tmp_path, fault, cause):
    r, out = _run(tmp_path, _station(tmp_path), "--fault", fault)
    assert r.returncode == 3, r.stdout + r.stderr  # ERROR: the bench's
    rec = json.loads((out / "record.json").read_text())
    assert rec["outcome"] == "ERROR"
    assert re.search(cause, rec["outcome_reason"]), rec["outcome_reason"]
    assert (out / "signals.parquet").is_file()
    frames = _frames(out)
    rpdos = [d for cob, d in frames if cob == 0x205]
    assert int.from_bytes(rpdos[-1], "little", signed=True) == SAFE_RAW  # the last command: 5.0 V
    assert frames[-1] == (0x000, bytes((0x80, 5)))  # then the node to pre-operational
    assert rec["backend"]["counts"]["frames_tx"] > 500


def test_two_missing_tpdos_are_counted_and_the_run_goes_on(tmp_path):
    r, out = _run(tmp_path, _station(tmp_path), "--fault", "drop@500:2")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "record.json").read_text())["backend"]["counts"]["stale_ticks"] == 2


def test_the_nodes_own_cia401_mapping_serves_as_well(tmp_path):
    configured, a = _run(tmp_path, _station(tmp_path), name="a")
    device, b = _run(tmp_path, _station(tmp_path, pdo="device", rpdo_transmission=None), name="b")
    assert configured.returncode == device.returncode == 0, device.stderr
    rec = json.loads((b / "record.json").read_text())
    assert rec["backend"]["canopen"]["mapping"]["tpdo"]["2"]["cob_id"] == 0x285
    assert rec["backend"]["canopen"]["mapping"]["rpdo"]["2"]["objects"][0] == "0x6411:1"
    assert (a / "signals.parquet").read_bytes() == (b / "signals.parquet").read_bytes()


def test_another_device_at_the_node_id_is_refused_by_its_identity(tmp_path):
    r, out = _run(tmp_path, _station(tmp_path, identity={"product_code": 0x1234}))
    assert r.returncode == 3
    assert "identity 0x1018 product_code is 0x52494734, the station expects 0x00001234" in r.stdout


def test_no_node_on_the_bus_is_one_line_naming_it(tmp_path):
    r, _ = _run(tmp_path, _station(tmp_path, emulator=False, boot_timeout_s=0.2))
    assert r.returncode == 3
    assert "node 5 on virtual/co-" in r.stdout and "no heartbeat and no boot-up after an NMT reset" in r.stdout


def _bad(tmp_path, **backend):
    r = rig("validate", str(_station(tmp_path, **backend)))
    return one_line(r, 2)


@pytest.mark.parametrize(
    "backend, message",
    [
        ({"node_id": 0}, r"backend\.node_id: expected a CANopen node id \(1\.\.127\), got 0"),
        ({"node_id": 128}, r"node id \(1\.\.127\), got 128"),
        ({"node_id": True}, r"node id \(1\.\.127\), got True"),
        ({"eds": "nowhere.eds"}, r"backend\.eds nowhere\.eds: no such file"),
        ({"pdo": "auto"}, r"backend\.pdo: expected configure"),
        ({"heartbeat_ms": 100, "heartbeat_timeout_ms": 50}, r"heartbeat_timeout_ms: expected ms above"),
        ({"rpdo_transmission": 2}, r"rpdo_transmission: expected 255 or 254"),
        ({"on_end": "off"}, r"on_end: expected one of pre-operational, stopped, operational"),
        ({"identity": {"vendor": 1}}, r"backend\.identity: expected a mapping of vendor_id"),
        ({"channels": "x"}, r"backend\.channels: expected a mapping"),
        ({"speed": 1}, r"backend options: unknown speed"),
    ],
)
def test_a_bad_canopen_station_is_one_line_naming_the_key(tmp_path, backend, message):
    assert re.search(message, _bad(tmp_path, **backend))


@pytest.mark.parametrize(
    "channel, spec, message",
    [
        ("x_m", {"source": "0x6402:1"}, r"channels\.x_m\.source: 0x6402:1 is not an object of rig_daq401\.eds"),
        ("x_m", {"source": "6401-1"}, r"channels\.x_m\.source: expected an object as 0xINDEX:SUB"),
        ("u_v", {"source": "0x6401:2"}, r"channels\.u_v\.source: 0x6401:2 .* cannot be written"),
        (
            "x_m",
            {"calibration": {"points": [[0, 0.1], [100, 0.0], [200, 0.2]]}},
            r"x_m\.calibration\.points: not "
            r"monotonic",
        ),
        ("pa_pa", {"source": "0x6401:1"}, r"two inputs name the same object"),
        ("x_m", {"source": "0x1008:0"}, r"0x1008:0 \(Manufacturer Device Name\) is not an integer"),
    ],
)
def test_a_channel_naming_a_missing_object_or_a_bad_calibration_is_one_line(tmp_path, channel, spec, message):
    channels = demo_channels()
    channels[channel] = {**channels[channel], **spec}
    assert re.search(message, _bad(tmp_path, channels=channels))


def test_a_bad_eds_is_one_line_and_a_run_on_it_opens_nothing(tmp_path):
    eds = tmp_path / "broken.eds"
    eds.write_text("[1000]\nParameterName=Device Type\nObjectType=0x7\nDataType=nonsense\n")
    assert "backend.eds" in _bad(tmp_path, eds=str(eds)) and "not a usable EDS/DCF file" in _bad(tmp_path, eds=str(eds))
    r, out = _run(tmp_path, _station(tmp_path, eds=str(eds)))
    assert r.returncode == 2 and not out.exists()


def test_bus_load_counts_sync_tpdo_rpdo_and_heartbeat():
    co = canopen_config({"node_id": 5, "channels": demo_channels()})
    load, per = co.bus_load(1_000_000)
    assert set(per) == {"SYNC", "TPDO", "RPDO", "heartbeat"} and 0.15 < load < 0.30
    assert CANopenBackend.real_plant({"interface": "socketcan", "channel": "can0", "node_id": 5})
    assert not CANopenBackend.real_plant({"interface": "virtual", "channel": "x", "node_id": 5})


def test_emcy_words_name_the_class_and_register_bits():
    assert emcy_words(0x8130, 0x11) == ("life guard or heartbeat error", "generic, communication")
    assert emcy_words(0x2310, 0x03) == ("current, device output side", "generic, current")
    assert emcy_words(0x0A00, 0) == ("no class known", "none")


def test_the_valve_is_safe_before_the_node_starts_and_after_an_open_that_failed(tmp_path):
    import numpy as np

    from rig.drivers.base import RunSetup
    from rig.plant.params import PlantParams

    def setup(**extra):
        opts = {**CANopenBackend.conformance_options(tmp_path), **extra}
        return RunSetup(plant=PlantParams(), period_s=1e-3, n_ticks=10, seed=1, x0_m=0.0, dist_x_m=np.zeros(10),
                        options=opts)  # fmt: skip

    b = CANopenBackend.create(setup())
    b.open()
    try:  # opened, not armed, no command sent yet: the module holds the safe 5.0 V the rig wrote before its start
        assert b.observed_command_v() == pytest.approx(5.0, abs=1e-3) and b.counts["frames_tx"] > 0
    finally:
        b.close()
    # the node started but never said OPERATIONAL in time: the open fails and the node is sent pre-operational
    b = CANopenBackend.create(setup(heartbeat_ms=10, heartbeat_timeout_ms=11))
    b._await_operational = lambda where: (_ for _ in ()).throw(RuntimeError("no OPERATIONAL"))
    with pytest.raises(RuntimeError):
        b.open()
    assert b.end_state == "pre-operational" and b.emulator.nmt_state() == "PRE_OPERATIONAL"


@pytest.mark.system  # waits on the emulator's clock following the wall clock once SYNCs stop
def test_a_rig_that_dies_mid_run_leaves_the_valve_safe_by_the_nodes_own_watch(tmp_path):
    import threading
    import time

    import numpy as np

    from rig.drivers.base import RunSetup
    from rig.plant.params import PlantParams

    opts = CANopenBackend.conformance_options(tmp_path)
    setup = RunSetup(plant=PlantParams(), period_s=1e-3, n_ticks=50, seed=1, x0_m=0.0, dist_x_m=np.zeros(50),
                     options=opts)  # fmt: skip
    CANopenBackend.warm_up()  # the emulator's plant kernels loaded before its first SYNC is timed
    b = CANopenBackend.create(setup)
    b.open()
    b.arm()
    for tick in range(20):
        b.read(tick)
        b.write(7.0)
    em = b.emulator
    assert em.applied_command_v() == pytest.approx(7.0, abs=1e-3) and em.nmt_state() == "OPERATIONAL"
    assert em.counts["master_heartbeats"] >= 1 and b.describe()["canopen"]["watches_master"]["node_id"] == 127
    # the rig "dies": no more SYNC, command or heartbeat; the node notices by itself within its consumer time
    end = time.monotonic() + 60
    while em.nmt_state() == "OPERATIONAL" and time.monotonic() < end:
        threading.Event().wait(0.1)
    assert em.nmt_state() == "PRE_OPERATIONAL" and em.counts["master_heartbeat_losses"] == 1
    assert em.applied_command_v() == pytest.approx(5.0, abs=1e-3)  # 0x6444: the safe command the rig set
    b.state = "open"  # nothing more may go out of the dead rig's backend: just release it
    b.close()


def test_the_struct_codes_cover_the_channel_types_the_options_accept():
    from rig.drivers.canopen.options import _NUMERIC_TYPES

    assert set(STRUCT_CODES) == _NUMERIC_TYPES
