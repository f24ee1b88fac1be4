"""rig.cli.suite: rig suite's options refused before anything is written, the dry run's list, and what a suite of
two 1 s lockstep profiles prints and writes (the table, the counts, -k, --maxfail, --json, --junit, --out)."""

from __future__ import annotations

import json

import pytest
from helpers import SHORT_PROFILE, one_line, rig

from rig.cli import build_parser
from rig.cli import suite as cli_suite
from rig.core.errors import InputError

ONE_S = ["--set", "duration_s=1", "--set", "metrics.window_s=0.5"]


@pytest.fixture
def suite(tmp_path):
    """Profiles ok (passes) and bad (its criterion cannot be met), baseline only."""
    (tmp_path / "ok.yaml").write_text(SHORT_PROFILE.replace("name: short", "name: ok"))
    (tmp_path / "bad.yaml").write_text(
        SHORT_PROFILE.replace("name: short", "name: bad").replace("{max: 50}", "{max: 0.0001}")
    )
    p = tmp_path / "s.yaml"
    p.write_text("schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [ok.yaml, bad.yaml]\n")
    return p


@pytest.mark.parametrize(
    "args, words",
    [
        (["--jobs", "0"], "--jobs: must be >= 1, got 0"),
        (["--seed", "-1"], "--seed: must be >= 0, got -1"),
        (["--controllers", "baseline,lqr"], "--controllers: unknown controller 'lqr'"),
        (["--controllers", " , "], "--controllers: expected controller names, comma-separated"),
        (["--set", "controller.params.arc.k2=5"], "--set controller.params.arc.k2: this suite runs baseline, so"),
        (["--rerun", "spawn"], "argument --rerun: invalid choice: 'spawn' (choose from 'off', 'save')"),
        (["-k", "nothing_like_it"], "-k"),
        (["--maxfail", "0"], "--maxfail: must be >= 1, got 0"),
        (["--out", "{tmp}/ok.yaml"], "--out {tmp}/ok.yaml: exists and is not a directory"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_is_written(suite, tmp_path, args, words):
    fill = lambda s: s.replace("{tmp}", str(tmp_path))  # noqa: E731
    before = sorted(tmp_path.iterdir())
    assert fill(words) in one_line(rig("suite", suite, *ONE_S, *map(fill, args), cwd=tmp_path), 2)
    assert sorted(tmp_path.iterdir()) == before


def test_a_dry_run_lists_the_runs_and_writes_nothing(suite, tmp_path):
    r = rig("suite", suite, *ONE_S, "-k", "ok", "--dry-run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [f"ok[baseline]  {tmp_path / 'ok.yaml'}  1 s",
                                     "1 run of suite s; nothing run (--dry-run)"]  # fmt: skip
    assert not (tmp_path / "logs").exists()


def test_a_suite_prints_its_table_the_counts_and_what_did_not_pass(suite, tmp_path):
    out, junit = tmp_path / "out", tmp_path / "j.xml"
    r = rig("suite", suite, *ONE_S, "--out", out, "--junit", junit, "--quiet")
    assert r.returncode == 1, r.stderr  # bad fails its criterion
    lines = r.stdout.splitlines()
    assert any(ln.split()[:3] == ["ok", "baseline", "PASS"] for ln in lines)
    assert "2/2 runs: 1 PASS, 1 FAIL, 0 ERROR, 0 ABORTED in " in r.stdout
    assert any(ln.startswith("  FAIL bad × baseline: ") for ln in lines)
    assert f"junit: {junit}" in lines and junit.is_file()
    assert lines[-1].startswith(f"records: {out}/  (summary.json, summary.md; ") and lines[-1].endswith(" MB written)")
    assert (out / "summary.json").is_file() and (out / "ok_baseline" / "record.json").is_file()
    # the same --out again: refused, unless --overwrite
    assert "holds an earlier suite; choose a new directory, or --overwrite" in one_line(
        rig("suite", suite, *ONE_S, "--out", out, "--quiet"), 2)  # fmt: skip
    r = rig("suite", suite, *ONE_S, "--out", out, "--quiet", "--overwrite", "-k", "ok")
    assert r.returncode == 0, r.stderr
    assert "1/1 runs: 1 PASS" in r.stdout and "  -k ok: 1 run deselected" in r.stdout


def test_maxfail_stops_and_says_what_was_not_run(suite, tmp_path):
    (tmp_path / "s2.yaml").write_text("schema_version: 1\nname: s2\ncontrollers: [baseline]\n"
                                      "profiles: [bad.yaml, ok.yaml]\n")  # fmt: skip
    r = rig("suite", tmp_path / "s2.yaml", *ONE_S, "--maxfail", "1", "--out", tmp_path / "out", "--quiet")
    assert r.returncode == 1, r.stderr
    assert "1/2 runs: 0 PASS, 1 FAIL" in r.stdout and "  stopped at --maxfail 1: 1 run not run" in r.stdout


def test_json_is_the_summary(suite, tmp_path):
    r = rig("suite", suite, *ONE_S, "-k", "ok", "--json", "--out", tmp_path / "out", "--quiet")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["counts"] == {"PASS": 1, "FAIL": 0, "ERROR": 0, "ABORTED": 0}
    assert [(x["profile"], x["controller"], x["outcome"]) for x in d["runs"]] == [("ok", "baseline", "PASS")]
    written = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert d == written


def test_check_out_and_megabytes(tmp_path):
    out = tmp_path / "new" / "suite"
    cli_suite._check_out(out, overwrite=False)
    assert out.is_dir()  # made before anything runs
    (out / "summary.json").write_text("{}")
    with pytest.raises(InputError, match="holds an earlier suite"):
        cli_suite._check_out(out, overwrite=False)
    cli_suite._check_out(out, overwrite=True)
    (out / "sub").mkdir()
    (out / "sub" / "f").write_bytes(b"x" * 1_500_000)
    assert cli_suite._megabytes(out) == pytest.approx(1.500002)


def test_the_controllers_are_the_suites_unless_given(suite):
    from rig.batch.suite import load_suite

    s = load_suite(suite, ())
    a = build_parser(["suite"]).parse_args(["suite", str(suite)])
    assert cli_suite._controllers(a, s) == ["baseline"]
    a = build_parser(["suite"]).parse_args(["suite", str(suite), "--controllers", "arc, drc",
                                            "--set", "controller.params.arc.k2=5"])  # fmt: skip
    assert cli_suite._controllers(a, s) == ["arc", "drc"]


def test_the_options_and_their_defaults():
    a = build_parser(["suite"]).parse_args(["suite", "paper/suite"])
    assert (a.controllers, a.out, a.jobs, a.k, a.maxfail, a.junit, a.rerun, a.overwrite, a.dry_run) == (
        None, None, 1, None, None, None, "off", False, False)  # fmt: skip
    assert a.handler is cli_suite.cmd_suite


def test_a_suite_records_its_unit_under_test_in_every_run_and_in_its_summaries(suite, tmp_path):
    st = tmp_path / "bench.yaml"
    st.write_text("name: bench-7\ndut: CYL-0042\nbackend: {name: sim}\n")
    out = tmp_path / "out"
    r = rig("suite", suite, *ONE_S, "--out", out, "--quiet", "--station", st, "--operator", "alice")
    assert r.returncode == 1, r.stderr  # bad fails its criterion
    want = {"dut": "CYL-0042", "operator": "alice", "station": "bench-7"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["uut"] == want
    for run in ("ok_baseline", "bad_baseline"):
        assert json.loads((out / run / "record.json").read_text())["uut"] == want, run
    assert "\nUnit under test: DUT CYL-0042 · operator alice · station bench-7.\n" in (out / "summary.md").read_text()
    r = rig("suite", suite, *ONE_S, "-k", "ok", "--out", tmp_path / "none", "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "none" / "summary.json").read_text())["uut"] == dict.fromkeys(want)
    md = (tmp_path / "none" / "summary.md").read_text()
    assert "\nUnit under test: DUT not given · operator not given · station none (no station file).\n" in md


def test_a_misspelt_batch_file_is_offered_files_of_its_own_kind():
    line = one_line(rig("suite", "paper/suitee"), 2)
    assert line.startswith("rig: error: paper/suitee: no such suite file; did you mean 'paper/suite'")
    assert "'paper/step'" not in line  # a profile, not a suite
    assert "did you mean 'paper/study'?" in one_line(rig("study", "paper/studdy"), 2)
    assert "no such campaign file; did you mean 'campaigns/robustness'" in one_line(
        rig("campaign", "campaigns/robustnes"), 2
    )
