"""The CAN path on python-can's in-process virtual bus: protocol, emulator, faults, bus.log, replay.

A test against a real SocketCAN channel runs only when RIG_TEST_CAN_CHANNEL names one (e.g. vcan0).
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys

import can
import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import RT_MARGINS, SHORT_PROFILE, make_profile, read_signals, rig

from rig.core.errors import BackendIOError, InputError
from rig.drivers import backend_class, backend_names
from rig.drivers.can import protocol
from rig.drivers.can.backend import CANBackend
from rig.drivers.can.emulator import DaqEmulator, parse_faults
from rig.plant.params import PlantParams
from rig.profile.stations import station_of
from rig.run.plan import RunRequest
from rig.run.supervisor import run

_ch = itertools.count()
ONE_S = ["duration_s=1.5", "metrics.window_s=0.5"]


def can_run(tmp_path, name="r", faults=(), overrides=ONE_S, controller="baseline", realtime=False, seed=3, **kw):
    opts = {"interface": "virtual", "channel": f"t-{next(_ch)}", "emulator": True, "faults": list(faults), **kw}
    prof = make_profile(SHORT_PROFILE, overrides)
    return run(
        RunRequest(
            prof,
            controller=controller,
            backend="can",
            seed=seed,
            out_dir=tmp_path / name,
            backend_options=opts,
            realtime=realtime,
            announce=lambda m: None,
        )
    )


# -- protocol ---------------------------------------------------------------------------------------------------


def test_dbc_round_trips_every_signal_at_its_limits():
    db = protocol.database()
    for msg in db.messages:
        for sig in msg.signals:
            for value in (sig.minimum, sig.maximum, 0 if sig.minimum <= 0 <= sig.maximum else sig.minimum):
                values = {s.name: (s.minimum if s.minimum is not None and s.minimum > 0 else 0) for s in msg.signals}
                values[sig.name] = value
                got = msg.decode(msg.encode(values), decode_choices=False)
                assert got[sig.name] == pytest.approx(value, abs=sig.scale / 2), (msg.name, sig.name)


def test_codec_round_trips_measurements_and_commands():
    c = protocol.Codec.load()
    d = c.decode_sensor(bytes(c.sensor_msg(-0.090075, 462650.0, 498100.0, 19).data))
    assert (d["position_mm"], d["pa_kpa"], d["pb_kpa"], d["counter"]) == pytest.approx((-90.075, 462.65, 498.1, 3))
    assert d["checksum_ok"]
    assert not c.decode_sensor(bytes(c.sensor_msg(0.0, 1e5, 1e5, 0, corrupt=True).data))["checksum_ok"]
    for u in (0.0, 4.9999, 5.0, 5.31, 10.0, 12.0, -1.0):
        q = c.decode_cmd(bytes(c.cmd_msg(u, 3).data))
        assert q["checksum_ok"] and q["u_v"] == pytest.approx(min(10, max(0, u)), abs=1e-4)


def test_bus_load_is_computed_from_the_dbc_and_refused_over_60_percent(tmp_path):
    load, per = protocol.bus_load(1_000_000)
    assert 0.30 < load < 0.40 and per["SENSOR"] == 135_000  # 8-byte frame, worst-case stuffing
    with pytest.raises(InputError, match=r"bus load 67% of 500 kbit/s exceeds 60%"):
        can_run(tmp_path, bitrate=500_000)


def test_staleness_comes_from_the_dbc_cycle_time():
    assert protocol.staleness_ticks(1e-3) == 3


# -- emulator -----------------------------------------------------------------------------------------------------


def _emu(faults=()):
    return DaqEmulator(
        {"interface": "virtual", "channel": "unused"}, PlantParams(), 1e-3, 100, 1, -0.05, parse_faults(list(faults))
    )


def test_emulator_watchdog_centres_the_valve_after_10_ms_without_commands():
    e = _emu()
    c = e.codec
    e.handle(c.sync_msg(0))
    e.handle(c.cmd_msg(7.0, 1))
    assert e.u_v == pytest.approx(7.0)
    for k in range(1, 12):
        out = e.handle(c.sync_msg(k))
    d = c.decode_sensor(bytes(out[0].data))
    assert e.u_v == 5.0 and d["status_watchdog"] == 1 and e.watchdog_trips == 1
    e.handle(c.cmd_msg(6.0, 2))
    assert c.decode_sensor(bytes(e.handle(c.sync_msg(12))[0].data))["status_watchdog"] == 0
    e.stop()


def test_emulator_rejects_bad_command_checksums():
    e = _emu()
    e.handle(e.codec.sync_msg(0))
    bad = e.codec.cmd_msg(9.0, 1)
    bad.data[7] ^= 0xFF
    e.handle(bad)
    assert e.u_v == 5.0 and e.rx_errors == 1
    e.stop()


def test_emulator_counts_command_counter_jumps():
    e = _emu()
    c = e.codec
    e.handle(c.sync_msg(0))
    for ctr in (1, 2, 3, 7, 8):
        e.handle(c.cmd_msg(5.5, ctr))
    assert e.cmd_counter_jumps == 1 and e.u_v == pytest.approx(5.5)
    e.stop()


def test_fault_specs_are_validated():
    assert parse_faults(["drop@10:3", "silence@5"])[0].n == 3
    with pytest.raises(InputError, match="KIND@TICK"):
        parse_faults(["explode@3"])


# -- closed loop over the bus --------------------------------------------------------------------------------------


def test_can_closed_loop_matches_the_sim_backend(tmp_path):
    overrides = ["duration_s=3", "metrics.window_s=1"]
    c = can_run(tmp_path, "can", overrides=overrides)
    s = run(RunRequest(make_profile(SHORT_PROFILE, overrides), controller="baseline", seed=3, out_dir=tmp_path / "sim"))
    assert c.outcome == s.outcome == "PASS"
    mc, ms = c.record["metrics"], s.record["metrics"]
    # the frames quantise the command to 0.2 mV: the trajectories part by a quantisation step now and then
    assert mc["s1rms_mm"] == pytest.approx(ms["s1rms_mm"], rel=0.02)
    assert mc["s1m_mm"] == pytest.approx(ms["s1m_mm"], abs=0.2)
    sc, ss = read_signals(c.out_dir), read_signals(s.out_dir)
    np.testing.assert_allclose(sc["y_x_m"][:50], ss["y_x_m"][:50], atol=5e-7)  # frame resolution 1 µm
    counts = c.record["backend"]["counts"]
    assert counts["stale_ticks"] == counts["counter_jumps"] == counts["checksum_failures"] == 0


@pytest.mark.system
def test_bus_log_is_read_back_frame_for_frame_and_decoded(tmp_path):
    res = can_run(tmp_path)
    log = res.out_dir / "bus.log"
    msgs = list(can.LogReader(str(log)))
    counts = res.record["backend"]["counts"]
    assert len(msgs) == counts["frames_tx"] + counts["frames_rx"] + 1  # + the heartbeat awaited at open
    assert "bus.log" in res.record["artifacts"]
    db = protocol.database()
    names = {db.get_message_by_frame_id(m.arbitration_id).name for m in msgs}
    assert {"SYNC", "SENSOR", "VALVE_CMD", "RIG_HEARTBEAT", "DAQ_HEARTBEAT"} <= names
    sensor = [db.decode_message(m.arbitration_id, m.data) for m in msgs if m.arbitration_id == 0x100]
    sig = read_signals(res.out_dir)
    np.testing.assert_allclose([d["position_mm"] / 1e3 for d in sensor], sig["y_x_m"], atol=1e-9)
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", str(protocol.DBC_PATH)],
        input=log.read_text(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0 and out.stdout.count("SENSOR(") == len(sensor)


@pytest.mark.parametrize(
    "fault, outcome, words",
    [
        ("drop@500:2", "PASS", None),
        ("drop@500:3", "ERROR", "stale sensor data: no fresh SENSOR frame (0x100)"),
        ("delay@500:2", "ERROR", "stale sensor data"),
        ("silence@500", "ERROR", "stale sensor data"),
        ("counter@500", "PASS", None),
        ("checksum@500", "PASS", None),
        ("nocmd@500", "ERROR", "DAQ watchdog"),
        ("stuck@500", "FAIL", "s1rms_mm"),
    ],
)
def test_each_injected_fault_ends_in_its_documented_outcome(tmp_path, fault, outcome, words):
    over = ONE_S + ["criteria.s1rms_mm.max=3"]
    res = can_run(tmp_path, faults=[fault], overrides=over)
    assert res.outcome == outcome, res.reason
    if words:
        assert words in res.reason
    rec = json.loads((res.out_dir / "record.json").read_text())
    counts = rec["backend"]["counts"]
    kind = fault.split("@")[0]
    if kind == "checksum":
        assert counts["checksum_failures"] == 1 and counts["stale_ticks"] == 1
    if kind == "counter":
        assert counts["counter_jumps"] == 2 and counts["stale_ticks"] == 1
    if kind == "drop" and outcome == "PASS":
        assert counts["stale_ticks"] == 2
    # complete up to the fault: signals, and a bus.log that ends with the safe command
    rows = rec["loop"]["ticks"]
    assert len(read_signals(res.out_dir)["tick"]) == rows >= 500
    msgs = list(can.LogReader(str(res.out_dir / "bus.log")))
    cmds = [m for m in msgs if m.arbitration_id == 0x200]
    assert protocol.Codec.load().decode_cmd(bytes(cmds[-1].data))["u_v"] == 5.0


def test_send_failures_become_rig_errors_naming_the_channel(tmp_path, monkeypatch):
    from rig.drivers.can.backend import CANBackend

    real = CANBackend._send

    def flaky(self, msg, *io_slot):
        if self._tick == 300 and msg.arbitration_id == 0x200 and self.state == "armed":
            raise BackendIOError(f"{self.where}: send of frame 0x200 failed: simulated")
        real(self, msg, *io_slot)

    monkeypatch.setattr(CANBackend, "_send", flaky)
    res = can_run(tmp_path)
    assert res.outcome == "ERROR" and "virtual/t-" in res.reason and "0x200" in res.reason


def test_python_can_errors_are_wrapped(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise can.CanOperationError("device gone")

    from rig.drivers.can.backend import CANBackend

    orig = CANBackend._open_bus

    def open_then_break(self):
        bus = orig(self)
        monkeypatch.setattr(bus, "send", boom)
        return bus

    monkeypatch.setattr(CANBackend, "_open_bus", open_then_break)
    res = can_run(tmp_path)
    assert res.outcome == "ERROR" and "device gone" in res.reason and "virtual/t-" in res.reason


def test_no_daq_is_a_clear_error(tmp_path):
    prof = make_profile(SHORT_PROFILE, ONE_S)
    res = run(
        RunRequest(
            prof,
            backend="can",
            out_dir=tmp_path / "r",
            backend_options={"interface": "virtual", "channel": "nobody-home"},
        )
    )
    assert res.outcome == "ERROR" and "no DAQ heartbeat" in res.reason


# -- the backend's name: can; socketcan (its name before 0.2) an alias that keeps working ----------------------------


def test_socketcan_names_the_can_backend_in_a_profile_a_station_file_and_rig_list(tmp_path):
    assert backend_class("socketcan") is backend_class("can") is CANBackend
    assert "can" in backend_names() and "socketcan" not in backend_names()  # `rig check backend all`: once
    prof = make_profile(
        SHORT_PROFILE,
        [
            *ONE_S,
            "backend.name=socketcan",
            "backend.interface=virtual",
            "backend.channel=alias-0",
            "backend.emulator=true",
        ],
    )
    res = run(RunRequest(prof, controller="baseline", out_dir=tmp_path / "r", announce=lambda m: None))
    assert res.outcome == "PASS", res.reason
    assert res.record["backend"]["name"] == "can"  # the record names the backend that ran, however it was asked for
    station = tmp_path / "old.yaml"
    station.write_text("backend: {name: socketcan, interface: virtual, channel: alias-1, emulator: true}\n")
    r = rig("validate", station)
    assert r.returncode == 0 and ": station, backend socketcan on virtual/alias-1, emulator" in r.stdout, r.stderr
    listed = rig("list").stdout
    assert "  socketcan  alias of can  [built-in: rig.drivers.can.backend:CANBackend]" in listed
    assert "  can        the CAN DAQ through any python-can interface" in listed


# -- replay -----------------------------------------------------------------------------------------------------------


def _replay(prof, log, out_dir, **options):
    """The replay of bus log ``log`` by ARNNC with ``prof``, in this process (``options``: more backend options)."""
    return run(RunRequest(prof, controller="arnnc", backend="replay", out_dir=out_dir,
                          backend_options={"log": str(log), **options}))  # fmt: skip


def test_replay_reproduces_every_recorded_command(tmp_path):
    src = can_run(tmp_path, "src", controller="arnnc", overrides=["duration_s=2", "metrics.window_s=1"])
    prof = make_profile(SHORT_PROFILE, ["duration_s=2", "metrics.window_s=1"])
    rep = _replay(prof, src.out_dir / "bus.log", tmp_path / "rep")
    r = rep.record["replay"]
    assert r["ticks_compared"] == 2001 and r["mismatches"] == 0 and r["max_abs_du_v"] == 0.0
    a, b = read_signals(src.out_dir), read_signals(rep.out_dir)
    assert np.array_equal(a["u_v"], b["u_v"])
    changed = make_profile(SHORT_PROFILE, ["duration_s=2", "metrics.window_s=1", "controller.params.arnnc.k3_per_s=90"])
    rep2 = _replay(changed, src.out_dir / "bus.log", tmp_path / "rep2")
    assert rep2.record["replay"]["mismatches"] > 1000 and rep2.record["replay"]["max_abs_du_v"] > 1e-3


def test_rig_replay_cli_from_a_run_directory(tmp_path):
    src = can_run(tmp_path, "src")
    out = rig("replay", str(src.out_dir), "--out", str(tmp_path / "r"), "--json", timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["replay"]["mismatches"] == 0


@pytest.mark.parametrize(
    "content, words",
    [
        ("", "no SYNC frames"),
        ("(1.0) can0 080#00\n(1.0005) can0 200#0000000000000000\n", "no DAQ frames"),
        ("(1.0) can0 080#00\nthis is not candump\n", "corrupt or truncated"),
    ],
)
def test_bad_logs_are_exit_2_with_one_line(tmp_path, content, words):
    log = tmp_path / "x.log"
    log.write_text(content)
    prof = tmp_path / "p.yaml"
    prof.write_text(SHORT_PROFILE)
    out = rig("replay", str(log), "--profile", str(prof), "--controller", "baseline", timeout=120)
    assert out.returncode == 2 and words in out.stderr and len(out.stderr.strip().splitlines()) == 1


# -- real time and real channels ------------------------------------------------------------------------------------


@pytest.mark.system(serial=True)
def test_realtime_over_the_virtual_bus(tmp_path):
    # the emulator in this process stands in for a DAQ with a CPU of its own, which a real bench has: a loaded machine
    # stalls its thread past the 0.6 ms a tick waits (stale data, ERROR), which is no verdict on the CAN path; with
    # room for that the run must PASS, on any machine
    res = can_run(
        tmp_path,
        realtime=True,
        overrides=["duration_s=1", "metrics.window_s=0.5", *RT_MARGINS],
        sensor_timeout_s=10,
    )
    loop = res.record["loop"]
    assert res.outcome == "PASS", (res.reason, loop)
    assert loop["ticks"] + loop["missed"] == 1001
    assert loop["work_p50_us"] < 2000  # a sanity bound only; the figures come from rig bench --can
    # the I/O instants of every tick: SYNC out, then its SENSOR answer (the bus's timestamp), then the command
    t = pq.read_table(res.out_dir / "timing.parquet").to_pydict()
    sync, rx, tx = (np.array(t[n]) for n in ("sync_tx_us", "sensor_rx_us", "cmd_tx_us"))
    fresh = np.isfinite(rx)
    assert np.isfinite(sync).all() and np.isfinite(tx).all() and fresh.sum() >= loop["ticks"] - res.record[
        "backend"]["counts"]["stale_ticks"]  # fmt: skip
    assert (sync >= 0).all() and (tx[fresh] > sync[fresh]).all()
    io = res.record["timing"]["io"]
    assert res.record["backend"]["sensor_rx_clock"].startswith("bus timestamp")
    # SYNC goes out first thing in a tick: its period is the loop's, whatever the load (the median, not the tail)
    assert 900 < io["sync_period_us"]["p50"] < 1100, io
    assert io["sync_to_sensor_us"]["p50"] > 0 and io["sample_to_actuation_us"]["n"] == fresh.sum()


@pytest.mark.kernel_can
@pytest.mark.skipif(not os.environ.get("RIG_TEST_CAN_CHANNEL"), reason="set RIG_TEST_CAN_CHANNEL=vcan0 to run")
def test_socketcan_channel_with_the_emulator(tmp_path):
    ch = os.environ["RIG_TEST_CAN_CHANNEL"]
    prof = make_profile(SHORT_PROFILE, ONE_S)
    # a SocketCAN channel may carry a real DAQ: lockstep only on a station that declares its plant simulated
    st = tmp_path / "st.yaml"
    st.write_text(f"name: kernel\nsimulated_plant: true\nbackend: {{interface: socketcan, channel: {ch}}}\n")
    res = run(
        RunRequest(
            prof,
            backend="can",
            out_dir=tmp_path / "r",
            backend_options={"emulator": True},
            station=station_of(st),
            rerun="off",  # the recording is not what this checks (its sender costs minutes under emulation)
        )
    )
    assert res.outcome == "PASS", res.reason
    assert res.record["backend"]["interface"] == "socketcan" and res.record["bench"]["plant"] == "simulated"


# -- CAN options: checked before anything opens or any run directory exists (issue 12 item 7) --------------------


@pytest.mark.parametrize(
    "options, words",
    [
        ({"bitrate": 0}, "-b/--bitrate (backend.bitrate): expected a whole number of bit/s > 0, got 0"),
        ({"bitrate": 1.5}, "expected a whole number of bit/s > 0, got 1.5"),
        ({"bitrate": "fast"}, "expected a whole number of bit/s > 0, got 'fast'"),
        ({"bitrate": [1]}, "got [1]"),
        ({"sensor_timeout_s": "a"}, "backend.sensor_timeout_s: expected seconds > 0"),
        ({"sensor_timeout_s": -1}, "backend.sensor_timeout_s: expected seconds > 0"),
        ({"sensor_timeout_s": 0}, "backend.sensor_timeout_s: expected seconds > 0"),
        ({"channel": ["x"]}, "-c/--channel (backend.channel): expected a name"),
        ({"config": "/nonexistent.ini"}, "--can-config /nonexistent.ini: no such file"),
        ({"config": 5}, "--can-config (backend.config): expected a file name"),
        (
            {"emulator": "no"},
            "backend.emulator: expected true (in the rig's process), process (a process of its own) or false",
        ),
        ({"bus_log": "bus.txt"}, "--bus-log (backend.bus_log): expected one of bus.log (candump -L (can-utils))"),
        ({"bus_log": "../bus.log"}, "expected one of bus.log"),
    ],
)
def test_bad_can_options_are_input_errors_before_a_run_directory(tmp_path, options, words):
    with pytest.raises(InputError) as e:
        can_run(tmp_path, **options)
    assert words in str(e.value)
    assert not (tmp_path / "r").exists()


def test_a_context_the_config_file_does_not_hold_is_refused(tmp_path):
    ini = tmp_path / "can.ini"
    ini.write_text("[bench]\ninterface = virtual\nchannel = from-ini\n")
    with pytest.raises(InputError, match=r"--can-context lab: no \[lab\] section in .*can.ini; its sections: bench"):
        can_run(tmp_path, config=str(ini), context="lab")
    ini.write_text("not an ini file\n")
    with pytest.raises(InputError, match="not a python-can config file"):
        can_run(tmp_path, config=str(ini))


def test_a_bus_that_fails_to_open_releases_the_emulator_and_its_bus(tmp_path, monkeypatch, caplog):
    import gc
    import logging

    from rig.core.errors import BackendUnavailableError
    from rig.drivers.can.backend import CANBackend

    seen = {}

    def refuse(self):
        seen["backend"] = self
        raise BackendUnavailableError(f"{self.where}: cannot open the bus: simulated")

    monkeypatch.setattr(CANBackend, "_open_bus", refuse)
    caplog.set_level(logging.WARNING, logger="can")
    res = can_run(tmp_path)
    assert res.outcome == "ERROR" and "simulated" in res.reason
    b = seen["backend"]
    assert b.emulator.bus is None and not b.emulator._thread.is_alive()  # stopped, not left running on its bus
    gc.collect()
    assert "not properly shut down" not in caplog.text


# -- bus.log: simulated time base, formats by extension, value tables (issue 12 item 9, issue 13 item 5) ---------


def test_lockstep_stamps_stay_apart_at_the_logs_microsecond_resolution():
    """candump -L writes 6 decimals: stamps 1 µs apart must print 1 µs apart whatever the start time."""
    from decimal import Decimal

    from rig.drivers.can.backend import CANBackend

    b = CANBackend({"interface": "virtual", "channel": "stamps"}, 1e-3, 10)
    for t0 in 1.797e9 + np.random.default_rng(0).random(300) * 1e5:
        b._t0_wall, b._t0_us = t0, int(t0 * 1e6)
        printed = []
        for tick in range(-1, 4):
            b._tick, b._seq = tick, 0
            printed += [Decimal(f"{b._stamp(can.Message()).timestamp:f}") for _ in range(4)]
        assert all(y > x for x, y in zip(printed, printed[1:], strict=False)), t0


def test_a_lockstep_bus_log_is_in_simulated_time_and_spans_the_run(tmp_path):
    res = can_run(tmp_path, overrides=["duration_s=2", "metrics.window_s=1"])
    msgs = list(can.LogReader(str(res.out_dir / "bus.log")))
    stamps = [m.timestamp for m in msgs]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False)), "every frame in order, none held back"
    sync = np.array([m.timestamp for m in msgs if m.arbitration_id == 0x080])
    assert len(sync) == 2001
    np.testing.assert_allclose(np.diff(sync), 1e-3, atol=1e-6)  # one tick apart from the first SYNC on
    assert sync[-1] - sync[0] == pytest.approx(2.0, abs=1e-6)
    assert msgs[0].arbitration_id == 0x301 and msgs[0].timestamp < sync[0]  # the heartbeat awaited before tick 0


@pytest.mark.parametrize("name", ["bus.asc", "bus.blf", "bus.mf4"])
def test_the_bus_log_format_follows_its_extension_and_replays(tmp_path, name):
    src = can_run(tmp_path, "src", controller="arc", overrides=["duration_s=1", "metrics.window_s=0.5"], bus_log=name)
    assert (src.out_dir / name).exists() and not (src.out_dir / "bus.log").exists()
    assert name in src.record["artifacts"] and src.record["backend"]["bus_log"] == name
    assert len([m for m in can.LogReader(str(src.out_dir / name)) if m.arbitration_id == 0x080]) == 1001
    out = rig("replay", str(src.out_dir), "--out", str(tmp_path / "rep"), "--rerun", "off", timeout=300)
    assert out.returncode == 0, out.stderr
    rec = json.loads((tmp_path / "rep" / "record.json").read_text())
    assert rec["replay"]["ticks_compared"] == 1001 and rec["replay"]["mismatches"] == 0
    assert not (tmp_path / "rep" / "run.rrd").exists()  # --rerun off, as for rig run


def test_the_dbc_names_the_heartbeat_states():
    db = protocol.database()
    hb = db.get_message_by_name("DAQ_HEARTBEAT")
    d = hb.decode(hb.encode({"state": 2, "counter": 0, "watchdog_trips": 0, "rx_errors": 0}))
    assert d["state"] == "watchdog_tripped"
    assert db.get_message_by_name("RIG_HEARTBEAT").signals[0].choices[2] == "armed"


# -- replay as a gate (issue 12 item 8) -------------------------------------------------------------------------------


def _replay_cli(*args, timeout=300):
    return rig("replay", *map(str, args), timeout=timeout)


@pytest.fixture(scope="module")
def arnnc_can_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("src")
    return can_run(tmp, "src", controller="arnnc", overrides=["duration_s=1.5", "metrics.window_s=0.5"])


@pytest.mark.parametrize(
    "args, status, words",
    [
        ([], 0, "PASS"),
        (
            ["--set", "controller.params.arnnc.k3_per_s=90"],
            1,
            "commands differ from the recorded ones by more than 0 V",
        ),
        (["--controller", "arc"], 1, "commands differ from the recorded ones"),
        (["--controller", "arc", "--tolerance-v", "10"], 0, "PASS"),
    ],
)
def test_a_replay_that_does_not_reproduce_the_commands_fails(tmp_path, arnnc_can_run, args, status, words):
    out = _replay_cli(arnnc_can_run.out_dir, "--out", tmp_path / "rep", "--rerun", "off", *args)
    assert out.returncode == status, out.stdout + out.stderr
    assert words in out.stdout.splitlines()[0]
    rec = json.loads((tmp_path / "rep" / "record.json").read_text())
    gate = [m for m in rec["measurements"] if m["name"] == "replay_mismatches"]
    assert gate and gate[0]["value"] == rec["replay"]["mismatches"] and gate[0]["max"] == 0


def test_rig_replay_writes_junit_with_the_gate_as_a_case(tmp_path, arnnc_can_run):
    from junitparser import Failure, JUnitXml

    args = ["--out", tmp_path / "rep", "--rerun", "off", "--junit", tmp_path / "replay.xml"]
    out = _replay_cli(arnnc_can_run.out_dir, *args, "--set", "controller.params.arnnc.k3_per_s=90")
    assert out.returncode == 1, out.stdout + out.stderr
    (suite,) = list(JUnitXml.fromfile(str(tmp_path / "replay.xml")))
    cases = {c.name: c for c in suite}
    assert suite.name == "rig.replay" and "arnnc.replay_mismatches" in cases
    assert isinstance(cases["arnnc.replay_mismatches"].result[0], Failure)


def test_a_log_without_recorded_commands_cannot_pass(tmp_path, arnnc_can_run):
    log = tmp_path / "daq_only.log"
    lines = (arnnc_can_run.out_dir / "bus.log").read_text().splitlines(keepends=True)
    log.write_text("".join(ln for ln in lines if " 200#" not in ln))
    prof = tmp_path / "p.yaml"
    prof.write_text(SHORT_PROFILE)
    out = _replay_cli(log, "--profile", prof, "--controller", "arnnc", "--set", "duration_s=1.5", "--set",
                      "metrics.window_s=0.5", "--out", tmp_path / "rep", "--rerun", "off")  # fmt: skip
    assert out.returncode == 1 and "no recorded VALVE_CMD frame" in out.stdout


def _edit_log(src, tmp_path, edit):
    lines = (src / "bus.log").read_text().splitlines(keepends=True)
    log = tmp_path / "edited.log"
    log.write_text("".join(edit(lines)))
    return log


def _sync_index(lines, counter):
    return next(i for i, ln in enumerate(lines) if f" 080#{counter:02X} " in ln)


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda ls: ls[: _sync_index(ls, 200)], "holds 200 ticks (0.199 s), the profile needs 1501"),
        (
            lambda ls: ls[:600] + [ls[_sync_index(ls, 5)]] + ls[600:],
            "SYNC counter jumps from",
        ),
        (
            lambda ls: ls[: _sync_index(ls, 100) + 3] + [ls[_sync_index(ls, 100)]] + ls[_sync_index(ls, 100) + 3 :],
            "SYNC counter 100 repeats after tick 100",
        ),
        (
            lambda ls: [ln for ln in ls if not any(f" 080#{c:02X} " in ln for c in (40, 41))],
            "SYNC counter jumps from 39 to 42 after tick 39: 2 ticks missing",
        ),
        (lambda ls: ls[:300] + ["(1.0) x 080#0102 T\n"] + ls[300:], "a SYNC (0x080) with 2 data bytes"),
        (  # ticks 50-59 twice: it said "246 ticks missing" (issue 19 item 11)
            lambda ls: ls[: _sync_index(ls, 60)] + ls[_sync_index(ls, 50) :],
            "SYNC counter goes back from 59 to 50 after tick 59: a repeated or reordered block",
        ),
    ],
    ids=["fewer-ticks", "foreign-sync", "repeated-sync", "tick-gap", "foreign-dlc", "repeated-block"],
)
def test_a_log_the_replay_cannot_follow_is_exit_2_before_any_run_directory(tmp_path, arnnc_can_run, edit, words):
    log = _edit_log(arnnc_can_run.out_dir, tmp_path, edit)
    prof = tmp_path / "p.yaml"
    prof.write_text(SHORT_PROFILE)
    out = _replay_cli(log, "--profile", prof, "--controller", "arnnc", "--set", "duration_s=1.5", "--set",
                      "metrics.window_s=0.5", "--out", tmp_path / "rep")  # fmt: skip
    assert out.returncode == 2, out.stdout + out.stderr
    assert words in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "rep").exists()


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\x00binary", bytes(range(256)) * 8])
def test_error_lines_name_no_python_exception(tmp_path, content):
    import re

    log = tmp_path / "x.log"
    log.write_bytes(content)
    prof = tmp_path / "p.yaml"
    prof.write_text(SHORT_PROFILE)
    out = _replay_cli(log, "--profile", prof, "--controller", "baseline", timeout=120)
    assert out.returncode == 2 and "not text" in out.stderr
    assert not re.search(r"\b\w+(Error|Exception)\b", out.stderr), out.stderr


# -- replay onto a named channel (issue 13 item 6) ------------------------------------------------------------------


def test_replay_onto_a_named_channel_is_seen_by_a_listener(tmp_path, arnnc_can_run):
    ch = f"replay-named-{next(_ch)}"
    listener = can.Bus(interface="virtual", channel=ch)  # what candump on the channel would be
    try:
        rep = run(
            RunRequest(
                make_profile(SHORT_PROFILE, ["duration_s=1.5", "metrics.window_s=0.5"]),
                controller="arnnc",
                backend="replay",
                out_dir=tmp_path / "rep",
                backend_options={"log": str(arnnc_can_run.out_dir / "bus.log"), "interface": "virtual", "channel": ch},
                rerun="off",
            )
        )
        seen = []
        while (m := listener.recv(timeout=0.0)) is not None:
            seen.append(m.arbitration_id)
    finally:
        listener.shutdown()
    assert rep.outcome == "PASS", rep.reason
    assert rep.record["replay"]["mismatches"] == 0 and rep.record["replay"]["channel"] == f"virtual/{ch}"
    assert seen.count(0x080) == seen.count(0x100) == seen.count(0x200) - 1 == 1501  # + the safe command


def test_the_emulator_heartbeats_while_other_frames_keep_arriving():
    """Between runs a DAQ says it is there every 100 ms, whatever else is on the bus: a waiting rig's own heartbeat,
    foreign traffic (cangen). The emulator once counted any frame as SYNC traffic and fell silent."""
    import time

    ch = f"emu-hb-{next(_ch)}"
    emu = DaqEmulator({"interface": "virtual", "channel": ch}, PlantParams(), 1e-3, 100, 1, -0.05)
    emu.start()
    bus = can.Bus(interface="virtual", channel=ch)
    codec = protocol.Codec.load()
    heartbeats, foreign = 0, 0
    try:
        end = time.monotonic() + 5.0
        while heartbeats < 3 and time.monotonic() < end:
            bus.send(can.Message(arbitration_id=0x7FF, data=b"\x00" * 8, is_extended_id=False))  # every ~5 ms
            foreign += 1
            while (m := bus.recv(timeout=0.005)) is not None:
                heartbeats += m.arbitration_id == codec.daq_hb.frame_id
    finally:
        bus.shutdown()
        emu.stop()
    assert heartbeats >= 3, f"{heartbeats} DAQ heartbeats in 5 s while {foreign} foreign frames arrived"


def test_replay_refuses_a_channel_with_a_live_daq_on_it(tmp_path, arnnc_can_run):
    ch = f"replay-live-{next(_ch)}"
    emu = DaqEmulator({"interface": "virtual", "channel": ch}, PlantParams(), 1e-3, 100, 1, -0.05)
    emu.start()
    try:
        rep = run(
            RunRequest(
                make_profile(SHORT_PROFILE, ["duration_s=1.5", "metrics.window_s=0.5"]),
                controller="arnnc",
                backend="replay",
                out_dir=tmp_path / "rep",
                backend_options={"log": str(arnnc_can_run.out_dir / "bus.log"), "interface": "virtual", "channel": ch},
                rerun="off",
            )
        )
    finally:
        emu.stop()
    assert rep.outcome == "ERROR" and "a live DAQ is on this channel" in rep.reason
    assert rep.record["backend"]["counts"]["frames_tx"] == 0  # not one SYNC or command went out


@pytest.mark.kernel_can
@pytest.mark.skipif(not os.environ.get("RIG_TEST_CAN_CHANNEL"), reason="set RIG_TEST_CAN_CHANNEL=vcan0 to run")
def test_replay_onto_a_socketcan_channel(tmp_path, arnnc_can_run, capsys):
    from rig.cli import main

    ch = os.environ["RIG_TEST_CAN_CHANNEL"]
    # candump's way: read while the replay goes. A kernel socket that is read only afterwards holds what its
    # receive buffer holds (~277 frames at Linux's default 212 kB) and drops the rest silently
    # (the listener's buffer enlarged as the rig's are: in a busy guest its notifier thread can fall more than the
    # default's ~277 frames behind the replay for a moment, and what is counted here is what the replay put out)
    listener = protocol.open_bus({"interface": "socketcan", "channel": ch})
    reader = can.BufferedReader()
    notifier = can.Notifier(listener, [reader])
    try:
        # in this process (a rig process of its own would spend a minute of an emulated CPU on its imports)
        status = main(["replay", str(arnnc_can_run.out_dir), "-i", "socketcan", "-c", ch, "--out",
                       str(tmp_path / "rep"), "--rerun", "off"])  # fmt: skip
        notifier.stop()
        seen = []
        while (m := reader.get_message(0.0)) is not None:
            seen.append(m.arbitration_id)
        while (m := listener.recv(timeout=0.0)) is not None:  # what came after the notifier's last read
            seen.append(m.arbitration_id)
    finally:
        notifier.stop()
        listener.shutdown()
    assert status == 0, capsys.readouterr()
    rec = json.loads((tmp_path / "rep" / "record.json").read_text())
    assert rec["backend"]["interface"] == "socketcan" and rec["replay"]["mismatches"] == 0
    assert seen.count(0x100) == 1501


def test_a_replay_does_not_depend_on_how_long_the_process_is_descheduled(tmp_path, arnnc_can_run):
    """Under load, a stall of the replaying process longer than the sensor timeout (0.25 s in lockstep) made the
    tick stale although its frames were queued already: the same directory replayed FAIL "626 of 2001 commands
    differ" once and 0 mismatches the next time. A timeout shorter than any receive stands for that stall here."""
    prof = make_profile(SHORT_PROFILE, ["duration_s=1.5", "metrics.window_s=0.5"])
    rep = _replay(prof, arnnc_can_run.out_dir / "bus.log", tmp_path / "rep", sensor_timeout_s=1e-9)
    assert rep.record["outcome"] == "PASS", rep.record["outcome_reason"]
    assert rep.record["replay"]["mismatches"] == 0 and rep.record["backend"]["counts"]["stale_ticks"] == 0
