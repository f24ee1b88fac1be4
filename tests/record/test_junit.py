"""JUnit files as CI servers read them (rig/record/junit.py): a suite cut off by an interrupt, rig check and
rig compare; read back with junitparser, the way Jenkins-style tools read them. The module's own functions too: the
document's counts and messages, its timestamp, and the cases of one run's record."""

from __future__ import annotations

import json
import platform
import re
import sys
import xml.etree.ElementTree as ET
from importlib import metadata

import pytest
from helpers import MAIN_EACH, SHORT_PROFILE, on_readonly_dir, rig
from junitparser import Failure, JUnitXml, Skipped

from rig.batch.suite import write_junit
from rig.record import junit


def _summary(tmp_path):
    runs = [
        {"profile": "step", "controller": "arc", "outcome": "PASS", "reason": "ok", "metrics": {"s1rms_mm": 0.5},
         "out_dir": str(tmp_path / "step_arc"), "wall_s": 1.5},
        {"profile": "step", "controller": "drc", "outcome": "ABORTED", "reason": "interrupted (Ctrl-C)",
         "metrics": {}, "out_dir": str(tmp_path / "step_drc"), "wall_s": 0.7},
    ]  # fmt: skip
    return {
        "suite": "paper", "source": "s.yaml", "controllers": ["arc", "drc"], "seed": 2, "overrides": [],
        "started_utc": "2026-12-16T10:00:00.123456Z", "wall_s": 3.0, "interrupted": True, "cases_planned": 4,
        "planned": [["step", "arc"], ["step", "drc"], ["sine", "arc"], ["sine", "drc"]], "runs": runs,
        "counts": {"PASS": 1, "FAIL": 0, "ERROR": 0, "ABORTED": 1},
    }  # fmt: skip


def test_an_interrupted_suite_lists_what_it_did_not_judge_as_skipped(tmp_path):
    write_junit(_summary(tmp_path), tmp_path / "j.xml")
    xml = JUnitXml.fromfile(str(tmp_path / "j.xml"))
    (suite,) = list(xml)
    assert (suite.tests, suite.failures, suite.errors, suite.skipped) == (4, 0, 0, 3)
    assert suite.timestamp == "2026-12-16T10:00:00" and suite.hostname
    cases = {(c.classname, c.name): c for c in suite}
    assert list(cases) == [("rig.paper.step", "arc"), ("rig.paper.step", "drc"), ("rig.paper.sine", "arc"),
                           ("rig.paper.sine", "drc")]  # fmt: skip
    assert cases["rig.paper.step", "arc"].is_passed
    assert isinstance(cases["rig.paper.step", "drc"].result[0], Skipped)
    # the reason is the text of <skipped>: the Jenkins schema gives it no message attribute
    assert "interrupted" in cases["rig.paper.step", "drc"].result[0].text
    assert "not run" in cases["rig.paper.sine", "arc"].result[0].text
    root = ET.parse(tmp_path / "j.xml").getroot()
    # skipped counted on <testsuite>, where the schema has it (not on <testsuites>)
    assert root.tag == "testsuites" and root.get("skipped") is None and root[0].get("skipped") == "3"
    props = {p.get("name"): p.get("value") for p in root.find("testsuite/properties")}
    assert props["seed"] == "2" and props["interrupted"] == "True" and props["rig.version"]
    case_out = root.find("testsuite/testcase[@name='arc']/system-out").text.splitlines()
    assert "metric.s1rms_mm = 0.5" in case_out
    write_junit(_summary(tmp_path), tmp_path / "p.xml", case_properties=True)  # --junit-properties
    case_props = ET.parse(tmp_path / "p.xml").getroot().find("testsuite/testcase[@name='arc']/properties")
    assert {p.get("name"): p.get("value") for p in case_props}["metric.s1rms_mm"] == "0.5"


def test_rig_check_writes_junit_one_case_per_check(tmp_path):
    r = rig(
        "check", "controller", "baseline", "broken_plugins:OutOfRange", "--ticks", "200", "--junit", tmp_path / "c.xml"
    )
    assert r.returncode == 1, r.stderr  # OutOfRange does not conform
    (suite,) = list(JUnitXml.fromfile(str(tmp_path / "c.xml")))
    cases = list(suite)
    assert {c.classname for c in cases} == {
        "rig.check.controller.baseline",
        "rig.check.controller.broken_plugins:OutOfRange",
    }
    failed = [c for c in cases if c.result and isinstance(c.result[0], Failure)]
    assert failed and all(c.classname.endswith("OutOfRange") for c in failed)
    assert suite.failures == len(failed) and suite.tests == len(cases)


def test_rig_compare_writes_junit_a_regression_a_failure(tmp_path):
    (tmp_path / "p.yaml").write_text(SHORT_PROFILE)
    for ctl, d in (("baseline", "a"), ("drc", "b")):
        assert (
            rig("run", tmp_path / "p.yaml", "--controller", ctl, "--seed", "1", "--out", tmp_path / d).returncode == 0
        )
    r = rig("compare", tmp_path / "a", tmp_path / "a", "--junit", tmp_path / "same.xml", "--no-plot")
    assert r.returncode == 0, r.stderr
    (suite,) = list(JUnitXml.fromfile(str(tmp_path / "same.xml")))
    assert suite.tests >= 1 and suite.failures == 0
    a = json.loads((tmp_path / "a/record.json").read_text())["metrics"]["s1rms_mm"]
    b = json.loads((tmp_path / "b/record.json").read_text())["metrics"]["s1rms_mm"]
    worse, better = ("a", "b") if a > b else ("b", "a")
    r = rig("compare", tmp_path / better, tmp_path / worse, "--junit", tmp_path / "worse.xml", "--no-plot")
    assert r.returncode == 1, r.stdout + r.stderr
    (suite,) = list(JUnitXml.fromfile(str(tmp_path / "worse.xml")))
    (case,) = [c for c in suite if c.name == "s1rms_mm"]
    assert re.fullmatch(r"rig\.compare\.short_\w+_seed_1", case.classname)
    assert isinstance(case.result[0], Failure) and "s1rms_mm regressed" in case.result[0].message


def test_a_junit_path_that_cannot_be_written_is_refused_before_anything_runs(tmp_path):
    (tmp_path / "f").write_text("x")
    for cmd in (("check", "controller", "baseline"), ("compare", tmp_path, tmp_path)):
        r = rig(*cmd, "--junit", tmp_path / "f" / "j.xml")
        assert r.returncode == 2 and "--junit" in r.stderr and "cannot be created" in r.stderr, r.stderr
        r = rig(*cmd, "--junit", tmp_path)
        assert r.returncode == 2 and "is a directory" in r.stderr, r.stderr


@pytest.mark.system
def test_a_junit_path_on_a_read_only_file_system_is_refused_before_anything_runs(tmp_path):
    # the read-only directory: found only when the JUnit file was written, after the run (exit 3)
    (tmp_path / "short.yaml").write_text(SHORT_PROFILE)
    (tmp_path / "s.yaml").write_text("schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [short.yaml]\n")
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "old.xml").write_text("<testsuites/>")  # an existing file there cannot be written over either
    commands = [
        ["run", tmp_path / "short.yaml", "--rerun", "off", "--out", tmp_path / "out_run", "--junit", ro / "j.xml"],
        ["run", tmp_path / "short.yaml", "--rerun", "off", "--out", tmp_path / "out_old", "--junit", ro / "old.xml"],
        ["run", tmp_path / "short.yaml", "--rerun", "off", "--out", tmp_path / "out_sub", "--junit", ro / "d/j.xml"],
        ["replay", tmp_path / "short.yaml", "--out", tmp_path / "out_replay", "--junit", ro / "j.xml"],
        ["suite", tmp_path / "s.yaml", "--rerun", "off", "--out", tmp_path / "out_suite", "--junit", ro / "j.xml"],
        ["compare", tmp_path, tmp_path, "--no-plot", "--junit", ro / "j.xml"],
        ["check", "controller", "baseline", "--ticks", "200", "--junit", ro / "j.xml"],
    ]
    r = on_readonly_dir(ro, [sys.executable, "-c", MAIN_EACH, json.dumps([list(map(str, c)) for c in commands])])
    assert r.returncode == 0, r.stderr
    for cmd, (status, err) in zip(commands, json.loads(r.stdout), strict=True):
        assert status == 2 and err.count("\n") == 1, (cmd, err)
        assert "--junit" in err and "Read-only file system" in err and "Traceback" not in err, (cmd, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ro", "s.yaml", "short.yaml"]  # no run was written
    assert [p.name for p in ro.iterdir()] == ["old.xml"] and (ro / "old.xml").read_text() == "<testsuites/>"


def test_rig_run_writes_junit_a_case_per_criterion_and_one_for_how_it_ended(tmp_path):
    prof = tmp_path / "short.yaml"
    prof.write_text(SHORT_PROFILE.replace("s1rms_mm: {max: 50}", "s1rms_mm: {max: 50}\n  s1m_mm: {max: 1.0e-6}"))
    r = rig("run", prof, "--rerun", "off", "--out", tmp_path / "r", "--junit", tmp_path / "run.xml")
    assert r.returncode == 1, r.stdout + r.stderr  # the s1m criterion cannot pass
    (suite,) = list(JUnitXml.fromfile(str(tmp_path / "run.xml")))
    cases = {c.name: c for c in suite}
    assert set(cases) == {"baseline", "baseline.s1rms_mm", "baseline.s1m_mm"}
    assert {c.classname for c in suite} == {"rig.run.short"} and suite.name == "rig.run"
    assert not cases["baseline"].result and not cases["baseline.s1rms_mm"].result  # the criteria carry the verdict
    assert isinstance(cases["baseline.s1m_mm"].result[0], Failure) and suite.failures == 1
    root = ET.parse(tmp_path / "run.xml").getroot()
    # the case's properties are lines of its system-out (the Jenkins schema has no <properties> in a case)
    out = root.find("testsuite/testcase[@name='baseline']/system-out").text.splitlines()
    assert "outcome = FAIL" in out and f"record = {tmp_path / 'r'}" in out and any(ln.startswith("metric.s1rms_mm = ")
                                                                                  for ln in out)  # fmt: skip
    assert root.find("testsuite/testcase[@name='baseline']/properties") is None


# -- the module itself: the document, its times and its cases, without a command ------------------------------------


@pytest.mark.parametrize(
    "utc_iso, expected",
    [
        ("2026-12-16T10:00:00.123456Z", "2026-12-16T10:00:00"),
        ("2026-12-16T12:30:05+02:00", "2026-12-16T10:30:05"),  # in UTC, then without a zone (the Ant schema)
        ("2026-12-16T10:00:00", "2026-12-16T10:00:00"),
    ],
)
def test_a_timestamp_is_utc_without_a_zone(utc_iso, expected):
    assert junit.junit_timestamp(utc_iso) == expected


def test_a_timestamp_of_now_has_the_ant_form():
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d", junit.junit_timestamp())


def test_the_versions_name_the_commit_and_a_dirty_checkout(monkeypatch):
    monkeypatch.setattr(junit, "git_state", lambda: {"commit": "1a2b3c", "dirty": True})
    v = junit.versions()
    assert v["rig.version"] == junit.rig_version() and v["python.version"] == platform.python_version()
    assert v["rig.commit"] == "1a2b3c-dirty" and v["numpy.version"] == metadata.version("numpy")
    monkeypatch.setattr(junit, "git_state", lambda: None)  # an installed copy: no commit to name
    assert "rig.commit" not in junit.versions()


def test_the_document_counts_each_kind_of_result_and_keeps_each_message(tmp_path):
    cases = [
        junit.JUnitCase("rig.t.a", "passed", time_s=1.25, properties={"value": 3, "none": None}),
        junit.JUnitCase("rig.t.a", "failed", failure="s1m_mm = 2\nsecond line"),
        junit.JUnitCase("rig.t.b", "errored", error="bus gone", system_out="record: r"),
        junit.JUnitCase("rig.t.b", "skipped", skipped="interrupted: Ctrl-C"),
    ]
    doc = junit.junit_document("rig.t", cases, time_s=2.5, started_utc="2026-01-02T03:04:05Z", properties={"k": 1})
    path = junit.write_junit_file(tmp_path / "new" / "dir" / "j.xml", doc)
    assert path == tmp_path / "new" / "dir" / "j.xml" and path.read_bytes().startswith(b"<?xml version='1.0'")
    root = ET.parse(path).getroot()
    want = {"tests": "4", "failures": "1", "errors": "1", "skipped": "1", "time": "2.500"}
    root_want = {k: v for k, v in want.items() if k != "skipped"}  # the schema has no skipped on <testsuites>
    assert root.tag == "testsuites" and {k: root.get(k) for k in [*want]} == {**root_want, "skipped": None}
    (suite,) = root
    assert {k: suite.get(k) for k in want} == want and suite.get("timestamp") == "2026-01-02T03:04:05"
    props = [p.get("name") for p in suite.find("properties")]
    assert props[0] == "rig.version" and props[-1] == "k"  # the command's own after the versions
    assert [c.tag for c in suite][-2:] == ["system-out", "system-err"]  # empty, as the strict schema requires
    by_name = {c.get("name"): c for c in suite.iter("testcase")}
    assert by_name["passed"].get("time") == "1.250" and len(by_name["passed"]) == 1  # its system-out, no result
    assert by_name["passed"].find("system-out").text == "value = 3\nnone = "
    failure = by_name["failed"].find("failure")
    assert failure.get("message") == "s1m_mm = 2" and failure.text == "s1m_mm = 2\nsecond line"
    assert failure.get("type") == "FAIL" and by_name["errored"].find("error").get("type") == "ERROR"
    assert by_name["errored"].find("error").text == "bus gone"
    assert by_name["errored"].find("system-out").text == "record: r"
    skipped = by_name["skipped"].find("skipped")
    assert skipped.text == "interrupted: Ctrl-C" and not skipped.attrib


def _record(outcome, ended_by=None, **more):
    return {
        "outcome": outcome, "outcome_reason": f"why {outcome}", "ended_by": ended_by, "seed": 4,
        "profile": {"name": "short"}, "controller": {"name": "arc"}, "metrics": {"s1rms_mm": 0.5},
        "loop": {"ticks": 2001, "late_max_us": 12.0, "late_p99_us": 1.0, "missed": 0, "timing": {"nested": 1}},
        **more,
    }  # fmt: skip


@pytest.mark.parametrize(
    "outcome, ended_by, result",
    [
        ("PASS", "criteria", None),
        ("FAIL", "criteria", None),  # the criteria's own cases carry the verdict
        ("FAIL", "interlock", ("failure", "why FAIL")),
        ("ERROR", "error", ("error", "why ERROR")),
        ("ABORTED", "signal", ("skipped", "interrupted: why ABORTED")),
    ],
)
def test_a_runs_case_says_how_it_ended(outcome, ended_by, result, tmp_path):
    (run,) = junit.run_cases(_record(outcome, ended_by), tmp_path, "run")
    assert (run.classname, run.name) == ("rig.run.short", "arc")
    got = [(k, getattr(run, k)) for k in ("failure", "error", "skipped") if getattr(run, k) is not None]
    assert got == ([result] if result else [])
    assert run.properties["metric.s1rms_mm"] == 0.5 and run.properties["loop.ticks"] == 2001
    assert "loop.timing" not in run.properties and run.properties["record"] == str(tmp_path)
    assert run.system_out == f"record: {tmp_path}"


def test_each_measurement_is_a_case_and_a_fail_a_failure_naming_its_limits(tmp_path):
    rec = _record("FAIL", "criteria", measurements=[
        {"name": "s1rms_mm", "value": 0.5, "min": None, "max": 50, "outcome": "PASS"},
        {"name": "s1m_mm", "value": 2.5, "min": 0.1, "max": 1.0, "outcome": "FAIL"},
        "not a measurement",
    ])  # fmt: skip
    _, ok, bad = junit.run_cases(rec, tmp_path, "replay")
    assert (ok.classname, ok.name, ok.failure) == ("rig.replay.short", "arc.s1rms_mm", None)
    assert ok.system_out == "s1rms_mm = 0.5 (max 50)" and ok.properties["value"] == 0.5
    assert bad.failure == "s1m_mm = 2.5, expected min 0.1, max 1"


def test_a_realtime_runs_timing_budget_is_a_case_an_error_when_it_was_not_held(tmp_path):
    held = {"budget": {"late_max_us": 1000.0, "missed_ticks": 0}, "within_budget": True, "over_budget": []}
    _, case = junit.run_cases(_record("PASS", "criteria", timing=held), tmp_path, "run")
    assert case.name == "arc.timing" and case.error is None
    assert case.system_out == (
        "timing: within budget (no tick later than 1000 µs, at most 0 missed); worst tick 12 µs late, late p99 1.0 µs"
    )
    assert case.properties["budget.late_max_us"] == 1000.0 and case.properties["missed_ticks"] == 0
    over = {**held, "within_budget": False, "over_budget": ["3 missed ticks (budget 0)"]}
    _, case = junit.run_cases(_record("ERROR", "error", timing=over), tmp_path, "run")
    assert case.error == "timing over budget: 3 missed ticks (budget 0)"
