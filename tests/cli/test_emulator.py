"""rig daq-emulator (rig/cli/emulator.py): its arguments checked, a bus it cannot open named in one line, what it
is built with and says while it serves (its serving cut to two SYNCs and a Ctrl-C: nothing runs for long)."""

from __future__ import annotations

import os
import signal

import pytest
from helpers import (
    one_line,
    rig,
)

from rig.cli import build_parser
from rig.cli import emulator as cli_emulator
from rig.plant.params import preset_names


@pytest.mark.parametrize(
    "args, words",
    [
        (["--payload-kg", "-5"], "payload_kg"),
        (["--duration-s", "nan"], "--duration-s"),
        (["--duration-s", "-1"], "--duration-s"),
        (["--seed", "-1"], "--seed"),
        (["--x0-m", "nan"], "x0_m"),
        (["--x0-m", "5"], "x0_m"),
    ],
)
def test_daq_emulator_arguments_are_checked(args, words):
    assert words in one_line(rig("daq-emulator", "-i", "virtual", "-c", "x", *args), 2)


def test_a_bus_the_emulator_cannot_open_is_one_line_naming_it():
    # no such interface on any machine (and no AF_CAN at all on some): a backend failure, exit 3, never a traceback;
    # with AF_CAN, python-can logs why itself: that goes into the one line, not before it
    r = rig("daq-emulator", "-i", "socketcan", "-c", "rig-nosuchcan0", "--duration-s", "1")
    assert "socketcan/rig-nosuchcan0: cannot open the bus" in one_line(r, 3)
    assert "internal error" not in r.stderr
    # a name the kernel cannot hold (16 characters; Linux's limit is 15) is bad input, before anything opens
    r = rig("daq-emulator", "-i", "socketcan", "-c", "rig-no-such-can0", "--duration-s", "1")
    assert "16 characters; a Linux interface name has at most 15" in one_line(r, 2)


# -- the module's own: rig.cli.emulator -----------------------------------------------------------------------------


@pytest.fixture
def served(monkeypatch):
    """The emulator's serving replaced by two SYNCs and then a Ctrl-C; what it was built with, and the SIGTERM
    handler while it served, are kept."""
    import can

    seen: dict = {}
    real_init = cli_emulator.DaqEmulator.__init__

    def init(self, cfg, params, period_s, n_ticks, seed, x0_m, faults=None, **kw):
        seen.update(cfg=cfg, params=params, period_s=period_s, n_ticks=n_ticks, seed=seed, x0_m=x0_m, faults=faults)
        real_init(self, cfg, params, period_s, n_ticks, seed, x0_m, faults, **kw)

    def serve_forever(self):
        seen["sigterm"] = signal.getsignal(signal.SIGTERM)
        seen["bus_open"] = self.bus is not None
        for counter in (0, 1):
            self.handle(can.Message(arbitration_id=self.codec.sync.frame_id, data=[counter], is_extended_id=False))
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_emulator.DaqEmulator, "__init__", init)
    monkeypatch.setattr(cli_emulator.DaqEmulator, "serve_forever", serve_forever)
    return seen


def test_the_emulator_options_and_their_defaults():
    a = build_parser(["daq-emulator"]).parse_args(["daq-emulator"])
    assert (a.preset, a.payload_kg, a.x0_m, a.seed, a.duration_s, a.faults) == ("faithful", 0.0, -0.09, 1, 3600.0, [])
    assert a.handler is cli_emulator.cmd_daq_emulator
    assert not hasattr(a, "emulator")  # it is the emulator: no --emulator of its own


def test_an_unknown_preset_is_one_line_naming_the_valid_ones():
    line = one_line(rig("daq-emulator", "-i", "virtual", "-c", "x", "--preset", "ideal"), 2)
    assert line == f"rig: error: --preset: unknown plant preset 'ideal'; valid presets: {', '.join(preset_names())}"


@pytest.mark.parametrize("fault", ["melt@10", "drop@", "drop@x:2"])
def test_a_bad_fault_is_one_line_naming_the_kinds(fault):
    assert f"--fault {fault!r}: expected KIND@TICK[:N]" in one_line(rig("daq-emulator", "-i", "virtual", "-c", "x",
                                                                          "--fault", fault), 2)  # fmt: skip


def test_a_duration_beyond_a_week_is_refused():
    assert "--duration-s" in one_line(rig("daq-emulator", "-i", "virtual", "-c", "x", "--duration-s", "604801"), 2)


def test_the_emulator_serves_until_ctrl_c_and_says_how_long(served):
    ch = f"cli-emulator-{os.getpid()}"
    r = rig("daq-emulator", "-i", "virtual", "-c", ch, "--preset", "realistic", "--seed", "3", "--payload-kg", "2",
            "--x0-m", "0.01", "--duration-s", "2.5", "--fault", "drop@100:3")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines() == [
        f"daq-emulator on virtual/{ch}: DAQ (daq.dbc), preset realistic, seed 3; Ctrl-C stops",
        "daq-emulator: stopped after 2 ticks",
    ]
    assert served["bus_open"] and served["sigterm"] is cli_emulator._interrupt  # SIGTERM stops it as Ctrl-C does
    assert (served["period_s"], served["n_ticks"], served["seed"], served["x0_m"]) == (0.001, 2500, 3, 0.01)
    assert served["params"].payload_kg == 2.0 and served["params"].x0_m == 0.01
    assert [(f.kind, f.tick, f.n) for f in served["faults"]] == [("drop", 100, 3)]
    assert served["cfg"]["interface"] == "virtual" and served["cfg"]["channel"] == ch


def test_a_stations_backend_name_is_not_an_option_of_the_emulator(served, tmp_path):
    st = tmp_path / "st.yaml"
    st.write_text(
        f"schema_version: 1\nname: st\nbackend: {{name: can, interface: virtual, channel: st-{os.getpid()}}}\n"
    )
    r = rig("daq-emulator", "--station", st)
    assert r.returncode == 0, r.stderr
    assert "name" not in served["cfg"] and served["cfg"]["channel"] == f"st-{os.getpid()}"


def test_sigterm_is_a_ctrl_c_to_the_emulator():
    with pytest.raises(KeyboardInterrupt):
        cli_emulator._interrupt(signal.SIGTERM, None)


@pytest.fixture
def served_canopen(monkeypatch):
    """The CANopen emulator's serving replaced by a look at the node it built, then a Ctrl-C."""
    seen: dict = {}

    def serve_forever(self):
        self.start()
        seen.update(node_id=self.node_id, serial=self.serial, state=self.nmt_state(), faults=self.faults)
        seen["serial_in_od"] = self.node.object_dictionary.read(0x1018, 4)
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_emulator.CANopenEmulator, "serve_forever", serve_forever)
    return seen


def test_the_canopen_emulator_takes_its_node_id_from_the_station_or_the_command_line(served_canopen, tmp_path):
    st = tmp_path / "co.yaml"
    st.write_text(f"name: co\nbackend: {{name: canopen, interface: virtual, channel: co-{os.getpid()}, node_id: 9, "
                  "channels: {}}\n")  # fmt: skip
    r = rig("daq-emulator", "--station", st, "--fault", "hbloss@10")
    assert r.returncode == 0, r.stderr
    assert f"virtual/co-{os.getpid()}: CANopen CiA 401 node 9, preset faithful" in r.stderr
    assert served_canopen["node_id"] == 9 and served_canopen["state"] == "PRE_OPERATIONAL"
    assert [f.kind for f in served_canopen["faults"]] == ["hbloss"]
    r = rig("daq-emulator", "--canopen", "-i", "virtual", "-c", f"co2-{os.getpid()}", "--node-id", "12",
            "--serial", "0xBEEF")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert served_canopen["node_id"] == 12 and served_canopen["serial_in_od"] == 0xBEEF


@pytest.mark.parametrize(
    "args, words",
    [
        (["--canopen", "--node-id", "0"], "--node-id: expected a CANopen node id (1..127), got 0"),
        (["--canopen", "--fault", "nocmd@3"], "--fault 'nocmd@3': expected KIND@TICK[:N] with KIND one of drop"),
        (["--demo-io", "--fault", "emcy@3"], "(the demo device's)"),
    ],
)
def test_the_other_devices_arguments_are_checked(args, words):
    assert words in one_line(rig("daq-emulator", "-i", "virtual", "-c", "x", *args), 2)
