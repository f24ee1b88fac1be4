"""rig.cli.jog: rig jog's options refused before the bus opens, the move's report and record, the pulse's line, and
arming on a real plant. The bench is the DAQ emulator on python-can's in-process virtual bus (--emulator, or a
station declaring it a real plant): nothing real moves."""

from __future__ import annotations

import itertools
import os
import subprocess

import pytest
from helpers import one_line, read_signals, rig

from rig.cli import build_parser
from rig.cli import jog as cli_jog
from rig.record import files as records

_n = itertools.count()


def _bus() -> list[str]:
    return ["-i", "virtual", "-c", f"cli-jog-{next(_n)}-{os.getpid()}", "--emulator"]


@pytest.fixture
def unopened(monkeypatch):
    """Reading the position or pulsing the valve fails the test: a refusal must come before the bus opens."""
    fail = lambda *a, **kw: pytest.fail("the bus was opened")  # noqa: E731
    monkeypatch.setattr(cli_jog, "position_now", fail)
    monkeypatch.setattr(cli_jog, "run", fail)


@pytest.mark.parametrize(
    "args, words",
    [
        ([], "one of the arguments --to-m --pulse-v is required"),
        (["--to-m", "0.01", "--pulse-v", "0.3"], "argument --pulse-v: not allowed with argument --to-m"),
        (["--to-m", "0.01", "--tolerance-m", "0"], "--tolerance-m: must be > 0 and at most 0.05 m, got 0.0"),
        (["--to-m", "0.01", "--tolerance-m", "0.06"], "--tolerance-m: must be > 0 and at most 0.05 m, got 0.06"),
        (["--to-m", "nan"], "--to-m: expected a position in m, got nan"),
        (["--to-m", "1.5"], "--to-m: must be within ±1 m (and the plant's stroke), got 1.5 m"),
        (["--to-m", "0.5"], "reaches x = 500.0 mm"),  # within ±1 m, beyond the plant's stroke
        (["--to-m", "0.01", "--speed-mps", "0"], "--speed-mps: must be > 0 and at most "),
        (["--pulse-v", "0"], "--pulse-v: must be non-zero and within ±1 V of the centre, got 0.0"),
        (["--pulse-v", "1.5"], "--pulse-v: must be non-zero and within ±1 V of the centre, got 1.5"),
        (["--pulse-v", "0.3", "--pulse-ms", "0.5"], "--pulse-ms: must be >= 1 and at most "),
    ],
)
def test_bad_options_are_one_line_exit_2_before_anything_moves(unopened, tmp_path, args, words):
    out = tmp_path / "j"
    assert words in one_line(rig("jog", *_bus(), *args, "--out", out), 2)
    assert not out.exists()


def test_the_options_and_their_defaults():
    a = build_parser(["jog"]).parse_args(["jog", "--to-m", "0.01"])
    assert (a.to_m, a.pulse_v, a.pulse_ms, a.speed_mps, a.tolerance_m) == (
        0.01, None, 50.0, 0.01, cli_jog.JOG_TOLERANCE_M)  # fmt: skip
    assert (a.out, a.overwrite, a.quiet, a.yes, a.realtime, a.backend) == (None, False, False, False, False, None)
    assert a.handler is cli_jog.cmd_jog


def test_a_jog_moves_to_the_target_under_the_baseline_and_reports_the_run(tmp_path):
    out = tmp_path / "j"
    r = rig("jog", *_bus(), "--to-m", "0.005", "--speed-mps", "0.02", "--out", out)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("PASS: ") and lines[-1] == f"record: {out}"
    assert any(ln.startswith("  PASS  s1m_mm = ") for ln in lines)
    assert any(ln.startswith("  CAN virtual/cli-jog-") for ln in lines)  # over the bus, the emulator behind it
    rec = records.read_record(out)
    assert rec["controller"]["name"] == "baseline" and rec["outcome"] == "PASS"
    assert rec["profile"]["loaded"]["reference"]["positions_m"][-1] == 0.005
    assert read_signals(out)["y_x_m"][-1] == pytest.approx(0.005, abs=1e-3)
    # the same --out again is refused without --overwrite, before the bus opens
    assert str(out) in one_line(rig("jog", *_bus(), "--to-m", "0.005", "--out", out), 2)


def test_a_pulse_prints_how_far_the_piston_went():
    bus = _bus()
    r = rig("jog", *bus, "--pulse-v", "-0.3", "--pulse-ms", "20")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"pulse on virtual/{bus[3]}: 4.700 V for 20 ms, then the centre: the piston went from ")
    assert r.stdout.count("\n") == 1


def test_on_a_real_plant_a_pulse_without_a_terminal_needs_yes(tmp_path, monkeypatch):
    monkeypatch.setattr(cli_jog, "pulse", lambda *a, **kw: pytest.fail("pulsed without arming"))
    st = tmp_path / "real.yaml"
    ch = f"cli-jog-real-{os.getpid()}"
    st.write_text(f"schema_version: 1\nname: real\nsimulated_plant: false\n"
                  f"backend: {{interface: virtual, channel: {ch}, emulator: true}}\n")  # fmt: skip
    r = rig("jog", "--station", st, "--pulse-v", "0.3", stdin=subprocess.DEVNULL)
    line = one_line(r, 2)
    assert line.startswith("rig: error: rig jog: ") and "give --yes to arm it (nothing was opened)" in line
    assert r.stdout == ""


def test_a_pulse_out_of_bounds_is_refused_before_anyone_is_asked_to_arm(tmp_path, monkeypatch):
    # it printed the arming lines and "armed by --yes", and only then refused the pulse
    monkeypatch.setattr(cli_jog, "arm", lambda *a, **kw: pytest.fail("asked to arm for a pulse it then refused"))
    st = tmp_path / "real.yaml"
    st.write_text(f"schema_version: 1\nname: real\nsimulated_plant: false\n"
                  f"backend: {{interface: virtual, channel: cli-jog-oob-{os.getpid()}, emulator: true}}\n")  # fmt: skip
    r = rig("jog", "--station", st, "--pulse-v", "2", "--yes")
    assert "--pulse-v: must be non-zero and within ±1 V of the centre, got 2.0" in one_line(r, 2)
    assert r.stdout == ""
