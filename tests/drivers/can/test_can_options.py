"""The CAN backend's options (drivers/can/options.py): python-can's keys resolved through its own lookup (a config
file and its context, the environment), the rig's own keys, each problem an InputError naming the key and what was
expected, and the bus log's name and writer."""

from __future__ import annotations

import math

import can
import pytest

from rig.core.errors import InputError
from rig.drivers.can import options as can_options
from rig.drivers.can.options import (
    BUS_LOG,
    IFNAME_MAX,
    OPTION_KEYS,
    bus_log_name,
    open_log_writer,
    sensor_offsets,
    validate_options,
)


@pytest.fixture(autouse=True)
def no_outside_can_config(monkeypatch):
    """Nothing of this machine's python-can configuration (its files, CAN_* variables) leaks into a test."""
    monkeypatch.setattr(can.util, "CONFIG_FILES", [])
    monkeypatch.setattr(can, "rc", {})
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)


def _refused(options, period_s=1e-3):
    with pytest.raises(InputError) as e:
        validate_options(options, period_s)
    return str(e.value)


VIRTUAL = {"interface": "virtual", "channel": "opts"}


def test_a_virtual_bus_resolves_with_the_default_bitrate_filled_in():
    cfg = validate_options({**VIRTUAL, "emulator": True, "receive_own_messages": True}, 1e-3)
    assert cfg == {"interface": "virtual", "channel": "opts", "bitrate": 1_000_000}


def test_a_config_files_context_gives_the_bus_and_a_given_key_wins(tmp_path):
    ini = tmp_path / "can.ini"
    ini.write_text("[default]\ninterface = virtual\nchannel = dflt\n[bench]\ninterface = virtual\nchannel = bench0\n"
                   "bitrate = 800000\n")  # fmt: skip
    cfg = validate_options({"config": str(ini), "context": "bench"}, 1e-3)
    assert (cfg["interface"], cfg["channel"], cfg["bitrate"]) == ("virtual", "bench0", 800_000)
    assert "context" not in cfg  # not an argument of can.Bus
    assert validate_options({"config": str(ini), "context": "bench", "channel": "mine"}, 1e-3)["channel"] == "mine"
    assert validate_options({"config": str(ini)}, 1e-3)["channel"] == "dflt"


def test_the_environment_gives_the_bus_when_the_options_do_not(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    cfg = validate_options({}, 1e-3)
    assert (cfg["interface"], cfg["channel"]) == ("virtual", "from-env")


def test_no_interface_or_no_channel_says_how_to_give_one():
    assert _refused({}) == (
        "can backend: no interface; give -i/--interface (e.g. socketcan, virtual), a station file or a python-can "
        "config"
    )
    assert _refused({"interface": "virtual"}) == "can backend: no channel; give -c/--channel (e.g. can0, vcan0)"
    assert _refused({"interface": "no-such-can", "channel": "x"}).startswith("-i/--interface 'no-such-can': ")


def test_an_unknown_key_is_named_with_the_valid_ones():
    assert _refused({**VIRTUAL, "colour": "red", "baud": 1}) == (
        f"backend options: unknown baud, colour; valid: {', '.join(OPTION_KEYS)}"
    )
    assert _refused({**VIRTUAL, 1: "x"}) == "backend options: keys must be names, got 1"


@pytest.mark.parametrize(
    "options, message",
    [
        ({"interface": ["virtual"]}, "-i/--interface (backend.interface): expected a name (socketcan, virtual, pcan, "
                                     "…), got ['virtual']"),
        ({"channel": 1.5}, "-c/--channel (backend.channel): expected a name (can0, vcan0, a virtual bus name), "
                           "got 1.5"),
        ({"bitrate": True}, "-b/--bitrate (backend.bitrate): expected a whole number of bit/s > 0, got True"),
        ({"data_bitrate": 2.5}, "backend.data_bitrate: expected a whole number of bit/s > 0, got 2.5"),
        ({"emulator": 1}, "backend.emulator: expected true"),
        ({"faults": "drop@10"}, "backend.faults: expected a list of KIND@TICK[:N], got 'drop@10'"),
        ({"faults": [10]}, "backend.faults: expected a list of KIND@TICK[:N], got [10]"),
        ({"sensor_timeout_s": 10.5}, "backend.sensor_timeout_s: expected seconds > 0 and <= 10 (how long a tick "
                                     "waits for its SENSOR frame), got 10.5"),
        ({"sensor_timeout_s": True}, "backend.sensor_timeout_s: expected seconds > 0 and <= 10"),
        ({"sensor_timeout_s": math.nan}, "backend.sensor_timeout_s: expected seconds > 0 and <= 10"),
        ({"context": ""}, "--can-context (backend.context): expected a section name, got ''"),
    ],
)  # fmt: skip
def test_a_key_of_the_wrong_kind_is_named_with_what_was_expected(options, message):
    assert _refused({**VIRTUAL, **options}).startswith(message)


def test_the_longest_timeout_is_accepted():
    assert validate_options({**VIRTUAL, "sensor_timeout_s": 10}, 1e-3)["channel"] == "opts"


def test_a_context_needs_a_config_file_to_be_found_in():
    assert _refused({**VIRTUAL, "context": "lab"}).startswith(
        "--can-context lab: no python-can config file to find it in (give --can-config FILE; python-can looks in "
    )


def test_a_socketcan_channel_must_be_a_linux_interface_name():
    name = "c" * (IFNAME_MAX + 1)
    assert _refused({"interface": "socketcan", "channel": name}) == (
        f"-c/--channel '{name}' (backend.channel): 16 characters; a Linux interface name has at most 15"
    )
    for bad in ("can/0", "vcan:0", "can 0"):
        assert _refused({"interface": "socketcan", "channel": bad}).endswith(
            "not a Linux interface name (no '/', ':' or spaces)"
        ), bad
    # a virtual bus's name is no interface name: any length
    assert validate_options({"interface": "virtual", "channel": name}, 1e-3)["channel"] == name


def test_a_bitrate_too_slow_for_the_cyclic_frames_is_refused_with_the_bus_load():
    # the DBC's cyclic frames: SYNC, SENSOR and VALVE_CMD every 1 ms, the heartbeats every 100 ms
    assert _refused({**VIRTUAL, "bitrate": 500_000}) == (
        "bus load 67% of 500 kbit/s exceeds 60% (SYNC 65 kbit/s, SENSOR 135 kbit/s, VALVE_CMD 135 kbit/s, "
        "RIG_HEARTBEAT 1 kbit/s, DAQ_HEARTBEAT 1 kbit/s); use a faster bitrate (1 Mbit/s: 34%)"
    )
    assert _refused({**VIRTUAL, "bitrate": -1}) == (
        "-b/--bitrate (backend.bitrate): expected a whole number of bit/s > 0, got -1"
    )


def test_only_the_protocols_1_ms_period_is_supported():
    assert _refused(VIRTUAL, period_s=2e-3) == (
        "the DAQ protocol's cycle times are 1 ms; period_s 0.002 is not supported"
    )


def test_sensor_offsets_are_read_within_their_bounds():
    assert sensor_offsets({}) == (0.0, 0.0, 0.0)
    got = sensor_offsets({"sensor_offsets": {"position_m": -0.002, "pb_pa": 1200, "measured_utc": "t", "note": "n"}})
    assert got == (-0.002, 0.0, 1200.0) and all(type(v) is float for v in got)
    assert sensor_offsets({"sensor_offsets": {"position_m": 0.05, "pa_pa": -1e5}}) == (0.05, -1e5, 0.0)


@pytest.mark.parametrize(
    "offsets, message",
    [
        ({"position_m": 0.051}, "backend.sensor_offsets.position_m: expected a number within ±0.05, got 0.051"),
        ({"pa_pa": 100001}, "backend.sensor_offsets.pa_pa: expected a number within ±100000, got 100001"),
        ({"pb_pa": True}, "backend.sensor_offsets.pb_pa: expected a number within ±100000, got True"),
        ({"pb_pa": math.inf}, "backend.sensor_offsets.pb_pa: expected a number within ±100000, got inf"),
        ({"x_m": 0.0}, "backend.sensor_offsets: expected a mapping of position_m, pa_pa, pb_pa (rig daq zero writes "
                       "it), got {'x_m': 0.0}"),
        ([0.0, 0.0, 0.0], "backend.sensor_offsets: expected a mapping of position_m, pa_pa, pb_pa"),
    ],
)  # fmt: skip
def test_a_sensor_offset_beyond_its_bound_or_of_the_wrong_kind_is_named(offsets, message):
    with pytest.raises(InputError) as e:
        sensor_offsets({"sensor_offsets": offsets})
    assert str(e.value).startswith(message)
    assert _refused({**VIRTUAL, "sensor_offsets": offsets}).startswith(message)  # checked before anything opens


def test_the_bus_logs_name_chooses_its_format_and_nothing_else_is_accepted():
    assert bus_log_name({}) == BUS_LOG == "bus.log"
    assert [bus_log_name({"bus_log": n}) for n in can_options.BUS_LOG_NAMES] == [
        "bus.log",
        "bus.asc",
        "bus.blf",
        "bus.mf4",
    ]
    for bad in ("bus.txt", "sub/bus.log", "BUS.LOG", 5):
        with pytest.raises(InputError, match=r"^--bus-log \(backend\.bus_log\): expected one of bus\.log \(candump"):
            bus_log_name({"bus_log": bad})


@pytest.mark.parametrize("name", can_options.BUS_LOG_NAMES)
def test_each_bus_log_writer_writes_a_file_python_can_reads_back(tmp_path, name):
    path = tmp_path / name
    writer = open_log_writer(path, "vcan0")
    sent = can.Message(arbitration_id=0x123, data=bytes([1, 2, 3]), is_extended_id=False, timestamp=1.5)
    writer.on_message_received(sent)
    writer.stop()
    (got,) = list(can.LogReader(str(path)))
    assert (got.arbitration_id, bytes(got.data), got.is_extended_id) == (0x123, b"\x01\x02\x03", False)


def test_an_mf4_bus_log_needs_asammdf_and_says_so(monkeypatch):
    import sys

    from rig.drivers.can.options import bus_log_name

    assert bus_log_name({"bus_log": "bus.mf4"}) == "bus.mf4"
    monkeypatch.setitem(sys.modules, "asammdf", None)  # as on a machine without the extra
    with pytest.raises(InputError, match=r"--bus-log bus.mf4 needs asammdf: pip install 'rig\[mdf\]'"):
        bus_log_name({"bus_log": "bus.mf4"})
