"""rig.cli.check: rig check controller / backend — its options, a name that resolves to nothing (exit 2) against
one that fails its checks (exit 1), the text, --json and --junit, and how the armed run of a backend may move."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest
from helpers import one_line, rig

from rig.cli import build_parser
from rig.cli import check as cli_check
from rig.controllers import controller_names
from rig.drivers.base import RunSetup
from rig.tools.check.backend import Motion


def _args(*argv):
    return build_parser(["check"]).parse_args(["check", *map(str, argv)])


@pytest.mark.parametrize(
    "args, words",
    [
        (["controller", "baseline", "--ticks", "9"], "--ticks: must be >= 10, got 9"),
        (["controller", "lqr"], "unknown controller 'lqr'"),
        (["backend", "warp"], "unknown backend 'warp'; valid backends: "),
        (["controller", "baseline", "lqr"], "unknown controller 'lqr'"),  # before baseline is checked
        (["thing", "sim"], "argument kind: invalid choice: 'thing' (choose from 'controller', 'backend')"),
        (["controller"], "the following arguments are required: NAME"),
        (["controller", "baseline", "--ticks", "many"], "argument --ticks: invalid int value: 'many'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, words):
    r = rig("check", *args)
    assert words in one_line(r, 2) and r.stdout == ""


def test_a_controller_that_conforms_is_exit_0_with_a_line_per_check():
    r = rig("check", "controller", "baseline", "--ticks", "100")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "controller baseline: conforms"
    assert all(ln[:6] in ("  PASS", "  SKIP") for ln in lines[1:]) and len(lines) > 5
    assert any("100 ticks of random valid measurements" in ln for ln in lines)


def test_a_controller_that_fails_a_check_is_exit_1_naming_the_check():
    # helpers:FaultyController returns NaN on tick 500: a plugin that fails, not a name that resolves to nothing
    r = rig("check", "controller", "helpers:FaultyController", "--ticks", "600")
    assert r.returncode == 1, r.stderr
    assert r.stdout.startswith("controller helpers:FaultyController: DOES NOT CONFORM\n")
    assert "  FAIL  step() returns a finite command in [0, 10] V: tick 500: " in r.stdout


def test_json_is_one_report_per_name_and_junit_one_case_per_check(tmp_path):
    junit = tmp_path / "check.xml"
    r = rig("check", "controller", "baseline", "helpers:FaultyController", "--ticks", "600", "--json", "--junit",
            junit)  # fmt: skip
    assert r.returncode == 1, r.stderr
    reports = json.loads(r.stdout)
    assert [(x["kind"], x["target"], x["ok"]) for x in reports] == [
        ("controller", "baseline", True), ("controller", "helpers:FaultyController", False)]  # fmt: skip
    n_checks = sum(len(x["checks"]) for x in reports)
    n_failed = sum(c["status"] == "FAIL" for x in reports for c in x["checks"])
    root = ET.parse(junit).getroot()
    assert len(list(root.iter("testcase"))) == n_checks and len(list(root.iter("failure"))) == n_failed >= 1
    props = {p.get("name"): p.get("value") for p in root.iter("property")}
    assert props["kind"] == "controller" and props["names"] == "baseline,helpers:FaultyController"


def _ok():
    """A report that conforms."""

    class Report:
        ok = True

        def format(self):
            return "ok report"

    return Report()


def test_all_checks_every_registered_controller(monkeypatch, capsys):
    checked = []
    monkeypatch.setattr(cli_check, "check_controller", lambda name, ticks: checked.append((name, ticks)) or _ok())
    assert cli_check.cmd_check(_args("controller", "all", "--ticks", "50")) == 0
    assert checked == [(n, 50) for n in controller_names()]
    assert capsys.readouterr().out.count("ok report\n") == len(checked)


def test_a_backend_on_the_sim_and_over_the_virtual_bus_conforms():
    r = rig("check", "backend", "sim")
    assert r.returncode == 0 and r.stdout.startswith("backend sim: conforms\n"), r.stdout + r.stderr
    r = rig("check", "backend", "can", "-i", "virtual", "-c", "cli-check", "--emulator")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "backend can: conforms" in r.stdout and "options ['channel', 'emulator', 'interface']" in r.stdout


def test_without_bus_options_the_armed_run_is_the_default_motion():
    assert cli_check._motion(_args("backend", "sim"), "sim", None, None) == Motion()


def test_a_simulated_plant_behind_the_bus_moves_as_on_the_sim():
    a = _args("backend", "can", "-i", "virtual", "-c", "cli-check-m", "--emulator", "--allow-motion")
    motion = cli_check._motion(a, "can", cli_check.cli_can_options(a), None)
    assert motion == Motion() and not motion.real


def test_a_real_plant_moves_nothing_without_allow_motion_and_asks_nothing(tmp_path, capsys):
    st = tmp_path / "real.yaml"
    st.write_text("schema_version: 1\nname: real\nsimulated_plant: false\n"
                  "backend: {interface: virtual, channel: cli-check-real, emulator: true}\n")  # fmt: skip
    a = _args("backend", "can", "--station", st)
    station = cli_check.station_arg(a)
    motion = cli_check._motion(a, "can", cli_check.station_options(station), station)
    assert motion.real and not motion.allowed and motion.limits is not None
    assert capsys.readouterr().err == ""  # not armed: nothing moves, nothing to ask
    a = _args("backend", "can", "--station", st, "--allow-motion", "--yes")
    motion = cli_check._motion(a, "can", cli_check.station_options(station), station)
    assert motion.real and motion.allowed
    err = capsys.readouterr().err
    assert "rig: rig check backend can will drive a real cylinder" in err and "armed by --yes" in err
    assert f"a {cli_check.MOTION_STEP_V:g} V command from the centre for 0.15 s" in err


def test_the_setup_a_backend_is_checked_with():
    setup = cli_check._setup({"interface": "virtual"})
    assert isinstance(setup, RunSetup)
    assert (setup.period_s, setup.n_ticks, setup.seed, setup.x0_m) == (1e-3, 1, 0, 0.0)
    assert setup.options == {"interface": "virtual"} and setup.dist_x_m.shape == (1,)
