"""The pytest plugin's hooks and items, called directly (rig/tools/pytest_plugin.py): which paths a session
collects with --rig-suite, where the runs go (one directory for xdist's workers), the items a suite file becomes,
and an item's run in its setup — its record and metrics as the report's properties, FAIL a failure, ERROR an
error in the run's own words, ABORTED the session's interrupt. tests/tools/test_pytest_plugin.py runs the plugin in
a pytest of its own; here a config is built by the test and each run is one second on the sim."""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import pytest
from helpers import SHORT_PROFILE, FaultyController

from rig.batch.suite import load_suite
from rig.core.naming import LOGS_DIR
from rig.tools import pytest_plugin as plugin


class Config:
    """What the plugin asks of pytest's config: its options, stash and command-line paths."""

    def __init__(self, args=(), source=pytest.Config.ArgsSource.INVOCATION_DIR, **options):
        self.options = {
            "rig_suite": [],
            "rig_controllers": None,
            "rig_seed": None,
            "rig_set": [],
            "rig_out": None,
            **options,
        }
        self.stash = pytest.Stash()
        self.args = list(args)
        self.args_source = source

    def getoption(self, name):
        return self.options[name]


@pytest.fixture
def suite_file(tmp_path):
    (tmp_path / "ok.yaml").write_text(SHORT_PROFILE)
    (tmp_path / "two.yaml").write_text(SHORT_PROFILE.replace("name: short", "name: two"))
    p = tmp_path / "t.yaml"
    p.write_text("schema_version: 1\nname: t\ncontrollers: [baseline, drc]\nprofiles: [ok.yaml, two.yaml]\n")
    return p


@pytest.fixture
def no_out_env(monkeypatch):
    """No run directory chosen by a controlling process yet; whatever the plugin sets is undone afterwards."""
    monkeypatch.setenv(plugin._OUT_ENV, "unset")
    monkeypatch.delenv(plugin._OUT_ENV)


def test_without_a_suite_the_plugin_changes_nothing(no_out_env):
    config = Config(args=["tests"])
    plugin.pytest_configure(config)
    assert config.stash[plugin._SUITES] == {} and config.args == ["tests"] and plugin._OUT_ENV not in os.environ


def test_a_suite_without_test_paths_is_all_that_is_collected_and_its_runs_go_under_logs(suite_file, no_out_env):
    config = Config(args=["tests"], rig_suite=[str(suite_file)])  # the project's testpaths, not typed
    plugin.pytest_configure(config)
    assert config.args == [str(suite_file.resolve())]
    assert list(config.stash[plugin._SUITES]) == [suite_file.resolve()]
    # chosen once, by the controlling process, for the workers it starts (they inherit its environment)
    out = Path(os.environ[plugin._OUT_ENV])
    assert out.parent == LOGS_DIR and out.name.endswith("_pytest_t") and not out.exists()
    assert plugin._out_root(config) == out


def test_test_paths_typed_are_kept_beside_the_suite_and_rig_out_is_where_runs_go(suite_file, no_out_env, tmp_path):
    config = Config(
        args=["test_x.py", str(suite_file.resolve())],
        source=pytest.Config.ArgsSource.ARGS,
        rig_suite=[str(suite_file)],
        rig_out=str(tmp_path / "out"),
    )
    plugin.pytest_configure(config)
    assert config.args == ["test_x.py", str(suite_file.resolve())]  # not twice
    assert plugin._OUT_ENV not in os.environ and plugin._out_root(config) == tmp_path / "out"


@pytest.mark.parametrize(
    ("options", "words"),
    [
        ({"rig_suite": ["nosuch"]}, "--rig-suite nosuch: no such file, and no shipped suite of that name (rig list)"),
        ({"rig_controllers": "baseline,arx"}, "--rig-controllers: unknown controller 'arx'"),
        ({"rig_controllers": " , "}, "--rig-controllers: expected controller names, comma-separated, got ' , '"),
    ],
)
def test_bad_options_are_pytest_usage_errors_before_anything_is_collected(suite_file, options, words):
    config = Config(**{"rig_suite": [str(suite_file)], **options})
    with pytest.raises(pytest.UsageError) as e:
        plugin._load_suites(config, config.getoption("rig_suite"))
    assert str(e.value).startswith(words)


def test_a_rig_out_that_is_a_file_is_refused(suite_file):
    config = Config(rig_suite=[str(suite_file)], rig_out=str(suite_file))
    with pytest.raises(pytest.UsageError, match=rf"^--rig-out {suite_file}: not a directory$"):
        plugin._load_suites(config, [str(suite_file)])


def test_only_a_given_suites_file_is_collected_by_the_plugin(suite_file):
    parent = SimpleNamespace(config=Config())
    parent.config.stash[plugin._SUITES] = {}
    assert plugin.pytest_collect_file(suite_file, parent) is None  # not given: another plugin's, or nobody's


def test_the_controllers_are_the_options_else_each_suites_own():
    assert plugin._controllers(Config(rig_controllers="arc, drc")) == ["arc", "drc"]
    assert plugin._controllers(Config()) is None


def test_the_records_directory_is_named_once_at_the_end_by_the_controlling_process(tmp_path):
    lines = []
    reporter = SimpleNamespace(write_line=lines.append)
    config = Config(rig_out=str(tmp_path))
    config.stash[plugin._SUITES] = {Path("t.yaml"): object()}
    plugin.pytest_terminal_summary(reporter, config)
    config.workerinput = {}  # an xdist worker: its controller says it
    plugin.pytest_terminal_summary(reporter, config)
    assert lines == [f"rig: run records under {tmp_path}"]


# -- an item's run -----------------------------------------------------------------------------------------------------


def _item(suite_file, tmp_path, controller: str, seed: int | None = 3) -> plugin.RunItem:
    """A RunItem of the suite's first profile, as collection makes it but without a session around it."""
    suite = load_suite(suite_file, ("duration_s=1", "metrics.window_s=0.5"))
    item = object.__new__(plugin.RunItem)  # pytest's node machinery is the subprocess tests'
    item.config = Config(rig_out=str(tmp_path / "out"), rig_seed=seed)
    item.suite, item.profile, item.controller, item.row, item.user_properties = (
        suite,
        suite.profiles[0],
        controller,
        {},
        [],
    )
    item.path = suite_file
    return item


def test_a_passing_run_records_itself_in_the_reports_properties(suite_file, tmp_path):
    item = _item(suite_file, tmp_path, "baseline")
    item.setup()
    item.runtest()  # PASS: nothing raised
    props = dict(item.user_properties)
    assert props["outcome"] == "PASS" and props["seed"] == "3" and props["controller"] == "baseline"
    assert props["profile"] == "short" and Path(props["record"]) == tmp_path / "out" / "t" / "short_baseline"
    assert (Path(props["record"]) / "record.json").is_file()
    assert float(props["s1rms_mm"]) == item.row["metrics"]["s1rms_mm"]
    metric_keys = [k for k, _ in item.user_properties[5:]]
    assert metric_keys == sorted(item.row["metrics"])  # every metric, sorted, as text ("" for none)
    assert all(isinstance(v, str) for _, v in item.user_properties)  # xdist sends them between processes
    assert item.reportinfo() == (suite_file, None, "t: short × baseline")


def test_a_run_that_fails_is_a_test_failure_in_the_runs_words(suite_file, tmp_path, monkeypatch):
    monkeypatch.setattr(FaultyController, "fault", "nan")  # a non-finite command: the controller's FAIL
    item = _item(suite_file, tmp_path, "helpers:FaultyController", seed=None)
    item.setup()  # the run happened, and ran to its verdict
    assert dict(item.user_properties)["seed"] == "" and item.row["outcome"] == "FAIL"
    with pytest.raises(plugin.RunVerdict) as e:
        item.runtest()
    text = item.repr_failure(pytest.ExceptionInfo.from_exception(e.value))
    assert text == f"FAIL: {item.row['reason']}\nrecord: {item.row['out_dir']}"


def test_a_run_that_errs_is_a_setup_error_with_no_traceback(suite_file, tmp_path, monkeypatch):
    monkeypatch.setattr(FaultyController, "fault", "bug")
    item = _item(suite_file, tmp_path, "helpers:FaultyController")
    with pytest.raises(plugin.RunError) as e:
        item.setup()
    assert str(e.value) == "ERROR: ZeroDivisionError: controller bug"
    excinfo = pytest.ExceptionInfo.from_exception(e.value)
    assert item.repr_failure(excinfo) == f"ERROR: ZeroDivisionError: controller bug\nrecord: {item.row['out_dir']}"
    # pytest would report the setup's traceback: the plugin puts the run's words in its place
    report = SimpleNamespace(longrepr="Traceback (most recent call last): ...")
    hook = plugin.pytest_runtest_makereport(item, SimpleNamespace(excinfo=excinfo, when="setup"))
    next(hook)
    with pytest.raises(StopIteration) as done:
        hook.send(report)
    assert done.value.value is report and report.longrepr == item.repr_failure(excinfo)


def test_a_run_stopped_by_ctrl_c_stops_the_session(suite_file, tmp_path, monkeypatch):
    monkeypatch.setattr(FaultyController, "fault", "interrupt")
    item = _item(suite_file, tmp_path, "helpers:FaultyController")
    with pytest.raises(KeyboardInterrupt):
        item.setup()
    assert item.row["outcome"] == "ABORTED" and (Path(item.row["out_dir"]) / "record.json").is_file()


def test_the_report_of_another_items_failure_is_left_alone():
    report = SimpleNamespace(longrepr="the traceback")
    other = SimpleNamespace()  # a project test beside the suite's items
    with pytest.raises(plugin.RunError) as excinfo:
        raise plugin.RunError("x")
    hook = plugin.pytest_runtest_makereport(other, SimpleNamespace(excinfo=excinfo, when="setup"))
    next(hook)
    with pytest.raises(StopIteration):
        hook.send(report)
    assert report.longrepr == "the traceback"
