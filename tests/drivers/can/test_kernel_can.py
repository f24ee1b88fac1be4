"""The CAN path on a real kernel CAN stack: what python-can's in-process virtual bus cannot show.

These run where Linux has SocketCAN — ``make test-can`` runs them in a QEMU guest of Debian's stock kernel — with:

* ``RIG_TEST_CAN_CHANNEL`` (vcan0): a channel with nothing on it (the tests put their own nodes there);
* ``RIG_TEST_DAQ_CHANNEL`` (vcan1): a channel with ``rig daq-emulator`` on it, a process of its own; started here
  unless ``RIG_TEST_DAQ_LOG`` names the stderr of one already started (the guest starts it early, so that its
  imports overlap the tests');
* can-utils (``candump``, ``cangen``) and iproute2 (``ip``), as root for ``ip link set``.

The runs are lockstep on stations that declare their plant simulated, with relaxed timeouts: under emulation
Python is ~25× slower, so these are functional checks of SocketCAN semantics, not timing figures.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import can
import pytest
from helpers import REPO, RIG, SHORT_PROFILE, Capture, make_profile, read_signals, rig_env

from rig.cli import main
from rig.drivers.can import protocol
from rig.profile.stations import station_of
from rig.record import files as records
from rig.run.plan import RunRequest
from rig.run.supervisor import run

CHANNEL = os.environ.get("RIG_TEST_CAN_CHANNEL", "")
DAQ_CHANNEL = os.environ.get("RIG_TEST_DAQ_CHANNEL", "")
pytestmark = [
    pytest.mark.kernel_can,
    pytest.mark.skipif(not CHANNEL, reason="set RIG_TEST_CAN_CHANNEL=vcan0 to run (make test-can does)"),
]
needs_daq = pytest.mark.skipif(not DAQ_CHANNEL, reason="set RIG_TEST_DAQ_CHANNEL=vcan1 (make test-can does)")
needs_can_utils = pytest.mark.skipif(not shutil.which("candump") or not shutil.which("cangen"), reason="can-utils")
#: a SENSOR frame may take this long under emulation (the lockstep default is 0.25 s)
SENSOR_TIMEOUT_S = 5.0
CODEC = protocol.Codec.load()


def kernel_station(tmp_path: Path, channel: str, name: str = "kernel", start: str = "{kind: none}", **extra) -> Path:
    """A station on a SocketCAN channel whose plant is simulated (lockstep allowed), with relaxed timeouts."""
    opts = "".join(f", {k}: {v}" for k, v in extra.items())
    p = tmp_path / f"{name}.yaml"
    p.write_text(f"name: {name}\nsimulated_plant: true\nstart: {start}\nbackend: {{interface: socketcan, channel: "
                 f"{channel}, sensor_timeout_s: {SENSOR_TIMEOUT_S}{opts}}}\n")  # fmt: skip
    return p


def _wait_for_line(path: Path, words: str, proc: subprocess.Popen | None, timeout_s: float = 600.0) -> None:
    """Until ``words`` appear in the file ``path`` (a process's stderr); fails if the process ends first."""
    import time

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if path.exists() and words in path.read_text(errors="replace"):
            return
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the process ended ({proc.returncode}) before saying {words!r}: {path.read_text()}")
        threading.Event().wait(0.2)  # the emulator's imports take ~40 s under emulation: poll its log
    pytest.fail(f"{words!r} not in {path} after {timeout_s:g} s")


def _until_it_answers(channel: str, timeout_s: float = 600.0) -> None:
    """Ping the DAQ until it answers a SYNC in time: under emulation its first answers (kernels loaded, frames
    first encoded) come later than a run's first SYNC may wait."""
    import time

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if main(["daq", "ping", "-i", "socketcan", "-c", channel, "--count", "3"]) == 0:
            return
    pytest.fail(f"the DAQ on {channel} did not answer a ping within {timeout_s:g} s")


@pytest.fixture(scope="module")
def daq(tmp_path_factory):
    """``rig daq-emulator`` on the DAQ channel, a process of its own (started here unless the guest did)."""
    if not DAQ_CHANNEL:
        pytest.skip("no RIG_TEST_DAQ_CHANNEL")
    given = os.environ.get("RIG_TEST_DAQ_LOG")
    if given:
        _wait_for_line(Path(given), "daq-emulator on socketcan/", None)
        _until_it_answers(DAQ_CHANNEL)
        yield DAQ_CHANNEL
        return
    log = tmp_path_factory.mktemp("daq") / "emulator.log"
    with open(log, "w") as err:
        proc = subprocess.Popen([str(RIG), "daq-emulator", "-i", "socketcan", "-c", DAQ_CHANNEL], stderr=err,
                                env=rig_env())  # fmt: skip
    try:
        _wait_for_line(log, "daq-emulator on socketcan/", proc)
        _until_it_answers(DAQ_CHANNEL)
        yield DAQ_CHANNEL
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(60)


def _short(duration_s: float = 0.4) -> list[str]:
    return [f"duration_s={duration_s:g}", f"metrics.window_s={duration_s / 2:g}"]


# -- the kernel's socket buffer -------------------------------------------------------------------------------------


@pytest.mark.system(serial=True)
def test_the_rigs_sockets_keep_what_arrives_while_they_are_not_read():
    """At Linux's default receive buffer (net.core.rmem_default, 212 kB) a socket not read holds ~277 frames and
    drops the rest silently; the rig's own sockets ask for 8 MiB."""
    rigs = protocol.open_bus({"interface": "socketcan", "channel": CHANNEL})
    plain = can.Bus(interface="socketcan", channel=CHANNEL)
    sender = can.Bus(interface="socketcan", channel=CHANNEL)
    n = 3000
    try:
        for i in range(n):
            sender.send(can.Message(arbitration_id=0x7F0, data=i.to_bytes(4, "little"), is_extended_id=False))
        got = 0
        while rigs.recv(timeout=0.0) is not None:
            got += 1
        kept_by_default = 0
        while plain.recv(timeout=0.0) is not None:
            kept_by_default += 1
    finally:
        for b in (rigs, plain, sender):
            b.shutdown()
    print(f"\n{n} frames sent while nobody read: the rig's socket kept {got}, a default one {kept_by_default}")
    assert got == n


# -- the rig and rig daq-emulator in two processes ------------------------------------------------------------------


@pytest.mark.system(serial=True)
@needs_daq
def test_a_lockstep_suite_between_the_rig_and_rig_daq_emulator(tmp_path, daq, capsys):
    st = kernel_station(tmp_path, daq, start="{kind: settle, hold_s: 0.2, timeout_s: 60}")
    for name, amplitude_m in (("a", 0.05), ("b", 0.03)):
        (tmp_path / f"{name}.yaml").write_text(SHORT_PROFILE.replace("name: short", f"name: {name}").replace(
            "amplitude_m: 0.05", f"amplitude_m: {amplitude_m}"))  # fmt: skip
    suite = tmp_path / "two.yaml"
    suite.write_text("schema_version: 1\nname: two\ncontrollers: [baseline]\nprofiles: [a.yaml, b.yaml]\n")
    status = main(["suite", str(suite), "--station", str(st), "--jobs", "2", "--set", "duration_s=0.5", "--set",
                   "metrics.window_s=0.2", "--out", str(tmp_path / "s"), "--quiet"])  # fmt: skip
    out, err = capsys.readouterr()
    assert status == 0, out + err
    assert "--jobs 2 ignored, the runs go one after another in this process" in err
    for name in ("a", "b"):
        rec = records.read_record(tmp_path / "s" / f"{name}_baseline")
        assert rec["outcome"] == "PASS" and rec["backend"]["interface"] == "socketcan"
        assert rec["bench"]["start"]["settled"] and rec["backend"]["counts"]["stale_ticks"] == 0


@pytest.mark.system(serial=True)
@needs_daq
@needs_can_utils
def test_candump_captures_what_the_rig_sends_and_cantools_decodes_it(tmp_path, daq):
    st = station_of(kernel_station(tmp_path, daq))
    with Capture(daq, tmp_path / "candump.log") as cap:
        res = run(RunRequest(make_profile(SHORT_PROFILE, _short()), backend="can", station=st, rerun="off",
                             out_dir=tmp_path / "r"))  # fmt: skip
    assert res.outcome == "PASS", res.reason
    frames = cap.frames()
    sent = [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(res.out_dir / "bus.log")) if not m.is_rx]
    ours = [f for f in frames if f[0] in (CODEC.sync.frame_id, CODEC.cmd.frame_id, CODEC.rig_hb.frame_id)]
    assert ours == sent  # candump saw every frame the rig sent, in its order
    ticks = res.record["loop"]["ticks"]
    assert sum(1 for f in ours if f[0] == CODEC.sync.frame_id) == ticks
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(protocol.DBC_PATH)],
                             input=cap.path.read_text(), capture_output=True, text=True, timeout=600)  # fmt: skip
    assert decoded.returncode == 0, decoded.stderr
    assert decoded.stdout.count("VALVE_CMD(") == ticks + 1  # every tick's command, and the safe command after them
    assert decoded.stdout.count("SENSOR(") >= ticks and "enable: enabled" in decoded.stdout  # the DBC's value table
    u = read_signals(res.out_dir)["u_v"]
    first = CODEC.decode_cmd(next(d for i, d in ours if i == CODEC.cmd.frame_id))
    assert first["u_v"] == pytest.approx(u[0], abs=1e-4)


@pytest.mark.system(serial=True)
@needs_daq
@needs_can_utils
def test_cangen_floods_foreign_frames_which_the_rig_counts_and_ignores(tmp_path, daq):
    st = station_of(kernel_station(tmp_path, daq))
    gen = subprocess.Popen(["cangen", daq, "-I", "7FF", "-L", "8", "-D", "r", "-g", "1"], stderr=subprocess.PIPE)
    try:
        with can.Bus(interface="socketcan", channel=daq) as bus:
            bus.set_filters([{"can_id": 0x7FF, "can_mask": 0x7FF}])
            assert bus.recv(timeout=60) is not None, "cangen is not sending"
        res = run(RunRequest(make_profile(SHORT_PROFILE, _short()), backend="can", station=st, rerun="off",
                             out_dir=tmp_path / "r"))  # fmt: skip
    finally:
        gen.send_signal(signal.SIGINT)
        gen.wait(30)
    assert res.outcome == "PASS", res.reason
    counts = res.record["backend"]["counts"]
    assert counts["foreign_frames"] > 0 and counts["stale_ticks"] == 0, counts


# -- the bench utilities against the external emulator ------------------------------------------------------------


@pytest.mark.system(serial=True)
@needs_daq
def test_daq_ping_zero_and_jog_against_the_emulator_process(tmp_path, daq, capsys):
    assert main(["daq", "ping", "-i", "socketcan", "-c", daq]) == 0
    out = capsys.readouterr().out
    assert f"DAQ on socketcan/{daq}" in out and "valve    never enabled" in out and "stale 0" in out
    st = kernel_station(tmp_path, daq, "bench", start="{kind: settle, hold_s: 0.2, timeout_s: 60}")
    # the emulator's piston is where the last run left it (its plant moves only on SYNC): zero it against where a
    # ping finds it; settled, it reads within a hair of that
    assert main(["daq", "ping", "-i", "socketcan", "-c", daq, "--json"]) == 0
    x_m = json.loads(capsys.readouterr().out)["sensor"]["position_mm"] / 1e3
    assert main(["daq", "zero", "--station", str(st), "--position-m", f"{x_m:.6f}", "--hold-s", "0.2", "--timeout-s",
                 "60"]) == 0, capsys.readouterr().err  # fmt: skip
    capsys.readouterr()
    assert abs(station_of(st).zero.position_m) < 0.002
    assert main(["jog", "--station", str(st), "--to-m", "0.01", "--speed-mps", "0.05", "--out",
                 str(tmp_path / "jog")]) == 0  # fmt: skip
    rec = records.read_record(tmp_path / "jog")
    assert rec["outcome"] == "PASS" and rec["backend"]["sensor_offsets"]["position_m"] == station_of(st).zero.position_m


@pytest.mark.system(serial=True)
@needs_daq
@needs_can_utils
def test_check_backend_on_a_socketcan_channel_sends_only_the_safe_command(tmp_path, daq, capsys):
    # no station: a SocketCAN channel is a real plant, and nothing moves without --allow-motion
    with Capture(daq, tmp_path / "candump.log") as cap:
        status = main(["check", "backend", "can", "-i", "socketcan", "-c", daq])
    assert status == 0, capsys.readouterr().out
    cmds = [CODEC.decode_cmd(d) for i, d in cap.frames() if i == CODEC.cmd.frame_id]
    assert len(cmds) > 100 and {c["u_v"] for c in cmds} == {5.0}


# -- the link going down mid-run (last: it takes the channel down) ------------------------------------------------


@pytest.mark.system(serial=True)
def test_the_link_going_down_mid_run_ends_it_error_naming_the_interface(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("ip link set needs root")
    st = station_of(kernel_station(tmp_path, CHANNEL, "down"))
    done = threading.Event()

    def down_after_syncs(n: int) -> None:
        with can.Bus(interface="socketcan", channel=CHANNEL) as bus:
            bus.set_filters([{"can_id": CODEC.sync.frame_id, "can_mask": 0x7FF}])
            seen = 0
            while seen < n and not done.is_set():
                if bus.recv(timeout=1.0) is not None:
                    seen += 1
        subprocess.run(["ip", "link", "set", CHANNEL, "down"], check=True)

    watcher = threading.Thread(target=down_after_syncs, args=(300,), daemon=True)
    watcher.start()
    try:
        res = run(RunRequest(make_profile(SHORT_PROFILE, _short(20.0)), backend="can", station=st,
                             backend_options={"emulator": True}, rerun="off", out_dir=tmp_path / "r"))  # fmt: skip
    finally:
        done.set()
        watcher.join(60)
        subprocess.run(["ip", "link", "set", CHANNEL, "up"], check=True)
    assert res.outcome == "ERROR" and f"socketcan/{CHANNEL}" in res.reason, res.reason
    rec = records.read_record(tmp_path / "r")
    rows = rec["loop"]["ticks"]
    assert rows >= 300 and len(read_signals(tmp_path / "r")["tick"]) == rows  # the record complete to the last tick
    assert rec["safe_stop"]["command_v"] == 5.0 and rec["safe_stop"]["sent"] is False  # tried; the link was down
    assert any("disarm failed" in e["message"] or "closing the backend failed" in e["message"] for e in rec["events"])
    assert (tmp_path / "r" / "bus.log").is_file() and "bus.log" in rec["artifacts"]
    assert REPO.is_dir()
