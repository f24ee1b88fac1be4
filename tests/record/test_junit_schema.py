"""Every JUnit file the rig writes (rig/record/junit.py) is valid against the Jenkins JUnit schema
(tests/data/jenkins-junit.xsd): rig run, rig replay, rig suite (a failure, an error, skipped cases), rig check and
rig compare; a failure and an error carry their type, a run its time and its seed; --junit-properties adds each
case's <properties>, which the schema has no place for."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import pytest
import xmlschema
from helpers import ONE_S_SETS, SHORT_PROFILE, TESTS, rig

from rig.record.junit import JUnitCase, junit_document

SCHEMA = xmlschema.XMLSchema(TESTS / "data" / "jenkins-junit.xsd")


def _valid(path) -> ET.Element:
    SCHEMA.validate(str(path))  # raises XMLSchemaValidationError naming the element and the rule
    return ET.parse(path).getroot()


@pytest.fixture
def strict_file(tmp_path):
    """SHORT_PROFILE with a criterion no controller meets: a FAIL."""
    p = tmp_path / "strict.yaml"
    p.write_text(SHORT_PROFILE.replace("name: short", "name: strict").replace("{max: 50}", "{max: 0.0001}"))
    return p


def test_a_document_of_every_kind_of_case_is_valid_and_says_each_kind():
    cases = [
        JUnitCase("rig.t.p", "ok", time_s=1.5, properties={"seed": 7, "metric.s1rms_mm": 0.5}),
        JUnitCase("rig.t.p", "fails", failure="s1rms_mm = 3, expected <= 2\nmore"),
        JUnitCase("rig.t.p", "errs", error="stale sensor data"),
        JUnitCase("rig.t.p", "skips", skipped="interrupted: SIGINT"),
    ]
    doc = junit_document("rig.t", cases, time_s=2.0)
    SCHEMA.validate(ET.tostring(doc.getroot(), encoding="unicode"))
    root = doc.getroot()
    assert "skipped" not in root.attrib and root.find("testsuite").get("skipped") == "1"
    by = {c.get("name"): c for c in root.iter("testcase")}
    assert by["fails"].find("failure").get("type") == "FAIL" and by["fails"].find("failure").get("message") == (
        "s1rms_mm = 3, expected <= 2"
    )
    assert by["errs"].find("error").get("type") == "ERROR"
    assert by["skips"].find("skipped").text == "interrupted: SIGINT" and not by["skips"].find("skipped").attrib
    assert by["ok"].find("properties") is None  # the schema has none in a case: they are lines of its system-out
    assert by["ok"].find("system-out").text == "seed = 7\nmetric.s1rms_mm = 0.5"
    with_props = junit_document("rig.t", cases, time_s=2.0, case_properties=True).getroot()
    props = {p.get("name"): p.get("value") for p in with_props.find("testsuite/testcase/properties")}
    assert props == {"seed": "7", "metric.s1rms_mm": "0.5"}
    with pytest.raises(xmlschema.XMLSchemaValidationError):  # the price of --junit-properties, as documented
        SCHEMA.validate(ET.tostring(with_props, encoding="unicode"))


def test_rig_run_and_replay_write_valid_junit_with_the_runs_time_and_seed(tmp_path, short_file, strict_file):
    assert rig("run", short_file, *ONE_S_SETS, "--rerun", "off", "--out", tmp_path / "r", "--junit",
               tmp_path / "run.xml").returncode == 0  # fmt: skip
    run_case = next(c for c in _valid(tmp_path / "run.xml").iter("testcase") if c.get("name") == "baseline")
    assert float(run_case.get("time")) > 0  # it was "0.000"
    assert "seed = 7" in run_case.find("system-out").text.splitlines()
    r = rig("run", strict_file, *ONE_S_SETS, "--rerun", "off", "--out", tmp_path / "f", "--junit", tmp_path / "f.xml")
    assert r.returncode == 1
    failures = [c.find("failure") for c in _valid(tmp_path / "f.xml").iter("testcase") if c.find("failure") is not None]
    assert failures and all(f.get("type") == "FAIL" for f in failures)
    can = ["-i", "virtual", "-c", f"junit-{os.getpid()}", "--emulator"]
    assert rig("run", short_file, *ONE_S_SETS, *can, "--rerun", "off", "--out", tmp_path / "c").returncode == 0
    r = rig("replay", tmp_path / "c", "--out", tmp_path / "rep", "--rerun", "off", "--junit", tmp_path / "rep.xml")
    assert r.returncode == 0, r.stderr
    names = [c.get("name") for c in _valid(tmp_path / "rep.xml").iter("testcase")]
    assert "baseline.replay_mismatches" in names


def test_rig_suite_writes_valid_junit_with_each_runs_seed_and_skipped_cases(tmp_path, short_file, strict_file):
    suite = tmp_path / "s.yaml"
    suite.write_text(f"schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [{strict_file}, {short_file}]\n")
    r = rig("suite", suite, *ONE_S_SETS, "--rerun", "off", "--maxfail", "1", "--out", tmp_path / "o", "--junit",
            tmp_path / "s.xml")  # fmt: skip
    assert r.returncode == 1, r.stderr
    root = _valid(tmp_path / "s.xml")
    cases = list(root.iter("testcase"))
    assert [c.find("failure") is not None for c in cases] == [True, False]
    assert cases[1].find("skipped") is not None  # not run: --maxfail stopped the suite first
    # the seed came from the profile (the suite gave none): it was empty
    assert "seed = 7" in cases[0].find("system-out").text.splitlines()


def test_rig_check_and_rig_compare_write_valid_junit(tmp_path, short_file):
    assert rig("check", "controller", "baseline", "--ticks", "200", "--junit", tmp_path / "c.xml").returncode == 0
    _valid(tmp_path / "c.xml")
    for d in ("a", "b"):
        assert rig("run", short_file, *ONE_S_SETS, "--rerun", "off", "--out", tmp_path / d).returncode == 0
    r = rig("compare", tmp_path / "a", tmp_path / "b", "--junit", tmp_path / "cmp.xml")
    assert r.returncode == 0, r.stderr
    _valid(tmp_path / "cmp.xml")
    r = rig("compare", tmp_path / "a", tmp_path / "b", "--junit", tmp_path / "p.xml", "--junit-properties")
    assert (
        r.returncode == 0 and ET.parse(tmp_path / "p.xml").getroot().find("testsuite/testcase/properties") is not None
    )


def test_the_golden_suite_junit_is_valid():
    _valid(TESTS / "golden" / "suite_junit.xml")  # the byte-for-byte reference of tests/batch/test_reports.py


def test_the_unit_under_test_is_a_property_of_the_suite_and_of_each_case_and_the_file_stays_valid(tmp_path, short_file):
    st = tmp_path / "bench.yaml"
    st.write_text("name: bench-7\ndut: CYL-0042\nbackend: {name: sim}\n")
    # a run, its DUT from the station file; a suite, its DUT from --dut over the station's
    assert rig("run", short_file, *ONE_S_SETS, "--rerun", "off", "--out", tmp_path / "r", "--station", st,
               "--operator", "Zoë Müller", "--junit", tmp_path / "run.xml").returncode == 0  # fmt: skip
    suite = tmp_path / "s.yaml"
    suite.write_text(f"schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [{short_file}]\n")
    r = rig("suite", suite, *ONE_S_SETS, "--rerun", "off", "--out", tmp_path / "o", "--station", st, "--dut", "SN-1",
            "--junit", tmp_path / "s.xml", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    for xml, want in (
        ("run.xml", {"dut": "CYL-0042", "operator": "Zoë Müller", "station": "bench-7"}),
        ("s.xml", {"dut": "SN-1", "operator": "", "station": "bench-7"}),  # no --operator: none (an empty value)
    ):
        root = _valid(tmp_path / xml)
        props = {p.get("name"): p.get("value") for p in root.find("testsuite/properties")}
        assert {k: props.get(k) for k in want} == want, xml
        for case in root.iter("testcase"):
            lines = case.find("system-out").text.splitlines()
            assert all(f"{k} = {v}" in lines for k, v in want.items()), (xml, lines)
    r = rig("suite", suite, *ONE_S_SETS, "--rerun", "off", "--out", tmp_path / "p", "--dut", "SN-2",
            "--junit", tmp_path / "p.xml", "--junit-properties", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    case = ET.parse(tmp_path / "p.xml").getroot().find("testsuite/testcase")
    props = {p.get("name"): p.get("value") for p in case.find("properties")}
    assert (props["dut"], props["operator"], props["station"]) == ("SN-2", "", "")
