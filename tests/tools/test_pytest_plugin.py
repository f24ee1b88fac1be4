"""The pytest plugin (rig/tools/pytest_plugin.py): a suite's runs as test items, in a pytest of their own."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import SHORT_PROFILE, rig_env
from junitparser import Error, Failure, JUnitXml, Properties, Property

PLUGINS = """
from helpers import FaultyController

class Buggy(FaultyController):
    fault = "bug"

class Interrupts(FaultyController):
    fault = "interrupt"
"""


def _suite(tmp_path: Path, controllers: str) -> Path:
    (tmp_path / "ok.yaml").write_text(SHORT_PROFILE)
    strict = SHORT_PROFILE.replace("name: short", "name: strict")
    strict = strict.replace("s1rms_mm: {max: 50}", "s1rms_mm: {max: 1e-6}")
    (tmp_path / "strict.yaml").write_text(strict)
    (tmp_path / "plug.py").write_text(PLUGINS)
    path = tmp_path / "t.yaml"
    path.write_text(f"schema_version: 1\nname: t\ncontrollers: [{controllers}]\nprofiles: [ok.yaml, strict.yaml]\n")
    return path


def _pytest(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = rig_env({"PYTHONPATH": f"{tmp_path}:{rig_env()['PYTHONPATH']}"})
    env.pop("RIG_PYTEST_OUT", None)
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


@pytest.mark.system
def test_a_suite_is_test_items_a_fail_a_failure_an_error_an_error(tmp_path):
    suite = _suite(tmp_path, "baseline, 'plug:Buggy'")
    p = _pytest(tmp_path, "--rig-suite", str(suite), "--rig-seed", "3", "--rig-out", "out", "--junitxml", "j.xml", "-v")
    assert p.returncode == 1, p.stdout + p.stderr
    assert "rig.t::short::baseline PASSED" in p.stdout
    assert "rig.t::strict::baseline FAILED" in p.stdout
    assert "rig.t::short::plug:Buggy ERROR" in p.stdout
    assert "FAIL: s1rms_mm = " in p.stdout  # the verdict in the run's words, with the record's directory
    assert "record: out/t/strict_baseline" in p.stdout
    assert "ERROR: ZeroDivisionError: controller bug\nrecord: out/t/short_plug_Buggy" in p.stdout  # no traceback
    cases = {(c.classname, c.name): c for s in JUnitXml.fromfile(str(tmp_path / "j.xml")) for c in s}
    assert set(cases) == {(f"rig.t.{p}", c) for p in ("short", "strict") for c in ("baseline", "plug:Buggy")}
    assert cases["rig.t.short", "baseline"].is_passed
    assert isinstance(cases["rig.t.strict", "baseline"].result[0], Failure)
    assert isinstance(cases["rig.t.short", "plug:Buggy"].result[0], Error)
    props = {p.name: p.value for p in cases["rig.t.strict", "baseline"].child(Properties).iterchildren(Property)}
    assert props["outcome"] == "FAIL" and props["seed"] == "3" and props["controller"] == "baseline"
    rec = json.loads((tmp_path / props["record"] / "record.json").read_text())
    assert float(props["s1rms_mm"]) == rec["metrics"]["s1rms_mm"] and rec["seed"] == 3


@pytest.mark.system
def test_k_selects_cases_and_only_the_suite_is_collected(tmp_path):
    suite = _suite(tmp_path, "baseline, drc")
    (tmp_path / "test_other.py").write_text("def test_other():\n    pass\n")
    p = _pytest(tmp_path, "--rig-suite", str(suite), "-k", "short and drc", "--collect-only", "-q")
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.splitlines()[0] == "rig.t::short::drc"
    assert "1/4 tests collected (3 deselected)" in p.stdout and "test_other" not in p.stdout
    assert not (tmp_path / "logs").exists()  # collecting runs nothing and writes nothing


@pytest.mark.system
def test_bad_input_is_one_usage_line(tmp_path):
    suite = _suite(tmp_path, "baseline")
    for args, words in [
        (("--rig-suite", "nosuch"), "--rig-suite nosuch: no such file, and no shipped suite of that name"),
        (("--rig-suite", str(suite), "--rig-controllers", "arx"), "--rig-controllers: unknown controller 'arx'"),
        (("--rig-suite", str(suite), "--rig-set", "duration_s=-1"), "duration_s"),
        # the issue: an empty list ran each suite's own; a file for --rig-out errored every item at its setup
        (("--rig-suite", str(suite), "--rig-controllers", ""), "--rig-controllers: expected controller names"),
        (("--rig-suite", str(suite), "--rig-out", str(suite)), f"--rig-out {suite}: not a directory"),
        (("--rig-suite", str(suite), "--rig-out", "/etc/passwd"), "--rig-out /etc/passwd: not a directory"),
        (("--rig-suite", str(suite), "--rig-out", f"{suite}/out"), f"--rig-out {suite}/out: cannot create it"),
    ]:
        p = _pytest(tmp_path, *args)
        assert p.returncode == 4, p.stdout + p.stderr  # pytest's usage error
        assert words in p.stderr and "Traceback" not in p.stderr + p.stdout, p.stdout + p.stderr
        assert p.stderr.strip().count("\n") == 0, p.stderr  # one line
    assert not (tmp_path / "logs").exists()


@pytest.mark.system
def test_an_interrupted_run_stops_the_session_with_its_record(tmp_path):
    suite = _suite(tmp_path, "'plug:Interrupts', baseline")
    p = _pytest(tmp_path, "--rig-suite", str(suite), "--rig-out", "out", "--junitxml", "j.xml")
    assert p.returncode == 2, p.stdout + p.stderr  # pytest's interrupted
    assert "KeyboardInterrupt" in p.stdout
    rec = json.loads((tmp_path / "out/t/short_plug_Interrupts/record.json").read_text())
    assert rec["outcome"] == "ABORTED"
    assert not (tmp_path / "out/t/short_baseline").exists()  # nothing started after it


@pytest.mark.system
def test_xdist_workers_share_one_record_directory(tmp_path):
    suite = _suite(tmp_path, "baseline")
    p = _pytest(tmp_path, "--rig-suite", str(suite), "-n", "2", "--junitxml", "j.xml")
    assert p.returncode == 1, p.stdout + p.stderr  # strict fails
    (root,) = (tmp_path / "logs").iterdir()  # the controlling process chose it, the workers wrote into it
    assert sorted(d.name for d in (root / "t").iterdir()) == ["short_baseline", "strict_baseline"]
    cases = [c for s in JUnitXml.fromfile(str(tmp_path / "j.xml")) for c in s]
    assert len(cases) == 2 and all(c.child(Properties) is not None for c in cases)


@pytest.mark.system
def test_pytest_html_shows_each_runs_plot_report_and_record_as_links(tmp_path):
    suite = _suite(tmp_path, "baseline")
    p = _pytest(tmp_path, "--rig-suite", str(suite), "--rig-out", "out", "--html", "page.html",
                "--rig-set", "duration_s=1", "--rig-set", "metrics.window_s=0.5")  # fmt: skip
    assert p.returncode == 1, p.stdout + p.stderr  # strict FAILs by design
    page = (tmp_path / "page.html").read_text()
    for case in ("short_baseline", "strict_baseline"):
        run = (tmp_path / "out" / "t" / case).resolve()
        for name in ("plot.png", "report.html", "record.json"):
            assert (run / name).is_file() and (run / name).as_uri() in page, (case, name)
    assert page.count('"name": "plot"') >= 2 or page.count("&#34;name&#34;: &#34;plot&#34;") >= 2
