"""rig suite (rig/batch/suite.py): its summaries, JUnit file and figures, whatever a run or a figure does."""

from __future__ import annotations

import json
import os
import signal

import pytest
from helpers import REPO, case_file, one_line, rig

# ---------------------------------------------------------------------------------------------------------------
# 2. a run that ends at tick 0 costs no report


def test_a_suite_whose_run_ends_at_tick_0_still_writes_its_summaries_junit_and_the_other_figures(tmp_path):
    step = case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})  # -90 mm at t = 0: trips before a command
    sine = case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(
        f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{step.name}, {sine.name}]\n"
    )
    out = tmp_path / "out"
    r = rig("suite", tmp_path / "s.yaml", "--out", out, "--junit", tmp_path / "j.xml", "--quiet")
    assert r.returncode == 3, r.stdout + r.stderr  # the tick-0 trip is the bench's (see the exit-status tests)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [x["outcome"] for x in summary["runs"]] == ["ERROR", "PASS"]
    assert (out / "summary.md").is_file() and (tmp_path / "j.xml").is_file()
    assert {"table3.md", "fig_sine_025hz_error.png", "fig_sine_025hz_command.png"} <= set(summary["report"])
    assert "fig_step_error.png" not in summary["report"] and not summary.get("report_errors")
    # each case's figures attached as CI servers read them (GitLab, Jenkins' attachments plugin): a line each
    junit = (tmp_path / "j.xml").read_text()
    attached = [ln.split("|", 1)[1].rstrip("]<").split("]]")[0] for ln in junit.splitlines() if "[[ATTACHMENT|" in ln]
    assert sorted(os.path.basename(a) for a in attached) == ["fig_sine_025hz_command.png", "fig_sine_025hz_error.png"]
    assert all(os.path.isfile(a) for a in attached)


@pytest.mark.system(serial=True)
def test_a_signal_while_the_suites_report_is_drawn_finishes_the_report_and_the_summary_says_so(tmp_path, monkeypatch):
    """A SIGINT while the paper report's figures were drawn (after every run) raised half-way through a figure: the
    suite exited 130 with a summary that said it was not interrupted and no table3.md (signal_harness.py, suite
    SIGINT at 4.85 s under load). The report is finished, and the summary names the signal that stopped the suite
    after its runs."""
    from rig.analysis import plots
    from rig.batch import suite as suites

    real = plots.case_error_figure

    def sigint_then_draw(*a, **kw):
        os.kill(os.getpid(), signal.SIGINT)  # the Ctrl-C, while a figure is drawn
        return real(*a, **kw)

    monkeypatch.setattr(plots, "case_error_figure", sigint_then_draw)
    sine = case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{sine.name}]\n")
    summary = suites.run_suite(
        suites.load_suite(tmp_path / "s.yaml"), ["arc"], tmp_path / "out", progress=False, rerun="off",
    )  # fmt: skip
    assert summary["interrupted_by"] == "SIGINT" and not summary["interrupted"]  # every run had ended
    assert "table3.md" in summary["report"] and "fig_sine_025hz_error.png" in summary["report"]
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["interrupted_by"] == "SIGINT"
    assert suites.suite_exit_status(summary) == 130


def test_a_figure_that_fails_is_a_stage_error_and_the_summaries_are_written_first(tmp_path, monkeypatch):
    from rig.analysis import plots
    from rig.batch import suite as suites

    def broken(*a, **kw):
        assert (tmp_path / "out" / "summary.json").is_file() and (tmp_path / "j.xml").is_file()
        raise RuntimeError("a figure that cannot be drawn")

    monkeypatch.setattr(plots, "case_error_figure", broken)
    sine = case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{sine.name}]\n")
    summary = suites.run_suite(
        suites.load_suite(tmp_path / "s.yaml"), ["arc"], tmp_path / "out", progress=False, rerun="off",
        junit=tmp_path / "j.xml",
    )  # fmt: skip
    assert summary["report_errors"] == [
        {"stage": "fig_sine_025hz_error.png", "error": "RuntimeError: a figure that cannot be drawn"}
    ]
    assert "table3.md" in summary["report"] and "fig_sine_025hz_command.png" in summary["report"]
    on_disk = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert on_disk["report_errors"] == summary["report_errors"]
    assert "fig_sine_025hz_error.png: RuntimeError" in (tmp_path / "out" / "summary.md").read_text()
    assert suites.suite_exit_status(summary) == 3  # the runs passed; the tool did not finish its report


def test_plot_of_a_run_without_ticks_is_one_line(tmp_path):
    p = case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})
    assert rig("run", p, "--rerun", "off", "--out", tmp_path / "r").returncode == 3
    line = one_line(rig("plot", tmp_path / "r"), 2)
    assert line.startswith(f"rig: error: {tmp_path / 'r'}: the run has no ticks to plot (it ended ERROR at tick 0")


def test_suite_refuses_a_junit_directory_before_running_anything(tmp_path):
    (tmp_path / "j").mkdir()
    r = rig(
        "suite",
        str(REPO / "profiles" / "paper" / "suite.yaml"),
        "--junit",
        str(tmp_path / "j"),
        "--out",
        str(tmp_path / "s"),
    )
    assert "is a directory" in one_line(r, 2)
    assert not (tmp_path / "s").exists()
