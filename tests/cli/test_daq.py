"""rig.cli.daq: rig daq ping and rig daq zero — the options they refuse before the bus opens, and what they print
and write. The DAQ is the emulator on python-can's in-process virtual bus (--emulator): nothing real is opened, and
the valve is never enabled."""

from __future__ import annotations

import itertools
import json
import os

import pytest
from helpers import one_line, rig

from rig.cli import build_parser
from rig.cli import daq as cli_daq
from rig.core.errors import InputError
from rig.profile.catalog import shipped

_n = itertools.count()


def _bus() -> list[str]:
    """The emulator on a virtual channel of its own."""
    return ["-i", "virtual", "-c", f"cli-daq-{next(_n)}-{os.getpid()}", "--emulator"]


@pytest.fixture
def no_bus(monkeypatch):
    """Any attempt to open the bench fails the test: a refusal must come first."""
    fail = lambda *a, **kw: pytest.fail("the bench was opened")  # noqa: E731
    monkeypatch.setattr(cli_daq, "bench_for", fail)


def _station_text(channel: str) -> str:
    """A station file of the emulator on a virtual channel."""
    return f"schema_version: 1\nname: bench\nbackend: {{interface: virtual, channel: {channel}, emulator: true}}\n"


def _args(*argv):
    return build_parser(["daq"]).parse_args(["daq", *map(str, argv)])


def test_daq_alone_prints_its_help_and_exit_2():
    r = rig("daq")
    assert r.returncode == 2 and r.stdout.startswith("usage: rig daq [-h] COMMAND ...")
    assert "ping" in r.stdout and "zero" in r.stdout and "never enable the valve" in r.stdout


def test_an_unknown_daq_command_gets_a_suggestion():
    assert "invalid choice: 'pong' (choose from 'ping', 'zero', 'scan'); did you mean 'ping'?" in one_line(
        rig("daq", "pong"), 2
    )


def test_the_options_and_their_defaults():
    a = _args("ping")
    assert (a.daq_command, a.count, a.json, a.emulator) == ("ping", 20, False, False) and a.handler is cli_daq.cmd_ping
    a = _args("zero")
    assert (a.position_m, a.pressure_pa, a.hold_s, a.timeout_s, a.dry_run) == (None, None, 1.0, 20.0, False)
    assert a.handler is cli_daq.cmd_zero


@pytest.mark.parametrize("count", ["0", "100001", "-3"])
def test_ping_refuses_a_count_out_of_range_before_the_bus_opens(no_bus, count):
    line = one_line(rig("daq", "ping", *_bus(), "--count", count), 2)
    assert line == f"rig: error: --count: must be between 1 and 100000, got {count}"


@pytest.mark.parametrize(
    "args, words",
    [
        (["--position-m", "nan"], "--position-m: expected a number, got nan"),
        (["--pressure-pa", "inf"], "--pressure-pa: expected a number, got inf"),
        ([], "rig daq zero: give --position-m and/or --pressure-pa: what the sensors should read now"),
        (["--pressure-pa", "-1"], "--pressure-pa: expected an absolute pressure in Pa (0 … 1.2e6), got -1"),
        (["--pressure-pa", "2e6"], "--pressure-pa: expected an absolute pressure in Pa (0 … 1.2e6), got 2e+06"),
        (["--position-m", "0", "--hold-s", "0.01"], "--hold-s: must be between 0.05 and 60 s, got 0.01"),
        (["--position-m", "0", "--hold-s", "61"], "--hold-s: must be between 0.05 and 60 s"),
        (["--position-m", "0", "--hold-s", "2", "--timeout-s", "1"], "--timeout-s: must be between --hold-s and 600"),
        (["--position-m", "0", "--timeout-s", "601"], "--timeout-s: must be between --hold-s and 600 s, got 601.0"),
        (["--position-m", "0"], "rig daq zero: writes the offsets into a station file: give --station FILE"),
    ],
)
def test_zero_refuses_bad_options_before_the_bus_opens(no_bus, args, words):
    assert words in one_line(rig("daq", "zero", *_bus(), *args), 2)


def test_zero_refuses_a_shipped_station_before_measuring(no_bus):
    st = shipped("stations/virtual_demo")  # the installed package's, wherever it is
    assert "a station shipped with the rig; copy it" in one_line(rig("daq", "zero", "--station", st,
                                                                     "--position-m", "0"), 2)  # fmt: skip


def test_ping_prints_the_daq_and_that_the_valve_was_never_enabled():
    bus = _bus()
    r = rig("daq", "ping", *bus, "--count", "5")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith(f"DAQ on virtual/{bus[3]} ((no station file)): heartbeat ")
    assert any(ln.startswith("  SENSOR   x ") for ln in lines)
    assert any(ln.startswith("  SYNC → SENSOR round trip over 5 SYNCs: ") for ln in lines)
    assert lines[-1] == "  valve    never enabled: every VALVE_CMD centred (5.0 V) with enable 0"


def test_ping_json_has_the_figures():
    r = rig("daq", "ping", *_bus(), "--count", "3", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["syncs"] == 3 and d["counts"]["stale_ticks"] == 0 and d["sensor"]["status_valve_enabled"] == 0
    assert d["bus"]["interface"] == "virtual"


def test_zero_dry_run_measures_and_prints_the_offsets_and_writes_nothing(tmp_path):
    st = tmp_path / "bench.yaml"
    text = _station_text(f"cli-daq-z-{os.getpid()}")
    st.write_text(text)
    r = rig("daq", "zero", "--station", st, "--position-m", "0.001", "--hold-s", "0.05", "--dry-run")
    assert r.returncode == 0, r.stderr
    first, second = r.stdout.splitlines()
    assert first.startswith(f"at rest on virtual/cli-daq-z-{os.getpid()} after ") and ", pa " in first
    assert second.startswith("offsets: position -1.0000 mm, pa +0.0 Pa, pb +0.0 Pa")
    assert "→" not in second  # nothing written, and it says no file
    assert st.read_text() == text


def test_zero_json_is_the_zero_and_the_settled_figures(tmp_path):
    r = rig("daq", "zero", *_bus(), "--position-m", "0", "--hold-s", "0.05", "--dry-run", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["settled"]["settled"] is True and d["zero"]["pa_pa"] == 0.0
    assert d["zero"]["position_m"] == pytest.approx(d["settled"]["position_m"], abs=1e-12)


def test_zero_writes_the_station_file(tmp_path):
    st = tmp_path / "bench.yaml"
    text = _station_text(f"cli-daq-w-{os.getpid()}")
    st.write_text(text)
    r = rig("daq", "zero", "--station", st, "--position-m", "0", "--hold-s", "0.05")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1].endswith(f"  → {st} (zero:)")
    assert st.read_text().startswith(text) and "\nzero: {position_m: " in st.read_text()


def test_the_handlers_refuse_without_parsing(no_bus):
    with pytest.raises(InputError, match="--count"):
        cli_daq.cmd_ping(_args("ping", "--count", "0"))
    with pytest.raises(InputError, match="--position-m and/or --pressure-pa"):
        cli_daq.cmd_zero(_args("zero", "--dry-run"))
