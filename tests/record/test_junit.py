"""JUnit files as CI servers read them (rig/record/junit.py): a suite cut off by an interrupt, rig check and
rig compare; read back with junitparser, the way Jenkins-style tools read them."""

from __future__ import annotations

import json
import re
import sys
import xml.etree.ElementTree as ET

import pytest
from helpers import MAIN_EACH, SHORT_PROFILE, on_readonly_dir, rig
from junitparser import Failure, JUnitXml, Skipped

from rig.batch.suite import write_junit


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
    assert "interrupted" in cases["rig.paper.step", "drc"].result[0].message
    assert "not run" in cases["rig.paper.sine", "arc"].result[0].message
    root = ET.parse(tmp_path / "j.xml").getroot()
    assert root.tag == "testsuites" and root.get("skipped") == "3"
    props = {p.get("name"): p.get("value") for p in root.find("testsuite/properties")}
    assert props["seed"] == "2" and props["interrupted"] == "True" and props["rig.version"]
    case_props = root.find("testsuite/testcase[@name='arc']/properties")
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
    props = {p.get("name"): p.get("value") for p in root.find("testsuite/testcase[@name='baseline']/properties")}
    assert props["outcome"] == "FAIL" and props["record"] == str(tmp_path / "r") and "metric.s1rms_mm" in props
