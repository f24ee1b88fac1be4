"""The Rerun viewer the rig starts (rig/run/viewer.py): bound to loopback. No viewer is started here (no display)."""

from __future__ import annotations

import subprocess

from helpers import rig

# ---------------------------------------------------------------------------------------------------------------
# 4. a viewer the rig starts listens on loopback only (no viewer is started here: there is no display)


def test_rig_view_starts_the_viewer_bound_to_loopback(tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "run.rrd").write_bytes(b"")
    r = rig("view", tmp_path / "r", "--print")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[1:] == ["-m", "rerun", "--bind", "127.0.0.1", str(tmp_path / "r" / "run.rrd")]


def test_rerun_spawn_starts_a_viewer_bound_to_loopback_not_rr_spawn(tmp_path, monkeypatch):

    import rerun as rr

    from rig.run import telemetry

    started = []

    def rr_spawn(**kw):
        raise AssertionError("rr.spawn takes no bind address: its viewer listens on 0.0.0.0:9876")

    monkeypatch.setattr(rr, "spawn", rr_spawn)
    monkeypatch.setattr(subprocess, "Popen", lambda cmd, **kw: started.append((cmd, kw)))
    monkeypatch.setattr(telemetry, "viewer_reachable", lambda url, timeout_s=0.2: bool(started))
    monkeypatch.setattr(rr, "GrpcSink", lambda url: rr.FileSink(str(tmp_path / "grpc.rrd")))  # no viewer to reach
    notes: list[str] = []
    rec, address = telemetry.open_recording("t", tmp_path / "run.rrd", telemetry.Mode.parse("spawn"), print, notes)
    rec.disconnect()
    ((cmd, kw),) = started
    assert cmd[1:] == ["-m", "rerun", "--bind", "127.0.0.1", "--port", "9876"] and kw["start_new_session"]
    assert address == "rerun+http://127.0.0.1:9876/proxy" and not notes
