"""The replay backend (drivers/can/replay.py): a bad run directory is one line; a log split into ticks at its SYNC
frames, each break in their sequence refused naming the frame; the replay's options; and the gate, the commands
computed now against the recorded ones, tick by tick on a private virtual bus."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import can
import numpy as np
import pytest
from helpers import rig

from rig.core.errors import InputError
from rig.drivers.can import protocol, replay


def test_replay_of_a_bad_record_is_one_line(tmp_path):
    for content in ("{not json", "{}", "[1,2]"):
        d = tmp_path / f"r{len(content)}"
        d.mkdir()
        (d / "record.json").write_text(content)
        (d / "bus.log").write_text("")
        r = rig("replay", d)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, content


# -- the module's own functions: a log made here, split into ticks; the replay's options; the gate, tick by tick ------

CODEC = protocol.Codec.load()
U0_V = 5.0
_n = itertools.count()


def _u_v(k):
    return U0_V + 0.01 * k


def _frames(n_ticks, first=0, cmd=True):
    """What a lockstep run's bus log holds per tick: the rig's SYNC, the DAQ's SENSOR answer, the rig's VALVE_CMD;
    a DAQ heartbeat before the first SYNC (it belongs to no tick) and in tick 0."""
    yield CODEC.daq_hb_msg(1, 0, 0, 0)
    for k in range(first, first + n_ticks):
        yield CODEC.sync_msg(k)
        yield CODEC.sensor_msg(0.001 * k, 3e5 + k, 2e5 - k, counter=k)
        if k == first:
            yield CODEC.daq_hb_msg(1, 1, 0, 0)
        if cmd:
            yield CODEC.cmd_msg(_u_v(k), k)


def _write_log(path, frames):
    w = can.CanutilsLogWriter(str(path), channel="vcan0")
    for i, msg in enumerate(frames):
        msg.timestamp = 1000.0 + i * 1e-5
        w.on_message_received(msg)
    w.stop()
    return path


def test_a_log_is_split_into_ticks_at_its_sync_frames(tmp_path):
    log = replay.load_log(_write_log(tmp_path / "bus.log", _frames(5)))
    assert log.ticks == 5 and log.bad_commands == 0
    assert log.commands == {k: pytest.approx(_u_v(k), abs=1e-4) for k in range(5)}
    # each tick holds the DAQ's frames only: the SENSOR (and tick 0 the heartbeat), never the rig's own
    ids = {k: [m.arbitration_id for m in log.frames[k]] for k in range(5)}
    sensor, hb = CODEC.sensor.frame_id, CODEC.daq_hb.frame_id
    assert ids == {0: [sensor, hb], **{k: [sensor] for k in range(1, 5)}}
    assert CODEC.decode_sensor(bytes(log.frames[3][0].data))["position_mm"] == pytest.approx(3.0, abs=0.05)


def test_the_first_valid_command_of_a_tick_is_the_recorded_one_and_a_spoilt_one_is_counted(tmp_path):
    frames = list(_frames(3))
    corrupt = CODEC.cmd_msg(9.0, 1)
    corrupt.data[7] ^= 0xFF  # its checksum fails
    short = can.Message(arbitration_id=CODEC.cmd.frame_id, data=b"\x01\x02", is_extended_id=False)
    # tick 1's command is spoilt (a corrupt frame and a short one before the good one); tick 2 sends two
    at_tick1 = [i for i, m in enumerate(frames) if m.arbitration_id == CODEC.sync.frame_id][1] + 2
    frames[at_tick1:at_tick1] = [corrupt, short]
    frames.append(CODEC.cmd_msg(1.0, 3))
    log = replay.load_log(_write_log(tmp_path / "bus.log", frames))
    assert log.bad_commands == 2
    assert log.commands[1] == pytest.approx(_u_v(1), abs=1e-4) and log.commands[2] == pytest.approx(_u_v(2), abs=1e-4)


def test_the_sync_counter_may_wrap_but_not_repeat_jump_or_go_back(tmp_path):
    assert replay.load_log(_write_log(tmp_path / "wrap.log", _frames(4, first=254))).ticks == 4  # 254 255 0 1

    def refused(frames):
        path = _write_log(tmp_path / f"bad{next(_n)}.log", frames)
        with pytest.raises(InputError) as e:
            replay.load_log(path)
        return str(e.value).removeprefix(f"{path}: ")

    syncs = [CODEC.sync_msg(c) for c in (0, 1, 2)]
    sensor = CODEC.sensor_msg(0.0, 3e5, 2e5, counter=0)
    assert refused([syncs[0], sensor, syncs[1], syncs[1]]) == (
        "frame 4: SYNC counter 1 repeats after tick 1: a foreign SYNC or two logs merged; replay needs exactly one "
        "SYNC per tick"
    )
    assert refused([syncs[0], sensor, CODEC.sync_msg(4)]) == (
        "frame 3: SYNC counter jumps from 0 to 4 after tick 0: 3 ticks missing (a real-time run that missed ticks, "
        "or a foreign SYNC); replay needs one SYNC per tick"
    )
    assert refused([syncs[0], syncs[1], syncs[2], sensor, syncs[1]]).startswith(
        "frame 5: SYNC counter goes back from 2 to 1 after tick 2: a repeated or reordered block of the log"
    )
    foreign = can.Message(arbitration_id=CODEC.sync.frame_id, data=b"\x00\x00", is_extended_id=False)
    assert refused([syncs[0], sensor, foreign]) == (
        "frame 3: a SYNC (0x080) with 2 data bytes, expected 1: a foreign frame, not this rig's SYNC"
    )
    assert refused([sensor, CODEC.cmd_msg(5.0, 0)]) == "no SYNC frames (0x080): not a log of this rig's DAQ protocol"
    assert refused([syncs[0], CODEC.cmd_msg(5.0, 0), syncs[1]]) == "no DAQ frames (SENSOR 0x100) to replay"


def test_what_is_not_a_can_log_is_named(tmp_path):
    with pytest.raises(
        InputError, match=r": a directory, not a CAN log \(rig replay RUN_DIR finds the run's bus log\)"
    ):
        replay.load_log(tmp_path)
    with pytest.raises(InputError, match=r"nothing\.log: no such CAN log$"):
        replay.load_log(tmp_path / "nothing.log")
    (tmp_path / "bus.txt").write_text("x")
    with pytest.raises(InputError, match=r"bus\.txt: unknown CAN log format '\.txt'; python-can reads \.log"):
        replay.load_log(tmp_path / "bus.txt")


def test_a_log_read_once_is_not_read_again_until_it_changes(tmp_path):
    path = _write_log(tmp_path / "bus.log", _frames(3))
    first = replay.load_log(path)
    assert replay.load_log(path) is first
    _write_log(path, _frames(6))
    assert replay.load_log(path).ticks == 6


def test_the_replays_options_and_the_channel_it_plays_onto():
    log, tol, opts, private = replay._replay_options({"log": "bus.log", "tolerance_v": 0.01, "emulator": False})
    assert (log, tol, private) == (Path("bus.log"), 0.01, True)
    assert opts["interface"] == "virtual" and opts["channel"].startswith("rig-replay-") and "emulator" not in opts
    assert replay._replay_options({"log": "b.log"})[2]["channel"] != opts["channel"]  # a private bus each time
    _, _, opts, private = replay._replay_options({"log": "b.log", "interface": "socketcan", "channel": "vcan0"})
    assert (opts["channel"], private) == ("vcan0", False)


@pytest.mark.parametrize(
    "options, message",
    [
        ({}, "replay backend: no log; use rig replay RUN_DIR or rig replay LOG --profile P"),
        ({"log": 5}, "replay backend: no log;"),
        ({"log": "b.log", "tolerance_v": True}, "--tolerance-v: expected volts >= 0, got True"),
        ({"log": "b.log", "tolerance_v": math.nan}, "--tolerance-v: expected volts >= 0, got nan"),
        ({"log": "b.log", "tolerance_v": -0.1}, "--tolerance-v: expected volts >= 0 and <= 10, got -0.1"),
        ({"log": "b.log", "tolerance_v": 10.5}, "--tolerance-v: expected volts >= 0 and <= 10, got 10.5"),
        ({"log": "b.log", "emulator": True}, "replay: --emulator does not apply (the log is the DAQ)"),
        ({"log": "b.log", "faults": ["drop@3"]}, "replay: --fault does not apply (the log is the DAQ)"),
    ],
)
def test_a_replay_option_it_cannot_use_is_named(options, message):
    with pytest.raises(InputError) as e:
        replay._replay_options(options)
    assert str(e.value).startswith(message)


def _play(backend, commands):
    """Drive ``backend`` as the loop does: read each tick, then write its command; the readings back."""
    readings = []
    with backend:
        backend.open()
        backend.arm()
        for k, u_v in enumerate(commands):
            readings.append(backend.read(k).copy())
            backend.write(u_v)
    return np.array(readings)


def test_a_replay_plays_the_recorded_readings_and_reproducing_every_command_passes(tmp_path):
    path = _write_log(tmp_path / "bus.log", _frames(20))
    backend = replay.ReplayBackend(path, 1e-3, 20)
    readings = _play(backend, [_u_v(k) for k in range(20)])
    np.testing.assert_allclose(readings[:, 0], 0.001 * np.arange(20), atol=5e-5)  # the log's positions, in m
    (gate,) = backend.measurements()
    assert (gate["name"], gate["value"], gate["max"], gate["outcome"]) == ("replay_mismatches", 0, 0, "PASS")
    assert gate["detail"] == "replay: all 20 commands within 0 V of the recorded ones"
    assert backend.record_sections()["replay"]["ticks_compared"] == 20


def test_a_command_beyond_the_tolerance_is_a_mismatch_and_fails_the_gate(tmp_path):
    path = _write_log(tmp_path / "bus.log", _frames(20))
    commands = [_u_v(k) + (0.05 if k in (7, 12) else 0.0) for k in range(20)]
    backend = replay.ReplayBackend(path, 1e-3, 20, tolerance_v=0.01)
    _play(backend, commands)
    (gate,) = backend.measurements()
    assert (gate["value"], gate["outcome"]) == (2, "FAIL")
    assert gate["detail"] == (
        "replay: 2 of 20 commands differ from the recorded ones by more than 0.01 V (first at tick 7, max |du| 0.05 V)"
    )
    loose = replay.ReplayBackend(path, 1e-3, 20, tolerance_v=0.1)
    _play(loose, commands)
    assert loose.measurements()[0]["outcome"] == "PASS"


def test_a_log_without_recorded_commands_cannot_be_judged(tmp_path):
    backend = replay.ReplayBackend(_write_log(tmp_path / "bus.log", _frames(5, cmd=False)), 1e-3, 5)
    _play(backend, [5.0] * 5)
    (gate,) = backend.measurements()
    assert (gate["value"], gate["outcome"]) == (None, "UNSET")
    assert gate["detail"] == "replay: no recorded VALVE_CMD frame to compare a command with"


def test_a_log_shorter_than_the_profile_is_refused_with_the_duration_it_holds(tmp_path):
    path = _write_log(tmp_path / "bus.log", _frames(30))
    with pytest.raises(InputError) as e:
        replay.ReplayBackend(path, 1e-3, 40)
    assert str(e.value) == (
        f"{path}: holds 30 ticks (0.029 s), the profile needs 40 (0.039 s); replay a shorter run with "
        "--set duration_s=0.029"
    )
