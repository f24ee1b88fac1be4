"""The rig as a pytest plugin: ``pytest --rig-suite SUITE`` makes every profile × controller of a suite file a test
item, so a CI gets ``-k``, ``--maxfail``, ``--junitxml``, pytest-xdist and its own reporting from the tool it runs
already. Registered through the ``pytest11`` entry point; nothing of the rig is imported until the option is used.

The verdict follows the exit-status contract (README "Exit status"): a run that ends FAIL — a criterion, or the
controller under test drove the rig into an interlock — is a test **failure**; a run that ends ERROR — the bench,
the bus, the disk, a bug — is a test **error** (the run happens in the item's setup, so pytest reports it as one);
a run stopped by Ctrl-C or SIGTERM stops the session as pytest's own interrupt does, its record written.

Each item's report carries the run directory, the outcome, the seed and the record's metrics as
``user_properties`` (``<property>`` elements in pytest's JUnit XML); with pytest-html (``--html``), the run's figure,
its ``rig report`` page and its record as links in the Links column.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

#: where the runs go when --rig-out is not given; set once by the controlling process so that pytest-xdist's workers
#: (started after ``pytest_configure`` with its environment) write into the same directory
_OUT_ENV = "RIG_PYTEST_OUT"
#: the suites given with --rig-suite, loaded once, by resolved path
_SUITES = pytest.StashKey[dict[Path, Any]]()


def pytest_addoption(parser: pytest.Parser) -> None:
    g = parser.getgroup("rig", "servo-pneumatic HIL rig (suites as tests)")
    g.addoption(
        "--rig-suite",
        action="append",
        default=[],
        metavar="SUITE",
        help="a suite YAML file, or a shipped one by name (paper/suite): each profile × controller is a test item "
        "(repeatable; without test paths on the command line only the suites are collected)",
    )
    g.addoption(
        "--rig-controllers", metavar="A,B", default=None, help="controllers to run (default: each suite's list)"
    )
    g.addoption("--rig-seed", type=int, default=None, metavar="N", help="seed of every run (default: the profile's)")
    g.addoption(
        "--rig-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an override of every profile, as rig suite --set (repeatable)",
    )
    g.addoption(
        "--rig-out",
        metavar="DIR",
        default=None,
        help="directory of the run records (default: a new logs/pytest/<suite>-<UTC stamp>)",
    )


def pytest_configure(config: pytest.Config) -> None:
    given = config.getoption("rig_suite")
    config.stash[_SUITES] = suites = _load_suites(config, given) if given else {}
    if not suites:
        return
    if config.args_source != pytest.Config.ArgsSource.ARGS:
        config.args[:] = []  # no test paths given: the suites alone, not the project's testpaths or the cwd
    config.args.extend(str(p) for p in suites if str(p) not in config.args)
    if config.getoption("rig_out") is None and _OUT_ENV not in os.environ:
        from rig.core.naming import stamped_dir

        os.environ[_OUT_ENV] = str(stamped_dir("pytest", "-".join(s.spec.name for s in suites.values())))


def _load_suites(config: pytest.Config, given: list[str]) -> dict[Path, Any]:
    """Every --rig-suite loaded (its profiles validated), --rig-controllers and --rig-out checked, before anything is
    collected; bad input is pytest's one-line usage error."""
    from rig.batch.suite import load_suite
    from rig.controllers import controller_class
    from rig.core.errors import RigError
    from rig.core.formats import comma_names
    from rig.core.writable import cannot_write_in
    from rig.profile.catalog import spec_path

    out = config.getoption("rig_out")
    why = cannot_write_in(out) if out is not None else None
    if why is not None:  # else every item would error at its setup, the run records nowhere
        raise pytest.UsageError(f"--rig-out {out}: {why}")

    suites = {}
    for text in given:
        path = spec_path(text)
        if not path.is_file():
            raise pytest.UsageError(f"--rig-suite {text}: no such file, and no shipped suite of that name (rig list)")
        try:
            suites[path.resolve()] = load_suite(path, tuple(config.getoption("rig_set")))
        except RigError as e:
            raise pytest.UsageError(str(e)) from None
    try:
        controllers = comma_names(config.getoption("rig_controllers"), "--rig-controllers", "controller names")
    except RigError as e:
        raise pytest.UsageError(str(e)) from None
    for c in controllers or ():
        try:
            controller_class(c)
        except RigError as e:
            raise pytest.UsageError(f"--rig-controllers: {e}") from None
    return suites


def _controllers(config: pytest.Config) -> list[str] | None:
    """--rig-controllers' names (None: each suite's own); checked by :func:`_load_suites`."""
    from rig.core.formats import comma_names

    return comma_names(config.getoption("rig_controllers"), "--rig-controllers", "controller names")


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    suite = parent.config.stash.get(_SUITES, {}).get(file_path.resolve())
    if suite is None:
        return None
    # the node id names the suite, not where its file is: JUnit's classname is then rig.SUITE.PROFILE
    return SuiteFile.from_parent(parent, path=file_path, nodeid=f"rig.{suite.spec.name}", suite=suite)


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    if config.stash.get(_SUITES, {}) and not hasattr(config, "workerinput"):
        terminalreporter.write_line(f"rig: run records under {_out_root(config)}")


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    report = yield
    if isinstance(item, RunItem) and call.excinfo is not None and isinstance(call.excinfo.value, RunError):
        report.longrepr = item.repr_failure(call.excinfo)  # pytest gives a setup error its traceback: the words
    if isinstance(item, RunItem) and item.row.get("out_dir") and _html_extras(item, call.when):
        report.extras = [*getattr(report, "extras", []), *_run_extras(Path(item.row["out_dir"]))]
    return report


def _html_extras(item: RunItem, when: str) -> bool:
    """Whether this phase's report gets the run's files as pytest-html extras: with pytest-html active, once a
    run (its call, or its setup when the run ended ERROR there and has no call)."""
    manager = getattr(item.config, "pluginmanager", None)
    if manager is None or manager.getplugin("html") is None:
        return False
    return when == "call" or (when == "setup" and item.row.get("outcome") not in ("PASS", "FAIL"))


def _run_extras(out_dir: Path) -> list[Any]:
    """The run's figure, its report page and its record as pytest-html extras (links to the files; the figure
    and the page written now if they are not there). Never raises: a figure that cannot be drawn is left out."""
    from pytest_html import extras

    from rig.analysis.report import REPORT_HTML, write_report

    out = []
    plot = out_dir / "plot.png"
    try:
        if not plot.is_file():
            from rig.analysis.plots import run_figure
            from rig.record.read import open_run

            run_figure([open_run(out_dir)], plot, dpi=80)
        out.append(extras.url(plot.resolve().as_uri(), name="plot"))
    except Exception:  # noqa: BLE001, S110 - a run without signals has no figure; its page says why
        pass
    try:
        write_report(out_dir)
        out.append(extras.url((out_dir / REPORT_HTML).resolve().as_uri(), name="report"))
    except Exception:  # noqa: BLE001, S110 - the record's link stays
        pass
    out.append(extras.url((out_dir / "record.json").resolve().as_uri(), name="record"))
    return out


def _out_root(config: pytest.Config) -> Path:
    given = config.getoption("rig_out")
    return Path(given if given is not None else os.environ[_OUT_ENV])


class SuiteFile(pytest.File):
    """A suite file: one :class:`ProfileNode` per profile, in the suite's order."""

    def __init__(self, *, suite: Any, **kw: Any) -> None:
        super().__init__(**kw)
        self.suite = suite

    def collect(self) -> Iterator[pytest.Collector]:
        suite = self.suite
        controllers = _controllers(self.config) or suite.spec.controllers
        for prof in suite.profiles:
            yield ProfileNode.from_parent(self, name=prof.name, suite=suite, profile=prof, controllers=controllers)


class ProfileNode(pytest.Collector):
    """One profile of a suite: one :class:`RunItem` per controller (node ids ``SUITE::PROFILE::CONTROLLER``, so
    JUnit's classname is the suite and profile and its name the controller)."""

    def __init__(self, *, suite: Any, profile: Any, controllers: list[str], **kw: Any) -> None:
        super().__init__(**kw)
        self.suite, self.profile, self.controllers = suite, profile, controllers

    def collect(self) -> Iterator[pytest.Item]:
        for c in self.controllers:
            yield RunItem.from_parent(self, name=c, suite=self.suite, profile=self.profile, controller=c)


class RunVerdict(Exception):
    """A run that ended FAIL: the verdict on the controller under test."""


class RunError(Exception):
    """A run that ended ERROR: the bench or the rig failed, not the controller."""


class RunItem(pytest.Item):
    """One profile × controller: the run in setup (an ERROR there is a test error), its verdict in the call."""

    def __init__(self, *, suite: Any, profile: Any, controller: str, **kw: Any) -> None:
        super().__init__(**kw)
        self.suite, self.profile, self.controller = suite, profile, controller
        self.row: dict[str, Any] = {}

    def setup(self) -> None:
        from rig.batch.jobs import suite_job
        from rig.batch.suite import case_args
        from rig.record.schema import Outcome

        seed = self.config.getoption("rig_seed")
        out = _out_root(self.config) / self.suite.spec.name
        args = case_args(self.suite, self.profile, self.controller, out, seed, "off", False)
        self.row = suite_job(*args)
        self.user_properties += [
            ("record", self.row["out_dir"]),
            ("outcome", str(self.row["outcome"])),  # plain text: xdist sends the properties between processes
            ("seed", "" if seed is None else str(seed)),
            ("controller", self.controller),
            ("profile", self.profile.name),
        ]
        self.user_properties += [(k, "" if v is None else str(v)) for k, v in sorted(self.row["metrics"].items())]
        if self.row["outcome"] == Outcome.ABORTED:
            raise KeyboardInterrupt(self.row["reason"])  # the session stops, as on pytest's own Ctrl-C
        if self.row["outcome"] != Outcome.PASS and self.row["outcome"] != Outcome.FAIL:
            raise RunError(f"{self.row['outcome']}: {self.row['reason']}")

    def runtest(self) -> None:
        from rig.record.schema import Outcome

        if self.row["outcome"] == Outcome.FAIL:
            raise RunVerdict(self.row["reason"])

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> str:
        if isinstance(excinfo.value, (RunVerdict, RunError)):
            kind = "FAIL" if isinstance(excinfo.value, RunVerdict) else ""
            head = f"{kind}: {excinfo.value}" if kind else str(excinfo.value)
            return f"{head}\nrecord: {self.row.get('out_dir', '')}"
        return str(super().repr_failure(excinfo, style))

    def reportinfo(self) -> tuple[Path, int | None, str]:
        return self.path, None, f"{self.suite.spec.name}: {self.profile.name} × {self.controller}"
