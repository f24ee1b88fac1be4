"""rig.cli.doctor: rig doctor's options (the probe's length, a station's scheduling) refused before anything is
probed, what it hands the diagnosis, and the report it prints — with no latency probe (--probe-s 0) but once, for a
fifth of a second, with the rig's own."""

from __future__ import annotations

import json
import os

import pytest
from helpers import one_line, rig

from rig.cli import build_parser
from rig.cli import doctor as cli_doctor
from rig.core.host import allowed_cpus
from rig.tools.platform import doctor as platform_doctor


@pytest.fixture
def diagnosed(monkeypatch):
    """The diagnosis replaced by one that records what it was asked for and returns a small report."""
    calls = []

    def diagnose(cpu, priority, probe_s, cyclictest):
        calls.append((cpu, priority, probe_s, cyclictest))
        return {"facts": [], "refusals": [], "warnings": [], "floor": None, "asked": [cpu, priority, probe_s]}

    monkeypatch.setattr(platform_doctor, "diagnose", diagnose)
    monkeypatch.setattr(platform_doctor, "format_report", lambda r: f"report for {r['asked']}")
    return calls


def _station(tmp_path, scheduling: str):
    p = tmp_path / "st.yaml"
    p.write_text(
        f"schema_version: 1\nname: st\nbackend: {{interface: virtual, channel: x}}\nscheduling: {scheduling}\n"
    )
    return p


@pytest.mark.parametrize("probe_s, shown", [("-1", "-1"), ("61", "61"), ("nan", "nan"), ("inf", "inf")])
def test_a_probe_length_out_of_range_is_one_line_exit_2_and_nothing_is_probed(diagnosed, probe_s, shown):
    assert (
        one_line(rig("doctor", "--probe-s", probe_s), 2)
        == f"rig: error: --probe-s: expected seconds in 0..60, got {shown}"
    )
    assert diagnosed == []


def test_a_station_cpu_this_process_may_not_use_is_refused(diagnosed, tmp_path):
    st = _station(tmp_path, "{cpu: 4095}")
    line = one_line(rig("doctor", "--station", st), 2)
    assert f"{st}: scheduling.cpu: expected one of " in line and line.endswith("got 4095")
    assert diagnosed == []


def test_a_station_that_is_not_one_is_refused(diagnosed, tmp_path):
    st = tmp_path / "st.yaml"
    st.write_text("schema_version: 1\nname: st\nscheduling: {priority: 50}\n")
    assert "expected a station file with a backend: mapping" in one_line(rig("doctor", "--station", st), 2)
    assert "scheduling.priority" in one_line(rig("doctor", "--station", _station(tmp_path, "{priority: 99}")), 2)
    assert diagnosed == []


def test_the_diagnosis_gets_the_stations_scheduling_and_the_probe_options(diagnosed, tmp_path):
    cpu = sorted(allowed_cpus())[-1]
    st = _station(tmp_path, f"{{cpu: {cpu}, priority: 70}}")
    r = rig("doctor", "--station", st, "--probe-s", "0.5", "--no-cyclictest")
    assert r.returncode == 0, r.stderr
    assert diagnosed == [(cpu, 70, 0.5, False)] and r.stdout == f"report for [{cpu}, 70, 0.5]\n"
    diagnosed.clear()
    r = rig("doctor", "--json")
    assert diagnosed == [(None, None, 5.0, True)]  # no station: the rig's own choice; the default 5 s probe
    assert json.loads(r.stdout)["asked"] == [None, None, 5.0]


def test_the_defaults():
    a = build_parser(["doctor"]).parse_args(["doctor"])
    assert (a.station, a.probe_s, a.no_cyclictest, a.json) == (None, 5.0, False, False)
    assert a.handler is cli_doctor.cmd_doctor


def test_without_a_probe_the_report_has_every_fact_and_a_verdict():
    r = rig("doctor", "--probe-s", "0")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "rig doctor: this machine for the 1 kHz real-time loop"
    assert lines[-1].startswith("verdict: ")
    topics = [ln[8:24].strip() for ln in lines[1:-1] if ln[:8].strip() in ("ok", "warn", "bad")]
    for topic in ("kernel", "loop CPU", "memlock", "rtprio"):
        assert topic in topics, (topic, r.stdout)
    d = json.loads(rig("doctor", "--probe-s", "0", "--json").stdout)
    assert d["floor"] is None and d["loop_cpu"] in allowed_cpus() and isinstance(d["refusals"], list)


@pytest.mark.system(serial=True)  # the probe runs at the loop's priority on its CPU: never beside a real-time run
@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs sched_setaffinity")
def test_a_short_probe_reports_its_floor():
    r = rig("doctor", "--probe-s", "0.2", "--no-cyclictest", "--json")
    assert r.returncode == 0, r.stderr
    floor = json.loads(r.stdout)["floor"]
    assert floor["tool"].startswith("rig probe") and floor["samples"] > 0  # the figures are the machine's, unjudged
