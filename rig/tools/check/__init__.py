"""Conformance checkers for controllers and backends, shipped with the rig (as Gymnasium ships ``check_env``).

``rig check controller NAME`` / ``rig check backend NAME`` run them from the command line; the test suite runs them
over every registered implementation; an outside author runs them on a plugin before the bench does::

    from rig.tools.check import check_controller
    report = check_controller("mypkg.law:MyLaw")
    assert report.ok, report.format()

Each check is a small ``check_*`` function (:mod:`.controller`, :mod:`.backend`) that gives one :class:`Check`, a
status (PASS, FAIL or SKIP) and a one-line detail; :func:`run_checks` (:mod:`.runner`) runs a list of them and builds
the :class:`Report`. A checker never raises for a misbehaving implementation: what it raised is the failure's detail.
"""

from rig.tools.check.backend import check_backend
from rig.tools.check.controller import check_controller
from rig.tools.check.report import Check, Report
from rig.tools.check.runner import run_checks

__all__ = ["Check", "Report", "check_backend", "check_controller", "run_checks"]
