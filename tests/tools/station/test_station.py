"""The bench, end to end, on the emulator: where a plant is real, arming, suites and batches on a station, the
declared start, rig check backend on real hardware, rig daq ping / zero, rig jog and the live readout.

A *real* plant here is the emulator on python-can's virtual bus behind a station that declares
``simulated_plant: false``: the rig then treats it exactly as a cylinder on can0 (real time required, arming), and
the test can read every frame it sends. A plant *outside the run* is a DaqEmulator the test starts on a virtual
channel in its own process (the rig's backend then has no emulator of its own), as ``rig daq-emulator`` is on vcan0.
"""

from __future__ import annotations

import itertools
import json
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np
import pytest
from helpers import (
    MAIN_EACH,
    REPO,
    RIG,
    RT_MARGIN_ARGS,
    SHORT_PROFILE,
    make_profile,
    on_readonly_dir,
    read_signals,
    rig,
    rig_env,
    shared_buffers,
)

import rig.tools.station as station_package
from rig.cli import main
from rig.core.errors import InputError
from rig.drivers.can import protocol
from rig.drivers.can.emulator import DaqEmulator
from rig.plant.params import PlantParams
from rig.profile.stations import station_of
from rig.record import files as records
from rig.run.plan import RunRequest, plan_run
from rig.run.supervisor import run

_ch = itertools.count()
#: the station tests' subject is the bench path, not the timing: they declare a timing budget this (loaded) machine
#: meets (the safety limits stay the defaults, which the arming text shows)
SHORT_SETS = ["--set", "duration_s=1", "--set", "metrics.window_s=0.5", "--set", "timing_budget.late_max_us=100000",
              "--set", "timing_budget.missed_ticks=100"]  # fmt: skip
#: a real plant on a machine that is not fit for one (SCHED_FIFO refused, a kernel that is not preemptible: most CI
#: machines and VMs) is refused without it; that refusal is test_platform.py's subject
UNFIT = ["--allow-unfit-platform"]


def _channel(stem: str) -> str:
    return f"{stem}-{next(_ch)}-{os.getpid()}"


def station(tmp_path: Path, name: str = "st", text: str = "", **backend) -> Path:
    """A station file: the backend options given, then ``text`` (more top-level YAML)."""
    p = tmp_path / f"{name}.yaml"
    opts = ", ".join(f"{k}: {json.dumps(v)}" for k, v in backend.items())
    p.write_text(f"schema_version: 1\nname: {name}\nbackend: {{{opts}}}\n{text}")
    return p


def real_station(tmp_path: Path, name: str = "real", text: str = "") -> tuple[Path, str]:
    """The in-process emulator on a virtual channel, declared a real plant; returns (file, channel)."""
    ch = _channel(name)
    return station(tmp_path, name, "simulated_plant: false\n" + text, interface="virtual", channel=ch,
                   emulator=True), ch  # fmt: skip


@pytest.fixture
def harness():
    """A DaqEmulator on a virtual channel in the test's process: a plant outside the rig's run (as an external
    ``rig daq-emulator`` is), which keeps its state from one run to the next."""
    started = []

    def start(plant: PlantParams | None = None, x0_m: float = -0.05) -> str:
        ch = _channel("harness")
        emu = DaqEmulator({"interface": "virtual", "channel": ch}, plant or PlantParams(), 1e-3, 600_000, 1, x0_m)
        emu.start()
        started.append(emu)
        return ch

    yield start
    for emu in started:
        emu.stop()


class Listener:
    """Every frame on a virtual channel, read as it comes (a listener that reads only afterwards would lose what
    a kernel socket's receive buffer cannot hold)."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.reader = can.BufferedReader()
        self.notifier = can.Notifier(self.bus, [self.reader])

    def stop(self) -> list[can.Message]:
        self.notifier.stop()
        out = []
        while (m := self.reader.get_message(0.0)) is not None:
            out.append(m)
        self.bus.shutdown()
        return out


def _commands(frames: list[can.Message]) -> list[dict]:
    codec = protocol.Codec.load()
    return [codec.decode_cmd(bytes(m.data)) for m in frames if m.arbitration_id == codec.cmd.frame_id]


# -- where a plant is real ---------------------------------------------------------------------------------------


@pytest.mark.system(serial=True)
def test_a_real_plant_without_realtime_is_refused_before_the_bus_opens_naming_realtime(tmp_path):
    r = rig("run", REPO / "profiles/paper/sine_025hz.yaml", "-i", "socketcan", "-c", "can0", "--out", tmp_path / "r")
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "socketcan/can0: a real plant runs only in real time: add --realtime" in line
    assert not (tmp_path / "r").exists()
    # with --realtime, but no terminal to ask on and no --yes: refused naming --yes, still before anything opens
    r = rig("run", REPO / "profiles/paper/sine_025hz.yaml", "-i", "socketcan", "-c", "can0", "--realtime", "--out",
            tmp_path / "r", *UNFIT, stdin=subprocess.DEVNULL)  # fmt: skip
    assert r.returncode == 2 and "give --yes to arm it (nothing was opened)" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


@pytest.mark.system(serial=True)
def test_what_counts_as_a_real_plant(tmp_path):
    prof = make_profile(SHORT_PROFILE)

    def bench(realtime=False, st=None, **opts):
        # the machine's fitness for a real plant is test_platform.py's subject, not what counts as one
        return plan_run(RunRequest(prof, backend="can", backend_options=opts, station=st, realtime=realtime,
                                   out_dir=tmp_path / "never", allow_unfit_platform=True)).bench  # fmt: skip

    assert not bench(interface="virtual", channel="x", emulator=True).real_plant  # every node in this process
    # any other interface may carry a real DAQ, the in-process emulator or not
    for opts in (
        {"interface": "socketcan", "channel": "vcan0", "emulator": True},
        {"interface": "pcan", "channel": "PCAN_USBBUS1"},
    ):
        with pytest.raises(InputError, match="add --realtime"):
            bench(**opts)
        assert bench(realtime=True, **opts).real_plant
    # a station may declare it either way
    sim = station_of(station(tmp_path, "ext", "simulated_plant: true\n", interface="socketcan", channel="vcan0"))
    b = bench(st=sim)
    assert not b.real_plant and b.external_plant and b.start is not None and b.start.kind == "settle"
    real = station_of(real_station(tmp_path)[0])
    with pytest.raises(InputError, match="a real plant runs only in real time"):
        bench(st=real)
    required = station_of(station(tmp_path, "rt", "realtime: required\n", interface="virtual", channel="y",
                                  emulator=True))  # fmt: skip
    with pytest.raises(InputError, match="station rt declares realtime: required: add --realtime"):
        bench(st=required)
    optional = station_of(station(tmp_path, "opt", "realtime: optional\n", interface="socketcan", channel="can0"))
    with pytest.raises(InputError, match=r"opt.yaml: realtime: optional, but its plant is real"):
        bench(realtime=True, st=optional)


def test_stations_are_schema_checked_and_say_what_their_bench_is(tmp_path):
    r = rig("validate", *sorted((REPO / "profiles/stations").glob("*.yaml")))
    assert r.returncode == 0, r.stderr
    assert (
        "can0.yaml: station, backend can on socketcan/can0; real plant, real time required, start: settle" in r.stdout
    )
    assert "vcan0.yaml: station, backend can on socketcan/vcan0; simulated plant (declared)" in r.stdout
    assert "virtual_demo.yaml: station, backend can on virtual/demo, emulator; simulated plant" in r.stdout
    listed = rig("list").stdout
    assert "stations/can0" in listed and "[real plant, real time required, start: settle]" in listed
    bad = station(tmp_path, "bad", "start: {kind: settle, hold_s: 5, timeout_s: 1}\n", interface="virtual",
                  channel="z")  # fmt: skip
    r = rig("validate", bad)
    assert r.returncode == 2 and "bad.yaml: start: hold_s (5) must be <= timeout_s (1)" in r.stderr, r.stderr
    bad.write_text("backend: {interface: virtual, channel: z}\nsimulated_plant: maybe\n")
    r = rig("validate", bad)
    assert r.returncode == 2 and "bad.yaml: simulated_plant:" in r.stderr, r.stderr


@pytest.mark.system(serial=True)
def test_a_socketcan_name_longer_than_linux_allows_is_refused_before_anything_opens(tmp_path, short_file):
    r = rig("run", short_file, "-i", "socketcan", "-c", "rig-no-such-can0", "--realtime", "--yes", "--out",
            tmp_path / "r")  # fmt: skip
    assert r.returncode == 2 and "16 characters; a Linux interface name has at most 15" in r.stderr, r.stderr
    assert not (tmp_path / "r").exists()


# -- arming -------------------------------------------------------------------------------------------------------


def _pty_run(args: list, answer: str, timeout_s: float = 240.0) -> tuple[int, str]:
    """``rig ARGS`` on a pseudo-terminal: wait for the arming question, answer it, return (status, all output)."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: the rig, its stdin, stdout and stderr the terminal
        os.execve(str(RIG), [str(RIG), *map(str, args)], rig_env())
    out = b""
    answered = False
    end = time.monotonic() + timeout_s
    try:
        while time.monotonic() < end:
            ready, _, _ = select.select([fd], [], [], 1.0)
            if not ready:
                continue
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # the child closed the terminal: it ended
                break
            if not chunk:
                break
            out += chunk
            if not answered and b"Type yes to go on:" in out:
                os.write(fd, answer.encode() + b"\n")
                answered = True
    finally:
        _, status = os.waitpid(pid, 0)
        os.close(fd)
    return os.waitstatus_to_exitcode(status), out.decode("utf-8", "replace")


@pytest.mark.system(serial=True)
def test_arming_asks_on_a_terminal_and_shows_what_will_move(tmp_path, short_file):
    st, ch = real_station(tmp_path)
    status, out = _pty_run(["run", short_file, "--station", st, "--realtime", *SHORT_SETS, "--rerun", "off",
                            *UNFIT, "--out", tmp_path / "yes"], "yes")  # fmt: skip
    _passed_or_stalled(status, tmp_path / "yes", out)  # armed and run; a loaded machine may stall it (stale data)
    for words in (
        "rig run will drive a real cylinder: station real declares simulated_plant: false",
        f"station    real ({st})",
        f"interface virtual, channel {ch}, bitrate 1000000 bit/s",
        "profiles   short",
        "controller baseline",
        "interlocks position within ±101.0 mm, pa and pb within 20–690 kPa, at most 100 missed ticks",
    ):
        assert words in out, out  # fmt: skip
    assert "armed" in [ev["state"] for ev in records.read_record(tmp_path / "yes")["events"]]
    status, out = _pty_run(["run", short_file, "--station", st, "--realtime", *SHORT_SETS, *UNFIT, "--out",
                            tmp_path / "no"], "no")  # fmt: skip
    # declining is the operator stopping the command, as Ctrl-C is (issue 19's exit-status table: 130)
    assert status == 130 and "rig run: not armed (answered 'no'); nothing moved" in out, out
    assert not (tmp_path / "no").exists()


def test_a_simulated_plant_asks_nothing(tmp_path, short_file):
    r = rig("run", short_file, "--station", REPO / "profiles/stations/virtual_demo.yaml", *SHORT_SETS, "--rerun",
            "off", "--out", tmp_path / "r", stdin=subprocess.DEVNULL)  # fmt: skip
    assert r.returncode == 0 and "arm" not in r.stderr, r.stderr


# -- suites, campaigns and tuning on a station -------------------------------------------------------------------


@pytest.mark.system(serial=True)
def test_a_suite_on_a_station_in_real_time_writes_its_summary_junit_and_table3(tmp_path):
    suite = tmp_path / "two.yaml"
    paper = REPO / "profiles/paper"
    suite.write_text(f"schema_version: 1\nname: two\ncontrollers: [arnnc]\nprofiles: [{paper}/step.yaml, "
                     f"{paper}/sine_025hz.yaml]\n")  # fmt: skip
    # the shipped station, with room for this machine's stalls: the in-process emulator shares the rig's CPUs (a
    # real DAQ has its own), and a loaded machine stalls it past the default sensor timeout; nor is the loop's timing
    # the subject here.
    st = tmp_path / "virtual_demo.yaml"
    st.write_text((REPO / "profiles/stations/virtual_demo.yaml").read_text().replace(
        "  emulator: true", "  emulator: true\n  sensor_timeout_s: 10"))  # fmt: skip
    assert "sensor_timeout_s: 10" in st.read_text()
    r = rig("suite", suite, "--station", st, "--realtime", "--set", "duration_s=1.5", *RT_MARGIN_ARGS, "--set",
            "metrics.window_s=0.5", "--yes", "--out", tmp_path / "s", "--junit", tmp_path / "j.xml")  # fmt: skip
    # A run may still end ERROR when this machine stalls the loop itself for many periods (the DAQ's watchdog sees
    # no command for 10 ms): no verdict on the suite, but only where its record shows the stall; and at least one
    # run must reach a verdict, so that the suite's files are not those of nothing but errors
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    for run_ in summary["runs"]:
        if run_["outcome"] == "ERROR":
            rec = records.read_record(Path(run_["out_dir"]))
            lp, counts = rec["loop"], rec["backend"]["counts"]
            stalled = lp.get("missed") or lp.get("late_over_period") or counts.get("stale_ticks")
            assert stalled, (run_["reason"], lp, counts)
    assert any(run_["outcome"] in ("PASS", "FAIL") for run_ in summary["runs"]), r.stdout
    assert r.returncode in (0, 1, 3), r.stdout + r.stderr
    assert summary["realtime"] is True and summary["station"].endswith("virtual_demo.yaml")
    assert [run["profile"] for run in summary["runs"]] == ["step", "sine_025hz"]
    for run_ in summary["runs"]:
        rec = records.read_record(Path(run_["out_dir"]))
        assert rec["realtime"] is True and rec["backend"]["interface"] == "virtual"
        assert rec["bench"]["station"]["name"] == "virtual_demo" and rec["bench"]["plant"] == "simulated"
    assert (tmp_path / "j.xml").is_file() and (tmp_path / "s" / "table3.md").is_file()
    assert "rig: live: t" in r.stderr  # the readout, a line a second: stderr is not a terminal here


@pytest.mark.system
def test_runs_on_a_plant_outside_the_run_are_serialised_and_start_at_rest(tmp_path, harness, capsys):
    ch = harness()
    st = station(tmp_path, "ext", "simulated_plant: true\nstart: {kind: home, hold_s: 0.3, timeout_s: 20}\n",
                 interface="virtual", channel=ch)  # fmt: skip
    suite = tmp_path / "two.yaml"
    suite.write_text(f"schema_version: 1\nname: two\ncontrollers: [baseline]\nprofiles: [{tmp_path / 'a.yaml'}, "
                     f"{tmp_path / 'b.yaml'}]\n")  # fmt: skip
    (tmp_path / "a.yaml").write_text(SHORT_PROFILE.replace("name: short", "name: a"))
    (tmp_path / "b.yaml").write_text(SHORT_PROFILE.replace("name: short", "name: b").replace(
        "amplitude_m: 0.05", "amplitude_m: 0.03"))  # fmt: skip
    status = main(["suite", str(suite), "--station", str(st), "--jobs", "2", *SHORT_SETS, "--out",
                   str(tmp_path / "s"), "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 0, err
    assert f"virtual/{ch}: one plant, one run at a time: --jobs 2 ignored" in err  # one line, said once
    for name, amplitude_m in (("a", 0.05), ("b", 0.03)):
        rec = records.read_record(tmp_path / "s" / f"{name}_baseline")
        start = rec["bench"]["start"]
        assert start["kind"] == "home" and start["settled"] and start["duration_s"] > 0
        # each run began at rest where its reference starts (x1r(0) = −A), wherever the last one ended
        assert start["home"]["to_m"] == pytest.approx(-amplitude_m, abs=1e-12)
        assert start["position_m"] == pytest.approx(-amplitude_m, abs=2e-3)
        first = read_signals(tmp_path / "s" / f"{name}_baseline")["y_x_m"][0]
        assert first == pytest.approx(-amplitude_m, abs=2.5e-3), name
        assert rec["backend"]["counts"]["stale_ticks"] == 0


@pytest.mark.system
def test_a_bench_that_cannot_come_to_rest_ends_the_run_error_naming_the_bench(tmp_path, harness):
    ch = harness()
    st = station_of(station(tmp_path, "fussy", "simulated_plant: true\nstart: {position_tol_m: 1.0e-9, hold_s: 0.2, "
                            "timeout_s: 0.5}\n", interface="virtual", channel=ch))  # fmt: skip
    res = run(RunRequest(make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"]), backend="can",
                         station=st, out_dir=tmp_path / "r", rerun="off"))  # fmt: skip
    assert res.outcome == "ERROR", res.reason
    assert res.reason.startswith(f"station fussy (virtual/{ch}): during the declared start: ")
    assert "not at rest after 0.5 s with the valve centred: the position moved" in res.reason
    rec = records.read_record(tmp_path / "r")
    assert rec["bench"]["start"]["settled"] is False and rec["loop"]["ticks"] == 0
    assert rec["safe_stop"]["sent"] is False  # the run's own backend never armed: the phase's sent it


@pytest.mark.system
def test_a_campaign_and_a_tune_on_a_bench_run_here_one_at_a_time(tmp_path, harness, capsys):
    ch = harness()
    st = station(tmp_path, "ext", "simulated_plant: true\nstart: {kind: none}\n", interface="virtual", channel=ch)
    prof = tmp_path / "p.yaml"
    prof.write_text(SHORT_PROFILE)
    camp = tmp_path / "c.yaml"
    camp.write_text(f"schema_version: 1\nname: c\nprofiles: [{prof}]\ncontrollers: [baseline]\nseeds: [1, 2]\n"
                    "overrides: [duration_s=1, metrics.window_s=0.5]\n")  # fmt: skip
    status = main(["campaign", str(camp), "--station", str(st), "--workers", "2", "--out", str(tmp_path / "co"),
                   "--quiet", "--no-figures"])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 0, err
    assert "--workers 2 ignored, the runs go one after another in this process" in err and "Dask" not in err
    rows = [json.loads(ln) for ln in (tmp_path / "co" / "rows.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r["outcome"] == "PASS" for r in rows)
    tune = tmp_path / "t.yaml"
    tune.write_text(f"schema_version: 1\nname: t\nprofiles: [{prof}]\ncontrollers: [baseline]\nseeds: [1]\n"
                    "overrides: [duration_s=1, metrics.window_s=0.5]\ntrials: 2\n"
                    "space: {controller.params.baseline.kp_v_per_m: {low: 50, high: 200}}\n")  # fmt: skip
    status = main(["tune", str(tune), "--station", str(st), "--out", str(tmp_path / "to"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 0, err
    summary = json.loads((tmp_path / "to" / "tune_summary.json").read_text())
    assert summary["controllers"]["baseline"]["trials_complete"] == 2 and "Dask" not in err


# -- rig check backend on real hardware --------------------------------------------------------------------------


def test_check_backend_on_a_real_plant_moves_nothing_without_allow_motion(tmp_path, capsys):
    st, ch = real_station(tmp_path)
    listener = Listener(ch)
    try:
        status = main(["check", "backend", "can", "--station", str(st)])
    finally:
        frames = listener.stop()
    out = capsys.readouterr().out
    assert status == 0, out
    assert "real plant: nothing moves (every command the safe 5 V; --allow-motion to move)" in out
    cmds = _commands(frames)
    assert len(cmds) > 100 and {c["u_v"] for c in cmds} == {5.0}, {c["u_v"] for c in cmds}


def test_check_backend_with_allow_motion_arms_and_stays_near_the_centre(tmp_path, capsys):
    st, ch = real_station(tmp_path)
    assert main(["check", "backend", "can", "--station", str(st), "--allow-motion"]) == 2  # no terminal, no --yes
    assert "give --yes to arm it" in capsys.readouterr().err
    listener = Listener(ch)
    try:
        status = main(["check", "backend", "can", "--station", str(st), "--allow-motion", "--yes"])
    finally:
        frames = listener.stop()
    captured = capsys.readouterr()
    assert status == 0, captured.out
    assert "armed by --yes" in captured.err and "the device applies the commands written: device applies 5.2 V" in (
        captured.out)  # fmt: skip
    du = [abs(c["u_v"] - 5.0) for c in _commands(frames)]
    assert max(du) == pytest.approx(0.2, abs=1e-3) and max(du) <= 0.2 + 1e-3


def test_check_backend_on_a_simulated_plant_is_unchanged(capsys):
    assert main(["check", "backend", "can"]) == 0
    assert "simulated plant: armed run at 7 V" in capsys.readouterr().out


# -- rig daq ping, zero; rig jog --------------------------------------------------------------------------------------


def test_daq_ping_reports_the_daq_and_never_enables_the_valve(tmp_path, capsys):
    st = station(tmp_path, "em", "", interface="virtual", channel=_channel("ping"), emulator=True)
    ch = station_of(st).backend["channel"]
    listener = Listener(ch)
    try:
        assert main(["daq", "ping", "--station", str(st), "--count", "30", "--json"]) == 0
    finally:
        frames = listener.stop()
    r = json.loads(capsys.readouterr().out)
    assert r["heartbeat_state"] in ("idle", "running") and r["syncs"] == 30
    assert r["sensor"]["status_valve_enabled"] == 0 and r["sensor"]["status_watchdog"] == 0
    assert r["counts"]["stale_ticks"] == 0 and r["counts"]["frames_rx"] >= 30
    assert 0 < r["round_trip_us"]["min"] <= r["round_trip_us"]["median"] <= r["round_trip_us"]["max"]
    cmds = _commands(frames)
    assert len(cmds) == 30 and all(c["enable"] == 0 and c["u_v"] == 5.0 for c in cmds)


@pytest.mark.system
def test_daq_ping_against_a_daq_outside_the_rig(harness, capsys):
    ch = harness()
    assert main(["daq", "ping", "-i", "virtual", "-c", ch]) == 0
    out = capsys.readouterr().out
    assert f"DAQ on virtual/{ch}" in out and "valve    never enabled" in out and "stale 0" in out


def test_daq_zero_writes_the_station_keeps_its_comments_and_later_runs_apply_it(tmp_path, capsys):
    ch = _channel("zero")
    st = tmp_path / "bench.yaml"
    original = (f"# my bench: the rig must keep this comment\nschema_version: 1\nname: bench\n"
                f"backend: {{interface: virtual, channel: {ch}, emulator: true}}   # and this one\n")  # fmt: skip
    st.write_text(original)
    assert main(["daq", "zero", "--station", str(st), "--position-m", "0.001", "--json"]) == 0
    measured = json.loads(capsys.readouterr().out)
    zero = measured["zero"]
    text = st.read_text()
    assert text.startswith(original) and text.count("\nzero: {position_m: ") == 1
    assert station_of(st).zero.position_m == zero["position_m"]
    assert zero["position_m"] == pytest.approx(measured["settled"]["position_m"] - 0.001, abs=1e-12)
    # again, the pressures too: the rig's own lines are replaced, not added to
    p_pa = round(measured["settled"]["pa_pa"], -3)
    assert main(["daq", "zero", "--station", str(st), "--position-m", "0.0", "--pressure-pa", str(p_pa)]) == 0
    capsys.readouterr()
    text = st.read_text()
    assert text.startswith(original) and text.count("zero:") == 1 and text.count("# rig daq zero") == 1
    zero = station_of(st).zero
    assert zero.pa_pa != 0 and f"for {p_pa / 1e3:g} kPa" in zero.note
    # a pressure the chambers do not hold (atmospheric, with the supply on) is refused, the file left alone
    assert main(["daq", "zero", "--station", str(st), "--pressure-pa", "101325"]) == 2
    assert "the pa offset would be" in capsys.readouterr().err and st.read_text() == text
    # a run on the station subtracts the offsets and records them; the same run without them reads them more
    prof = make_profile(SHORT_PROFILE, ["duration_s=0.5", "metrics.window_s=0.2"])
    plain_options = {"interface": "virtual", "channel": ch + "x", "emulator": True}
    run(RunRequest(prof, backend="can", backend_options=plain_options, out_dir=tmp_path / "plain"))
    zeroed = run(RunRequest(prof, station=station_of(st), out_dir=tmp_path / "zeroed"))
    assert zeroed.record["backend"]["sensor_offsets"] == {"position_m": zero.position_m, "pa_pa": zero.pa_pa,
                                                           "pb_pa": zero.pb_pa}  # fmt: skip
    assert zeroed.record["bench"]["station"]["zero"]["measured_utc"] == zero.measured_utc
    a, b = read_signals(tmp_path / "plain"), read_signals(tmp_path / "zeroed")
    assert b["y_x_m"][0] == pytest.approx(a["y_x_m"][0] - zero.position_m, abs=1e-12)
    assert b["y_pa_pa"][0] == pytest.approx(a["y_pa_pa"][0] - zero.pa_pa, abs=1e-6)
    # and its replay decodes the recorded frames with the same offsets: every command reproduced
    rep = rig("replay", tmp_path / "zeroed", "--out", tmp_path / "rep", "--rerun", "off", "--json")
    assert rep.returncode == 0 and json.loads(rep.stdout)["replay"]["mismatches"] == 0, rep.stdout + rep.stderr


def test_daq_zero_is_refused_when_the_piston_moves(tmp_path):
    # a valve whose null is far from the centre: the piston creeps with the valve centred
    st = station(tmp_path, "creep", "plant: {params: {u_null_v: 5.6}}\n", interface="virtual",
                 channel=_channel("creep"), emulator=True)  # fmt: skip
    r = rig("daq", "zero", "--station", st, "--position-m", "0", "--hold-s", "0.2", "--timeout-s", "1")
    assert r.returncode == 3 and "not at rest after 1 s with the valve centred" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "zero:" not in st.read_text()
    r = rig("daq", "zero", "--station", REPO / "profiles/stations/virtual_demo.yaml", "--position-m", "0")
    assert r.returncode == 2 and "a station shipped with the rig; copy it" in r.stderr, r.stderr


def test_daq_zero_through_a_symlinked_station_writes_its_target_and_keeps_the_link(tmp_path, capsys):
    # the issue: the link was replaced by a regular file holding the zero, the file it named left as it was
    (tmp_path / "real").mkdir()
    st = station(tmp_path / "real", "bench", interface="virtual", channel=_channel("link"), emulator=True)
    original = st.read_text()
    link = tmp_path / "bench.yaml"
    link.symlink_to(Path("real") / st.name)
    assert main(["daq", "zero", "--station", str(link), "--position-m", "0", "--hold-s", "0.2", "--timeout-s",
                 "5"]) == 0  # fmt: skip
    assert f"→ {link} (zero:)" in capsys.readouterr().out
    assert link.is_symlink() and link.resolve() == st.resolve()
    text = st.read_text()
    assert text.startswith(original) and text.count("\nzero: {position_m: ") == 1
    assert [p.name for p in st.parent.iterdir()] == [st.name]  # no temporary file left beside it


@pytest.mark.system
def test_daq_zero_on_a_station_it_cannot_write_is_refused_before_measuring(tmp_path):
    # no DAQ on the channel: measuring would end exit 3 (no heartbeat); refused first, it is bad input, exit 2
    ro = tmp_path / "ro"
    ro.mkdir()
    st = station(ro, "bench", interface="virtual", channel=_channel("rozero"))
    (tmp_path / "link.yaml").symlink_to(st)  # the link's directory is writable, the file it names is not
    commands = [["daq", "zero", "--station", str(p), "--position-m", "0"] for p in (st, tmp_path / "link.yaml")]
    r = on_readonly_dir(ro, [sys.executable, "-c", MAIN_EACH, json.dumps(commands)])
    assert r.returncode == 0, r.stderr
    for status, err in json.loads(r.stdout):
        assert status == 2 and err.count("\n") == 1, err
        assert f"{st}: cannot write it (Read-only file system)" in err, err
    assert "zero:" not in st.read_text()


def test_daq_zero_on_a_shipped_station_is_refused_before_measuring(monkeypatch, capsys):
    monkeypatch.setattr("rig.cli.daq.measure", lambda *a: pytest.fail("measured before refusing"))
    shipped = REPO / "profiles/stations/virtual_demo.yaml"
    assert main(["daq", "zero", "--station", str(shipped), "--position-m", "0"]) == 2
    assert "a station shipped with the rig; copy it" in capsys.readouterr().err


@pytest.mark.parametrize("to_m", ["5", "-1.5"])
def test_jog_to_a_position_beyond_any_stroke_is_bad_input_before_anything_opens(to_m, monkeypatch, capsys):
    # the issue: the reference's own validation escaped as an internal error (exit 3)
    monkeypatch.setattr("rig.cli.jog.position_now", lambda *a: pytest.fail("the bus was opened"))
    assert main(["jog", "--to-m", to_m, "-i", "virtual", "-c", _channel("far"), "--emulator"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--to-m: must be within ±1 m" in err and f"got {float(to_m):g} m" in err, err


def test_jog_moves_under_the_baseline_and_a_pulse_is_bounded(tmp_path, capsys):
    demo = str(REPO / "profiles/stations/virtual_demo.yaml")
    assert main(["jog", "--station", demo, "--to-m", "0.015", "--speed-mps", "0.02", "--out",
                 str(tmp_path / "j")]) == 0  # fmt: skip
    rec = records.read_record(tmp_path / "j")
    assert rec["outcome"] == "PASS" and rec["controller"]["name"] == "baseline"
    assert rec["profile"]["loaded"]["reference"]["positions_m"][1] == 0.015
    assert read_signals(tmp_path / "j")["y_x_m"][-1] == pytest.approx(0.015, abs=1e-3)
    capsys.readouterr()
    assert main(["jog", "--station", demo, "--to-m", "0.5"]) == 2  # beyond the stroke: refused before anything moves
    assert "reaches x = 500.0 mm" in capsys.readouterr().err
    assert main(["jog", "--station", demo, "--pulse-v", "2"]) == 2
    assert "--pulse-v: must be non-zero and within ±1 V" in capsys.readouterr().err
    assert main(["jog", "--station", demo, "--pulse-v", "0.4", "--pulse-ms", "40"]) == 0
    out = capsys.readouterr().out
    assert "pulse on virtual/demo: 5.400 V for 40 ms" in out


def test_jog_on_a_real_plant_needs_arming(tmp_path):
    st, _ = real_station(tmp_path)
    r = rig("jog", "--station", st, "--pulse-v", "0.3", stdin=subprocess.DEVNULL)
    assert r.returncode == 2 and "give --yes to arm it" in r.stderr


# -- the live readout ------------------------------------------------------------------------------------------------


def _passed_or_stalled(status: int, run_dir: Path, out: str) -> None:
    """A real-time run passed, or ended ERROR because this (loaded) machine stalled its loop: a bench error of the
    machine, never a verdict; the readout must have run either way."""
    if status == 0:
        return
    rec = records.read_record(run_dir)
    timing = ("late", "missed", "overrun", "stale")
    assert status == 3 and rec.get("ended_by") == "bench" and any(w in rec["outcome_reason"] for w in timing), out


@pytest.mark.system(serial=True)
def test_the_live_readout_writes_a_line_a_second_off_a_terminal_and_nothing_with_quiet(tmp_path, short_file):
    r = rig("run", short_file, "--realtime", "--set", "duration_s=4", "--set", "metrics.window_s=1", "--rerun",
            "off", *RT_MARGIN_ARGS, "--out", tmp_path / "r")  # fmt: skip
    _passed_or_stalled(r.returncode, tmp_path / "r", r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("rig: live: t ")]
    # a line a second while it runs (its t before the end), besides the last row's line when it ends
    assert sum(float(ln.split()[3]) < 3.9 for ln in lines) >= 2, r.stderr
    for field in ("ref", "x", "s1", "u", "pa", "pb", "missed", "stale", "late p99"):
        assert f" {field} " in lines[-1], lines[-1]
    r = rig("run", short_file, "--realtime", "--quiet", *SHORT_SETS, *RT_MARGIN_ARGS, "--rerun", "off", "--out",
            tmp_path / "q")  # fmt: skip
    _passed_or_stalled(r.returncode, tmp_path / "q", r.stderr)
    assert "rig: live:" not in r.stderr


@pytest.mark.system(serial=True)
def test_the_live_readout_rewrites_one_line_on_a_terminal(tmp_path, short_file):
    pid, fd = pty.fork()
    if pid == 0:
        args = ["run", short_file, "--realtime", "--set", "duration_s=2", "--set", "metrics.window_s=1", "--rerun",
                "off", *RT_MARGIN_ARGS, "--out", tmp_path / "r"]  # fmt: skip
        os.execve(str(RIG), [str(RIG), *map(str, args)], rig_env())
    out = b""
    while True:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    _, status = os.waitpid(pid, 0)
    os.close(fd)
    text = out.decode("utf-8", "replace")
    _passed_or_stalled(os.waitstatus_to_exitcode(status), tmp_path / "r", text)
    rewrites = [seg for seg in text.split("\r") if seg.startswith("t ") and " late p99 " in seg]
    assert len(rewrites) >= 4 and "rig: live:" not in text, text  # a few times a second, on one line


def test_off_a_terminal_the_readout_writes_the_last_rows_line_when_the_run_ends(tmp_path):
    """A run shorter than the line interval (or one that ended before the readout's process was up) still leaves
    its line in a log: the last finished row's, written when the readout is stopped."""
    from rig.run.readout import Readout

    log = tmp_path / "readout.log"
    log.write_text("")
    with shared_buffers() as (buf, layout):
        r = Readout.start(buf, layout, path=str(log), tty=False, wait=True, timeout_s=120)
        buf.tick[:6] = np.arange(6)
        buf.work_ns[:6] = 1000  # six finished rows; the run ends at once, well inside the 1 s line interval
        assert r.stop(timeout_s=60) is None
    lines = log.read_text().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rig: live: t    0.005 s "), lines


def test_the_readout_line_names_the_missed_and_stale_ticks():
    from rig.run.buffers import Buffers
    from rig.run.layout import SignalLayout
    from rig.run.readout import format_row

    refs = np.zeros((10, 4))
    refs[:, 0] = 0.01
    layout = SignalLayout(period_s=1e-3, refs=refs, dist_x_m=np.zeros(10), diagnostic_names=())
    buf = Buffers.allocate(layout)
    buf.tick[:3] = [0, 1, 4]  # ticks 2 and 3 were missed
    buf.meas[2] = [0.0105, 4.0e5, 3.5e5]
    buf.u_v[2] = 5.25
    buf.late_ns[:3] = [1000, 2_800_000, 3000]  # tick 4 started 2.8 ms late, and last: the p99 hides nothing here
    buf.counters[0] = 2
    line = format_row(buf, layout, 3)
    assert "worst late  2800.0 µs  > period 1" in line
    assert "t    0.004 s" in line and "ref  +10.000 mm" in line and "x  +10.500 mm" in line and "s1  +0.500" in line
    assert "u  5.250 V" in line and "pa  400.0 pb  350.0 kPa" in line and "missed 2" in line and "stale 2" in line


@pytest.mark.system(serial=True)
def test_rig_bench_readout_runs_the_same_run_with_the_readout_off_and_on(capfd):
    from rig.tools.bench.readout import format_readout, readout_overhead

    r = readout_overhead(seconds=2.5, repeats=2, quiet=True)
    err = capfd.readouterr().err
    # the readout ran: a line a second (stderr is not a terminal here)
    assert sum(ln.startswith("rig: live: t ") for ln in err.splitlines()) >= 2, err
    # every run counted, or named with why not (a machine that stalls the loop ends a run ERROR)
    assert [len(r[m]["runs"]) + len(r[m]["errors"]) for m in ("off", "on")] == [2, 2]
    if r["off"]["runs"] and r["on"]["runs"]:
        assert r["work_p99_ratio"] == r["on"]["work_p99_us"] / r["off"]["work_p99_us"]
    text = format_readout(r)  # the figures are printed, never judged here
    if r["work_p99_ratio"] is not None:
        assert "work p99 on / off" in text
    for m in ("off", "on"):  # a run the machine stalled into an ERROR is named, never a figure
        assert text.count("not counted, ended ERROR") >= len(r[m]["errors"]) and (r[m]["runs"] or "no run" in text)
    assert rig("bench", "--readout", "0").returncode == 2


# -- the CAN path on its own -------------------------------------------------------------------------------------------


def test_the_emulator_answers_with_the_sync_counter_whatever_it_saw_first():
    emu = DaqEmulator({"interface": "virtual", "channel": "unused"}, PlantParams(), 1e-3, 100, 1, -0.05)
    codec = emu.codec
    for k in (37, 38, 39):  # a rig that pinged first, or restarted mid-count
        d = codec.decode_sensor(bytes(emu.handle(codec.sync_msg(k))[0].data))
        assert d["counter"] == k & 0xF
    emu.stop()


@pytest.mark.system
def test_a_second_run_on_the_same_daq_starts_although_its_watchdog_tripped_in_between(tmp_path, harness):
    ch = harness()
    prof = make_profile(SHORT_PROFILE, ["duration_s=0.5", "metrics.window_s=0.2"])
    for name in ("first", "second"):
        res = run(RunRequest(prof, backend="can", backend_options={"interface": "virtual", "channel": ch},
                             out_dir=tmp_path / name, rerun="off"))  # fmt: skip
        assert res.outcome == "PASS", res.reason


def test_rig_bench_campaign_stops_on_the_first_signal_and_reports_the_repeats_that_ended():
    """Ctrl-C stopped only the sub-campaign under way and the bench went on; a SIGTERM then ended it with
    "internal error: ValueError: max() arg is an empty sequence" (issue 28 item 14)."""
    from rig.core.errors import Aborted
    from rig.tools.bench import campaign as bench_campaign

    calls = []

    def on_cluster(workers, keep, tag):
        calls.append(tag)
        if tag == "w1_metrics1":  # the second repeat's campaign is interrupted: run_campaign returns its summary
            bench_campaign._stop_if_interrupted({"interrupted": True, "interrupted_by": "SIGTERM"})
        return {"run_wall_s": 1.0}

    configs = {"bare": None, "w1_metrics": (1, "metrics"), "pool1": 1}
    samples, done, by = bench_campaign._interleaved(
        configs, 3, lambda tag: 1.0, lambda w, tag: 1.0, on_cluster, quiet=True
    )
    assert by == "SIGTERM" and done == 1 and calls == ["w1_metrics0", "w1_metrics1"]  # nothing ran after it
    assert {k: len(v) for k, v in samples.items()} == {"bare": 1, "w1_metrics": 1, "pool1": 1}
    with pytest.raises(KeyboardInterrupt):
        bench_campaign._stop_if_interrupted({"interrupted": True, "interrupted_by": "SIGINT"})
    with pytest.raises(Aborted):
        bench_campaign._stop_if_interrupted({"interrupted": True, "interrupted_by": "SIGTERM"})
    bench_campaign._stop_if_interrupted({"interrupted": False})
    text = bench_campaign.format_campaign({"interrupted_by": "SIGINT", "repeats": 0, "repeats_planned": 3})
    assert text == "campaign bench: stopped by SIGINT before its first repeat ended: no figures"


@pytest.mark.system(serial=True)
def test_rig_bench_realtime_runs_the_probe_and_both_loops_interleaved_and_prints_their_ratios(capfd):
    from rig.tools.bench.realtime import LATE, RUN_PATHS, WORK, format_realtime, realtime_bench

    r = realtime_bench(seconds=0.5, repeats=2, quiet=True)
    assert r["sources"][0] == "probe" and set(RUN_PATHS) <= set(r["sources"])
    for src in r["sources"]:  # every round of every source, a figure or why not
        assert len(r["rounds"][src]) == 2
        keys = (*LATE, *WORK) if src in RUN_PATHS else LATE
        assert set(keys) <= set(r["medians"][src])
    for path in RUN_PATHS:  # the probe ran where the loop did
        for run_ in r["rounds"][path]:
            assert "error" in run_ or run_["late_max_us"] is not None and run_["work_p999_us"] is not None
        assert set(r["ratios"][path]["vs_probe"]) == set(LATE)
    text = format_realtime(r)  # the figures are printed, never judged here
    assert "rig loop, sim / probe: late p99.9" in text and "rig loop, virtual CAN" in text and "work p99.9" in text
    assert rig("bench", "--realtime", "0").returncode == 2


# -- the package ------------------------------------------------------------------------------------------------------


@pytest.mark.system
def test_the_package_imports_no_utility_until_one_is_used(tmp_path):
    """rig/tools/station/__init__.py names the utilities and imports none of them: the CAN stack (python-can, the
    DBC codec) and numpy come with the utility a command uses (rig daq, rig jog), never with the package."""
    code = "import json, sys, rig.tools.station as p; print(json.dumps([p.__file__, sorted(sys.modules)]))"
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=rig_env(), capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    package_file, modules = json.loads(r.stdout)
    assert package_file == station_package.__file__
    utilities = {f"rig.tools.station.{m}" for m in ("jog", "ping", "session", "zero")}
    assert not (utilities | {"can", "numpy", "rig.drivers.can.protocol"}) & set(modules)
