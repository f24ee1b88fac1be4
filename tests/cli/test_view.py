"""rig.cli.view: rig view RUN_DIR... — the viewer command it prints with --print, a run without a recording refused
in one line, and without --print the recordings handed to the viewer. No viewer is ever started here: the one
that would be is replaced, and the path without a display refuses before it starts one."""

from __future__ import annotations

import subprocess
import sys

import pytest
from helpers import one_line, rig

from rig.cli import build_parser
from rig.cli import view as cli_view
from rig.run import viewer


@pytest.fixture
def recorded(tmp_path):
    """Two run directories with a run.rrd each (its content is the viewer's business, not rig view's)."""
    dirs = []
    for name in ("arc", "arnnc"):
        d = tmp_path / name
        d.mkdir()
        (d / "run.rrd").write_bytes(b"RRF2")
        dirs.append(d)
    return dirs


@pytest.fixture(autouse=True)
def no_viewer(monkeypatch):
    """Starting a process fails the test: rig view must not start a viewer here."""
    monkeypatch.setattr(subprocess, "call", lambda *a, **kw: pytest.fail(f"a viewer was started: {a}"))
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **kw: pytest.fail(f"a viewer was started: {a}"))


def test_print_prints_the_viewer_command_bound_to_loopback(recorded, tmp_path):
    rrd = tmp_path / "other.rrd"
    rrd.write_bytes(b"RRF2")
    r = rig("view", *recorded, rrd, "--print")
    assert r.returncode == 0, r.stderr
    assert r.stdout == " ".join([sys.executable, "-m", "rerun", "--bind", "127.0.0.1",
                                 *(str(d / "run.rrd") for d in recorded), str(rrd)]) + "\n"  # fmt: skip


def test_a_run_without_a_recording_is_one_line_naming_it(recorded, tmp_path):
    bare = tmp_path / "bare"
    bare.mkdir()
    line = one_line(rig("view", recorded[0], bare, "--print"), 2)
    assert line == f"rig: error: {bare}: no run.rrd (was the run made with --rerun off?)"
    missing = tmp_path / "missing.rrd"  # a recording named by its file
    assert one_line(rig("view", missing, "--print"), 2).startswith(f"rig: error: {missing}: no run.rrd")


def test_without_print_the_recordings_go_to_the_viewer(recorded, monkeypatch):
    opened = []
    monkeypatch.setattr(cli_view, "open_viewer", lambda runs: opened.append(runs) or 0)
    r = rig("view", *recorded)
    assert r.returncode == 0 and r.stdout == ""
    assert opened == [list(recorded)]


def test_with_no_display_it_says_where_to_open_them_and_starts_nothing(recorded, monkeypatch):
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    r = rig("view", recorded[0], env={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    line = one_line(r, 2)
    assert line.startswith("rig: error: rig view: no display here (DISPLAY is not set); copy the .rrd files")
    assert line.endswith(f"--bind 127.0.0.1 {recorded[0] / 'run.rrd'}")


def test_the_options():
    a = build_parser(["view"]).parse_args(["view", "a", "b.rrd"])
    assert [str(p) for p in a.runs] == ["a", "b.rrd"] and a.print_only is False and a.handler is cli_view.cmd_view
    assert "required: RUN_DIR" in one_line(rig("view"), 2)
