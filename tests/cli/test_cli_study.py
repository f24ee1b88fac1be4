"""rig.cli.study: rig study's options refused before anything runs, the plan a dry run prints, and what a toy study
(one reading over two 1 s cases × DRC, ARC, ARNNC, one seed) prints and writes, and --report of it again."""

from __future__ import annotations

import json

import pytest
from helpers import one_line, rig

from rig.batch.study.runner import ALL_SECTIONS
from rig.cli import build_parser
from rig.cli import study as cli_study
from rig.record.schema import SIGNAL_EXIT_STATUS

CASE = """
schema_version: 1
name: {name}
duration_s: 1
seed: 1
reference: {{kind: sinusoid, amplitude_m: 0.05, frequency_hz: 0.5}}
plant: {{payload_kg: {payload}}}
metrics: {{window_s: 0.5}}
"""


@pytest.fixture
def toy(tmp_path):
    """A study of one reading over two cases named like the paper's (so the paper's Table 3 applies)."""
    (tmp_path / "sine_025hz.yaml").write_text(CASE.format(name="sine_025hz", payload=0))
    (tmp_path / "load_5kg.yaml").write_text(CASE.format(name="load_5kg", payload=5))
    (tmp_path / "suite.yaml").write_text(
        "schema_version: 1\nname: toy\ncontrollers: [drc]\nprofiles: [sine_025hz.yaml, load_5kg.yaml]\n"
    )
    p = tmp_path / "study.yaml"
    p.write_text("schema_version: 1\nname: toy_study\nsuite: suite.yaml\ncontrollers: [drc, arc, arnnc]\nseeds: [1]\n"
                 "readings:\n  - {name: defaults}\n")  # fmt: skip
    return p


@pytest.mark.parametrize(
    "args, words",
    [
        (["--jobs", "0"], "--jobs: must be >= 1, got 0"),
        (["--workers", "-2"], "--jobs: must be >= 1, got -2"),  # the same option under rig campaign's name
        (["--sections", "tables"], f"--sections: expected some of {', '.join(ALL_SECTIONS)}, got 'tables'"),
        (["--sections", "readings,tables"], "--sections: expected some of readings, "),
        (["--sections", " , "], "--sections: expected some of readings, "),
        (["--report", "{tmp}/none"], "--report {tmp}/none: no study.json there"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_is_written(toy, tmp_path, args, words):
    fill = lambda s: s.replace("{tmp}", str(tmp_path))  # noqa: E731
    before = sorted(tmp_path.iterdir())
    assert fill(words) in one_line(rig("study", toy, *map(fill, args), "--quiet", cwd=tmp_path), 2)
    assert sorted(tmp_path.iterdir()) == before


def test_a_report_of_a_damaged_study_json_is_refused(toy, tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "study.json").write_text("{not json")
    assert "not a readable JSON file" in one_line(rig("study", toy, "--report", tmp_path / "old"), 2)


def test_a_dry_run_counts_the_runs_of_the_sections_asked_for(toy, tmp_path):
    r = rig("study", toy, "--dry-run", "--sections", "readings", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "study toy_study: 6 runs planned (readings 6)\n"  # 2 cases × 3 controllers × 1 seed
    r = rig("study", toy, "--dry-run", "--sections", " readings , warm_start", cwd=tmp_path)
    # the toy defines no warm-start cases: that section plans nothing and is not named
    assert r.returncode == 0 and r.stdout == "study toy_study: 6 runs planned (readings 6)\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["study.yaml", "suite.yaml", "sine_025hz.yaml", "load_5kg.yaml"])  # fmt: skip


def test_a_toy_study_prints_its_winner_and_writes_readings_md_and_report_rewrites_it(toy, tmp_path):
    out = tmp_path / "out"
    r = rig("study", toy, "--jobs", "1", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    first, winner, readings = r.stdout.splitlines()
    assert first.startswith("study toy_study: 6/6 runs in ") and " wall with 1 jobs (" in first
    assert first.endswith("0 stopped early (ERROR or an interlock)")
    assert winner.startswith("winner under the rule: defaults (ordering ")
    assert readings == f"readings: {out / 'readings.md'}  (all runs: {out / 'study.json'})"
    runs = json.loads((out / "study.json").read_text())["runs"]
    assert len(runs) == 6 and {r_["controller"] for r_ in runs} == {"drc", "arc", "arnnc"}
    (out / "readings.md").unlink()
    r = rig("study", toy, "--report", out)  # its --jobs default is 2: the line is the earlier run's, with 1
    assert r.returncode == 0, r.stderr
    assert " wall with 1 jobs (" in r.stdout.splitlines()[0]
    assert r.stdout.splitlines()[1] == winner and (out / "readings.md").is_file()


def _result(**kw):
    res = {"runs": [{"outcome": "PASS"}, {"outcome": "ERROR", "ended_by": "bench"}], "runs_planned": 4,
           "wall_s": 2.0, "interrupted": False, "analysis": {"winner": None}}  # fmt: skip
    res.update(kw)
    return res


def test_an_interrupted_study_says_so_and_exits_with_its_signal(toy, tmp_path, monkeypatch):
    monkeypatch.setattr(cli_study, "run_study", lambda *a, **kw: _result(interrupted=True, interrupted_by="SIGTERM"))
    r = rig("study", toy, "--out", tmp_path / "out", "--quiet")
    assert r.returncode == SIGNAL_EXIT_STATUS["SIGTERM"]
    first = r.stdout.splitlines()[0]
    assert first.startswith("study toy_study: 2/4 runs in 2.0 s wall with 2 jobs (1.00 runs/s;")
    assert first.endswith("1 stopped early (ERROR or an interlock) (interrupted)")
    assert "winner" not in r.stdout


def test_failing_runs_are_the_studys_data_not_its_failure(toy, tmp_path, monkeypatch):
    failed = [{"outcome": "FAIL"}] * 3
    monkeypatch.setattr(cli_study, "run_study", lambda *a, **kw: _result(runs=failed, runs_planned=3))
    assert rig("study", toy, "--out", tmp_path / "out", "--quiet").returncode == 0


def test_the_options_and_their_defaults():
    a = build_parser(["study"]).parse_args(["study", "paper/study"])
    assert (a.jobs, a.sections, a.keep_signals, a.dry_run, a.report, a.quiet) == (
        2, ",".join(ALL_SECTIONS), False, False, None, False)  # fmt: skip
    assert a.handler is cli_study.cmd_study


def test_set_applies_to_every_run_beneath_the_studys_own_settings(toy, tmp_path):
    out = tmp_path / "out"
    r = rig("study", toy, "--jobs", "1", "--out", out, "--quiet", "--sections", "readings",
            "--set", "duration_s=0.5", "--set", "metrics.window_s=0.25")  # fmt: skip
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "study.json").read_text())
    assert res["overrides"] == ["duration_s=0.5", "metrics.window_s=0.25"]
    assert len(res["runs"]) == 6
    for run in res["runs"]:
        assert run["loop"]["ticks"] == 501, run["out_dir"]  # 0.5 s, not the cases' 1 s
    assert "`rig study " in (out / "readings.md").read_text()
    assert " --set duration_s=0.5 --set metrics.window_s=0.25`" in (out / "readings.md").read_text()
    # a bad --set is one line naming it, before anything is written
    line = one_line(rig("study", toy, "--set", "duraton_s=3", "--out", tmp_path / "bad", cwd=tmp_path), 2)
    assert "duraton_s" in line and "duration_s" in line and not (tmp_path / "bad").exists()


def test_a_set_that_does_not_fit_a_case_beyond_the_suites_is_refused_before_any_run(toy, tmp_path):
    step = CASE.format(name="extra", payload=0).replace(
        "{kind: sinusoid, amplitude_m: 0.05, frequency_hz: 0.5}", "{kind: smoothed_step, amplitude_m: 0.05}"
    )
    (tmp_path / "extra.yaml").write_text(step)
    toy.write_text(toy.read_text() + "generalisation:\n  controllers: [drc]\n  seeds: [1]\n  cases:\n"
                   "    - {name: extra, profile: extra.yaml}\n")  # fmt: skip
    assert rig("study", toy, "--dry-run", "--set", "reference.amplitude_m=0.04", cwd=tmp_path).returncode == 0
    # fits the suite's sinusoids, not the extra case's step: refused by name, before any run
    line = one_line(rig("study", toy, "--set", "reference.frequency_hz=1", "--out", tmp_path / "o", cwd=tmp_path), 2)
    assert "generalisation.extra" in line and "frequency_hz" in line, line
    assert not (tmp_path / "o").exists()
