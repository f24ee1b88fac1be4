"""The ``rig_ipc`` CAN interface (rig/drivers/can/ipc.py) and the DAQ emulator in a process of its own
(``emulator: process``, rig/drivers/can/emulator.py): frames between two nodes, a third refused, and a run over it
bit for bit the run over python-can's in-process virtual bus."""

from __future__ import annotations

import itertools
import os
import time

import can
import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile, one_line, read_signals, rig

from rig.drivers.can import ipc
from rig.run.plan import RunRequest
from rig.run.supervisor import run

_n = itertools.count()


def _channel() -> str:
    """A channel no other test (or xdist worker) uses."""
    return f"t{os.getpid()}-{next(_n)}"


def test_two_nodes_exchange_frames_with_every_field_and_a_wall_clock_timestamp():
    ch = _channel()
    a = ipc.IpcBus(ch, role="listen")
    try:
        b = can.Bus(interface="rig_ipc", channel=ch, role="connect")  # through python-can's entry point
        try:
            sent = [
                can.Message(arbitration_id=0x80, data=b"\x07", is_extended_id=False),
                can.Message(arbitration_id=0x1ABCDEF, data=bytes(range(8)), is_extended_id=True),
                can.Message(
                    arbitration_id=0x123, data=bytes(range(12)), is_fd=True, bitrate_switch=True, is_extended_id=False
                ),  # fmt: skip
            ]
            t0 = time.time()
            for m in sent:
                b.send(m)
            got = [a.recv(5.0) for _ in sent]
            for m, g in zip(sent, got, strict=True):
                assert g is not None and g.equals(m, timestamp_delta=None, check_channel=False), (m, g)
                assert t0 <= g.timestamp <= time.time()  # when it was sent, on the wall clock
            a.send(can.Message(arbitration_id=0x100, data=b"\x01\x02", is_extended_id=False))
            back = b.recv(5.0)
            assert back is not None and back.arbitration_id == 0x100 and bytes(back.data) == b"\x01\x02"
            assert b.recv(0.0) is None  # nothing more
        finally:
            b.shutdown()
    finally:
        a.shutdown()


def test_a_third_node_and_a_second_listener_are_refused_naming_the_channel():
    ch = _channel()
    a = ipc.IpcBus(ch)  # no role: the first node listens
    b = ipc.IpcBus(ch)  # and the second joins it
    try:
        with pytest.raises(can.CanInitializationError, match=f"rig_ipc/{ch}: another process already has"):
            ipc.IpcBus(ch, role="listen")
        c = ipc.IpcBus(ch, role="connect")  # the kernel takes the connection; the listening node refuses it
        try:
            assert a.recv(0.05) is None  # ... when it next reads
            with pytest.raises(can.CanOperationError, match="cannot join the bus: it has its two nodes already"):
                c.recv(2.0)
        finally:
            c.shutdown()
        b.send(can.Message(arbitration_id=1, data=b"", is_extended_id=False))  # the two nodes go on
        got = a.recv(2.0)
        assert got is not None and got.arbitration_id == 1
    finally:
        b.shutdown()
        a.shutdown()
    with pytest.raises(can.CanInitializationError, match=f"rig_ipc/{ch}: no node listens on this channel"):
        ipc.IpcBus(ch, role="connect", connect_timeout_s=0.05)


def test_the_other_node_leaving_is_an_error_not_silence():
    ch = _channel()
    a = ipc.IpcBus(ch)
    b = ipc.IpcBus(ch)
    a.shutdown()
    with pytest.raises(can.CanOperationError, match=f"rig_ipc/{ch}: the other node left the bus"):
        b.recv(2.0)
    b.shutdown()


@pytest.mark.parametrize("channel", ["", "x" * 101, 7])
def test_a_bad_channel_is_refused(channel):
    with pytest.raises(can.CanInitializationError, match="expected a name of 1 to 100 characters"):
        ipc.IpcBus(channel)


@pytest.mark.system
def test_a_run_with_the_emulator_in_its_own_process_is_the_in_process_run_bit_for_bit(tmp_path):
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"])
    runs = {}
    for name, opts in (
        ("thread", {"interface": "virtual", "channel": _channel(), "emulator": True}),
        ("process", {"interface": "rig_ipc", "channel": "demo", "emulator": "process"}),
    ):
        res = run(RunRequest(prof, backend="can", backend_options=opts, out_dir=tmp_path / name, rerun="off"))
        assert res.outcome == "PASS", res.reason
        runs[name] = res
    a, b = read_signals(tmp_path / "thread"), read_signals(tmp_path / "process")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
    be = runs["process"].record["backend"]
    # a channel of the run's own, so that two runs on one machine never meet; the emulator said what it counted
    assert be["channel"].startswith(f"demo.{os.getpid()}.") and be["emulator"]["ticks"] > 1000
    assert be["emulator"]["process"]["pid"] != os.getpid() and be["counts"]["stale_ticks"] == 0


def test_an_emulator_process_needs_rig_ipc_and_the_option_names_its_values(tmp_path, short_file):
    r = rig("run", short_file, "-i", "virtual", "-c", "x", "--set", "backend.emulator=process", "--out", tmp_path / "r")
    assert "backend.emulator: process runs the DAQ emulator in a process of its own, which needs interface rig_ipc" in (
        one_line(r, 2)
    )
    r = rig("run", short_file, "-i", "virtual", "-c", "x", "--set", "backend.emulator=maybe", "--out", tmp_path / "r")
    assert "backend.emulator: expected true (in the rig's process), process (a process of its own) or false" in (
        one_line(r, 2)
    )
    assert not (tmp_path / "r").exists()
