"""Conformance checkers for controllers and backends, shipped with the rig (as Gymnasium ships ``check_env``).

``rig check controller NAME`` / ``rig check backend NAME`` run them from the command line; the test suite runs them
over every registered implementation; an outside author runs them on a plugin before the bench does::

    from rig.tools.check import check_controller
    report = check_controller("mypkg.law:MyLaw")
    assert report.ok, report.format()

Each check is one :class:`Check` with a status (PASS, FAIL or SKIP) and a one-line detail. A checker never raises
for a misbehaving implementation: what it raised is the failure's detail.
"""

from rig.tools.check.backend import check_backend
from rig.tools.check.controller import check_controller
from rig.tools.check.report import Check, Report

__all__ = ["Check", "Report", "check_backend", "check_controller"]
