"""Rerun telemetry: the saved recording holds every signal, one row per tick, equal to the Parquet signals.

No viewer is ever spawned here (there is no display); "connect" tests point at a loopback port nobody listens on.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from helpers import RT_MARGINS, SHORT_PROFILE, make_profile, read_signals, rig

from rig.controllers.baseline import BaselineController
from rig.core.errors import InputError
from rig.run.plan import RunRequest
from rig.run.supervisor import run
from rig.run.telemetry import Mode, entity_groups, save_blueprint, viewer_reachable
from rig.run.viewer import read_rrd, view_command

RT = ["duration_s=0.8", "metrics.window_s=0.4"]


def _check_rrd_against_parquet(run_dir, dropped=0):
    sig = read_signals(run_dir)
    import pyarrow.parquet as pq

    tim = pq.read_table(run_dir / "timing.parquet")
    data = {**sig, "late_us": tim.column("late_us").to_numpy(), "work_us": tim.column("work_us").to_numpy()}
    data["missed_ticks"] = (sig["tick"] - np.arange(len(sig["tick"]))).astype(float)
    rrd = read_rrd(run_dir / "run.rrd")
    groups = entity_groups(list(data))
    assert {g[0] for g in groups} <= set(rrd)
    for entity, _, cols, scale in groups:
        e = rrd[entity]
        assert len(e["tick"]) == len(sig["tick"]) - dropped, entity
        assert len(np.unique(e["tick"])) == len(e["tick"]), f"{entity}: more than one row for a tick"
        if not dropped:
            assert np.array_equal(e["tick"], sig["tick"])
            # sim_time is the tick's time: 1 ms apart, or more where a loaded machine made the loop skip ticks
            np.testing.assert_allclose(e["sim_time_s"], e["tick"] * 1e-3, atol=1e-9)
            expect = np.column_stack([data[c] for c in cols]) * scale
            np.testing.assert_array_equal(e["values"], expect)
    return rrd


@pytest.mark.system(serial=True)
def test_lockstep_run_saves_every_signal_every_tick(tmp_path):
    res = run(RunRequest(make_profile(SHORT_PROFILE, RT + RT_MARGINS), controller="arnnc", out_dir=tmp_path / "r"))
    assert res.outcome == "PASS" and "run.rrd" in res.record["artifacts"]
    tel = res.record["telemetry"]
    assert tel["rows_sent"] == 801 and tel["rows_dropped"] == 0 and not tel["live"]
    rrd = _check_rrd_against_parquet(res.out_dir)
    assert "controller/theta_hat" in rrd and "controller/nn_weight_norms" in rrd


@pytest.mark.system(serial=True)
def test_realtime_run_streams_from_the_sender_process(tmp_path):
    res = run(
        RunRequest(
            make_profile(SHORT_PROFILE, RT + RT_MARGINS), realtime=True, out_dir=tmp_path / "r", announce=lambda m: None
        )
    )
    assert res.outcome == "PASS", res.reason
    tel = res.record["telemetry"]
    assert tel["live"] and tel["rows_dropped"] == 0 and tel["batches"] >= 3
    _check_rrd_against_parquet(res.out_dir)


@pytest.mark.system(serial=True)
def test_slow_sender_drops_and_counts_instead_of_queueing(tmp_path):
    res = run(
        RunRequest(
            make_profile(SHORT_PROFILE, ["duration_s=1.5", "metrics.window_s=0.5", *RT_MARGINS]),
            realtime=True,
            out_dir=tmp_path / "r",
            announce=lambda m: None,
            telemetry_debug={"debug_batch_delay_s": 0.3, "max_lag_s": 0.05},
        )
    )
    assert res.outcome == "PASS"
    tel = res.record["telemetry"]
    assert tel["rows_dropped"] > 100
    assert tel["rows_sent"] + tel["rows_dropped"] == res.record["loop"]["ticks"]
    _check_rrd_against_parquet(res.out_dir, dropped=tel["rows_dropped"])


@pytest.mark.system(serial=True)
def test_a_sender_that_fails_does_not_fail_the_run(tmp_path):
    res = run(
        RunRequest(
            make_profile(SHORT_PROFILE, RT + RT_MARGINS),
            realtime=True,
            out_dir=tmp_path / "r",
            announce=lambda m: None,
            telemetry_debug={"debug_fail": True},
        )
    )
    assert res.outcome == "PASS"
    assert any("failed" in n for n in res.record["telemetry_notes"])
    _check_rrd_against_parquet(res.out_dir)  # written after the run instead


def _closed_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.system(serial=True)
@pytest.mark.parametrize("realtime", [False, True])
def test_a_viewer_that_refuses_connections_changes_nothing(tmp_path, realtime):
    url = f"rerun+http://127.0.0.1:{_closed_port()}/proxy"
    res = run(
        RunRequest(
            make_profile(SHORT_PROFILE, RT + RT_MARGINS),
            realtime=realtime,
            out_dir=tmp_path / "r",
            rerun=f"connect={url}",
            announce=lambda m: None,
        )
    )
    assert res.outcome == "PASS", res.reason
    tel = res.record["telemetry"]
    assert any("refused the connection" in n for n in tel["notes"])
    _check_rrd_against_parquet(res.out_dir)


@pytest.mark.system(serial=True)
def test_off_writes_no_recording(tmp_path):
    res = run(RunRequest(make_profile(SHORT_PROFILE, RT + RT_MARGINS), out_dir=tmp_path / "r", rerun="off"))
    assert not (res.out_dir / "run.rrd").exists() and "telemetry" not in res.record


def test_the_blueprint_saves_and_loads(tmp_path):
    from rerun.chunk import RrdReader

    path = save_blueprint(tmp_path / "rig.rbl")
    reader = RrdReader(str(path))
    stores = reader.blueprints()
    assert len(stores) == 1 and stores[0].application_id == "rig"
    chunks = reader.stream(store=stores[0]).to_chunks()
    paths = {c.entity_path for c in chunks}
    assert len(chunks) > 20 and any("view" in p for p in paths)


@pytest.mark.parametrize("text", ["bogus", "save=1", "connect=http://", "connect=rerun+http://127.0.0.1/proxy"])
def test_bad_modes_are_input_errors(text):
    with pytest.raises(InputError, match="--rerun"):
        Mode.parse(text)
    assert Mode.parse("connect").url.startswith("rerun+http://127.0.0.1:9876")


@pytest.mark.system(serial=True)
def test_rig_view_command(tmp_path):
    a = run(RunRequest(make_profile(SHORT_PROFILE, RT + RT_MARGINS), controller="arc", out_dir=tmp_path / "a"))
    b = run(RunRequest(make_profile(SHORT_PROFILE, RT + RT_MARGINS), controller="arnnc", out_dir=tmp_path / "b"))
    out = rig("view", str(a.out_dir), str(b.out_dir), "--print")
    assert out.returncode == 0 and out.stdout.count("run.rrd") == 2 and "-m rerun" in out.stdout
    with pytest.raises(InputError, match="no run.rrd"):
        view_command([tmp_path])
    r = rig("run", "profiles/paper/step.yaml", "--rerun", "nope")
    assert r.returncode == 2 and "--rerun 'nope': expected one of" in r.stderr and "Traceback" not in r.stderr


class _HalfwaySignal(BaselineController):
    """The baseline, raising ``HALFWAY`` once the loop is half a second in (a test's view into the running loop)."""

    name = "halfway"

    def step(self, t_s, meas, ref):
        if t_s >= 0.5:
            HALFWAY.set()
        return super().step(t_s, meas, ref)


HALFWAY = threading.Event()


@pytest.mark.system(serial=True)
def test_a_viewer_that_goes_away_mid_run_is_noted_and_changes_nothing(tmp_path):
    """A Rerun gRPC server in another process (what a viewer runs, bound to loopback), killed half a second into the
    loop, stands in for a viewer that crashes (the moment comes from the loop itself, not from a delay that a busy
    machine can outlast before the sender starts). A real server, not a bare socket: a listener that never answers
    is a hung viewer, whose full buffers stall the sender's start-up flush as soon as the blueprint outgrows them."""
    port = _closed_port()
    viewer = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import time, rerun as rr; r = rr.RecordingStream('viewer-stand-in'); "
            f"r.set_sinks(rr.GrpcServerSink(bind_ip='127.0.0.1', port={port})); time.sleep(600)",
        ]
    )
    end = time.monotonic() + 120
    while viewer_reachable(f"rerun+http://127.0.0.1:{port}/proxy") is not True and time.monotonic() < end:
        time.sleep(0.05)  # wait on the condition: imports can be slow on a busy machine
    HALFWAY.clear()

    def kill_at_halfway():
        HALFWAY.wait(300)
        viewer.kill()

    t = threading.Thread(target=kill_at_halfway, daemon=True)
    t.start()
    res = run(
        RunRequest(
            make_profile(SHORT_PROFILE, ["duration_s=3", "metrics.window_s=1", *RT_MARGINS]),
            controller="test_telemetry:_HalfwaySignal",
            realtime=True,
            out_dir=tmp_path / "r",
            rerun=f"connect=rerun+http://127.0.0.1:{port}/proxy",
            announce=lambda m: None,
        )
    )
    HALFWAY.set()
    t.join(5)
    viewer.kill()
    viewer.wait(30)
    assert res.outcome == "PASS", res.reason  # missed ticks are the machine's: the figures come from rig bench --rerun
    assert any("went away" in n for n in res.record["telemetry"]["notes"]), (
        res.record["telemetry"],
        res.record.get("telemetry_notes"),
    )
    _check_rrd_against_parquet(res.out_dir)


def _events_chunks(rrd_path):
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        chunks = RrdReader(str(rrd_path)).stream().to_chunks()
    return [c for c in chunks if c.entity_path.lstrip("/") == "supervisor/events"]


@pytest.mark.parametrize("realtime", [False, True])
def test_the_supervisor_log_holds_every_event_on_the_timeline(tmp_path, realtime):
    """No event is logged static: static text on the entity would hide every event logged on the timeline."""
    res = run(
        RunRequest(make_profile(SHORT_PROFILE, RT), realtime=realtime, out_dir=tmp_path / "r", announce=lambda m: None)
    )
    chunks = _events_chunks(res.out_dir / "run.rrd")
    assert chunks and not any(c.is_static for c in chunks)
    texts = [t[0] for c in chunks for t in c.to_record_batch().column("TextLog:text").to_pylist()]
    for ev in res.record["events"]:
        assert f"[{ev['state']}] {ev['message']}" in texts
    assert all("sim_time" in c.timeline_names for c in chunks)


def test_the_blueprint_opens_on_sim_time_with_legends_at_the_left(tmp_path):
    from rerun.chunk import RrdReader

    reader = RrdReader(str(save_blueprint(tmp_path / "rig.rbl")))
    chunks = reader.stream(store=reader.blueprints()[0]).to_chunks()
    panel = [c.to_record_batch() for c in chunks if c.entity_path == "/time_panel"]
    assert panel and panel[0].column("TimePanelBlueprint:timeline").to_pylist() == [["sim_time"]]
    corners = [
        c.to_record_batch().column("PlotLegend:corner").to_pylist()[0][0]
        for c in chunks
        if c.entity_path.endswith("/PlotLegend")
    ]
    import rerun.blueprint as rrb

    assert len(corners) == 10 and set(corners) == {int(rrb.components.Corner2D.LeftTop.value)}


@pytest.mark.system
def test_rerun_sdk_sink_messages_are_errors_only_unless_the_user_sets_rust_log():
    code = "import os, rig.run.telemetry; print(os.environ['RUST_LOG'])"
    env = {k: v for k, v in __import__("os").environ.items() if k != "RUST_LOG"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.strip() == "warn,re_sdk::log_sink=error"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**env, "RUST_LOG": "debug"}).stdout  # fmt: skip
    assert out.strip() == "debug"


def test_a_misspelt_rerun_mode_gets_a_suggestion():
    from rig.core.errors import InputError
    from rig.run.telemetry import Mode

    with pytest.raises(InputError, match=r"--rerun 'sav': expected one of off, save, .*; did you mean 'save'\?"):
        Mode.parse("sav")
    with pytest.raises(InputError, match=r"serve-web\[=IP\]$"):
        Mode.parse("zzz")
