"""The shipped conformance checkers: every registered controller passes; each deliberately broken one fails on the
check that names its fault, from Python and from ``rig check``."""

from __future__ import annotations

import json

import pytest
from helpers import rig

from rig.controllers import controller_names
from rig.tools.check import Report, run_checks
from rig.tools.check.controller import ControllerUnderTest, check_controller, check_no_clock_reads
from rig.tools.check.report import FAIL, PASS
from rig.tools.check.runner import Stop, check


@pytest.mark.parametrize("name", controller_names())
def test_every_registered_controller_conforms(name):
    rep = check_controller(name, ticks=2000)
    assert rep.ok, rep.format()


@pytest.mark.parametrize(
    "target, failing",
    [
        ("broken_plugins:ClockReader", "reads no clock"),
        ("broken_plugins:OutOfRange", "step() returns a finite command in [0, 10] V"),
        ("broken_plugins:Forgetful", "reset(), then the same inputs"),
        ("broken_plugins:Slow", "step() cost within the period"),
    ],
)
def test_the_checker_catches_a_broken_controller(target, failing):
    rep = check_controller(target, ticks=300 if "Slow" not in target else 50)
    assert not rep.ok
    assert [c.name for c in rep.checks if c.status == FAIL] and any(
        c.name.startswith(failing) for c in rep.checks if c.status == FAIL
    ), rep.format()


def test_an_unknown_or_unimportable_target_is_one_failed_check():
    rep = check_controller("no_such_module:Nope")
    assert not rep.ok and "cannot import no_such_module" in rep.checks[0].detail


def test_rig_check_passes_the_shipped_ones_and_fails_a_broken_one_clearly():
    ok = rig("check", "controller", "arnnc", "--json")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert json.loads(ok.stdout)[0]["ok"] is True
    bad = rig("check", "backend", "broken_plugins:NoSafeCommand")
    assert bad.returncode == 1
    assert "DOES NOT CONFORM" in bad.stdout
    assert "FAIL  disarm() sends the safe command 5 V" in bad.stdout
    assert "Traceback" not in bad.stdout + bad.stderr
    typo = rig("check", "backend", "nosuch")
    assert typo.returncode == 2 and "unknown backend 'nosuch'" in typo.stderr and not typo.stdout


def test_each_check_runs_on_its_own_and_names_its_fault():
    """A check is an importable function of the controller under test: called alone it gives its one Check."""
    clock = ControllerUnderTest.build("broken_plugins:ClockReader", None, 1e-3, 300, 0, measure_cost=False)
    got = check_no_clock_reads(clock)
    assert (got.name, got.status) == ("reads no clock in step() and reset()", FAIL)
    assert "time.perf_counter" in got.detail
    fine = ControllerUnderTest.build("baseline", None, 1e-3, 300, 0, measure_cost=False)
    assert check_no_clock_reads(fine).status == PASS


def test_the_runner_turns_a_raise_into_that_checks_failure_and_a_stop_into_the_end():
    @check("raises")
    def raises(s):
        raise RuntimeError("plugin bug")

    @check("stops")
    def stops(s):
        raise Stop("stops", "nothing after this can run")

    @check("passes")
    def passes(s):
        return True, "fine"

    rep = run_checks(Report("controller", "x"), None, [raises, passes, stops, passes])
    assert [(c.name, c.status, c.detail) for c in rep.checks] == [
        ("raises", FAIL, "RuntimeError: plugin bug"),
        ("passes", PASS, "fine"),
        ("stops", FAIL, "nothing after this can run"),
    ]
