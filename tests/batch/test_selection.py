"""``-k EXPR`` and ``--maxfail N`` on suites (issue 20): pytest's words for which runs to run and when to stop."""

from __future__ import annotations

import json
import re

import pytest
from helpers import REPO, rig

from rig.core.errors import InputError
from rig.core.selection import keyword_matcher, run_names

SHORT = ["--set", "duration_s=1", "--set", "metrics.window_s=0.5", "--set", "metrics.convergence_window_s=0.5"]
NEVER = ["--set", "criteria={s1rms_mm: {max: 1.0e-6}}"]  # every run fails its criterion


@pytest.mark.parametrize(
    ("expr", "selected"),
    [
        ("sine", {"sine_025hz[arc]", "sine_025hz[arnnc]", "sine_025hz[arnnc_plus]"}),
        ("sine and not arnnc", {"sine_025hz[arc]"}),
        ("(step or load) and arc", {"step[arc]"}),
        ("STEP[ARC]", {"step[arc]"}),
        ("not (sine or step)", set()),
    ],
)
def test_keyword_expressions_select_as_pytests_do(expr, selected):
    runs = [(p, c) for p in ("sine_025hz", "step") for c in ("arc", "arnnc", "arnnc_plus")]
    m = keyword_matcher(expr)
    assert {f"{p}[{c}]" for p, c in runs if m(run_names(p, c))} == selected


@pytest.mark.parametrize(("expr", "col"), [("and", 1), ("a or", 5), ("(a", 3), ("a b", 3), ("a )", 3), ("not", 4)])
def test_an_expression_that_does_not_parse_names_its_column(expr, col):
    with pytest.raises(InputError, match=rf"-k '{re.escape(expr)}': expected .* at column {col}$"):
        keyword_matcher(expr)


def test_deep_nesting_is_one_line_and_long_chains_need_no_recursion():
    # 1,200 nested 'not's used to overflow the parser's recursion: an internal error, not a line
    with pytest.raises(InputError, match=r"nest deeper than 100 levels at column 401$"):
        keyword_matcher("not " * 1200 + "sine")
    with pytest.raises(InputError, match=r"nest deeper than 100 levels"):
        keyword_matcher("(" * 500 + "sine" + ")" * 500)
    hundred = keyword_matcher("not " * 100 + "sine")  # 100 levels are allowed: an even number of nots is 'sine'
    assert hundred(["sine_025hz"]) and not hundred(["step"])
    # a flat chain of thousands of names is not nesting, and neither building nor matching it recurses per name
    chain = keyword_matcher(" or ".join(f"p{i}" for i in range(5000)) + " or sine")
    assert chain(["sine_025hz"]) and not chain(["step"])
    assert not keyword_matcher(" and ".join(["sine"] * 5000) + " and step")(["sine_025hz"])


def test_k_runs_only_the_selected_runs_and_says_what_it_deselected(tmp_path):
    out = tmp_path / "s"
    r = rig("suite", "paper/suite", "-k", "sine_025 and not arnnc", "--controllers", "arc,arnnc", "--rerun", "off",
            "--quiet", "--out", out, *SHORT)  # fmt: skip
    assert r.returncode in (0, 1), r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert [(x["profile"], x["controller"]) for x in s["runs"]] == [("sine_025hz", "arc")]
    assert s["cases_planned"] == 1 and s["selection"]["deselected"] == len(s["selection"]["deselected_runs"]) == 15
    assert (
        "15 runs deselected" in r.stdout
        and "Selected with `-k sine_025 and not arnnc`" in (out / "summary.md").read_text()
    )


def test_k_that_selects_nothing_is_one_line_and_writes_nothing(tmp_path):
    r = rig("suite", "paper/suite", "-k", "nosuchcase", "--out", tmp_path / "s", *SHORT)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "selects none of the suite's 40 runs" in lines[0], r.stderr
    assert not (tmp_path / "s").exists()


@pytest.mark.system
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_maxfail_starts_no_run_after_n_failures_and_junit_skips_the_rest(tmp_path, jobs):
    out = tmp_path / "s"
    args = ["-k", "sine_025 or step", "--controllers", "drc,arc,arnnc", "--workers", jobs, "--maxfail", "1"]
    r = rig(
        "suite",
        "paper/suite",
        *args,
        "--rerun",
        "off",
        "--quiet",
        "--out",
        out,
        "--junit",
        out / "j.xml",
        *SHORT,
        *NEVER,
    )
    assert r.returncode == 1, r.stdout + r.stderr  # the verdict on the runs that ran, not an interrupt
    s = json.loads((out / "summary.json").read_text())
    ran = len(s["runs"])
    assert s["selection"]["stopped_at_maxfail"] and not s["interrupted"]
    # in this process exactly one; with workers, the runs already under way finish (at most jobs − 1 more)
    assert 1 <= ran <= int(jobs), ran
    xml = (out / "j.xml").read_text()
    assert xml.count("not run: --maxfail 1 reached before this run started") == s["cases_planned"] - ran > 0
    assert "stopped at --maxfail 1" in r.stdout


def test_maxfail_must_be_positive(tmp_path):
    r = rig("suite", "paper/suite", "--maxfail", "0", "--out", tmp_path / "s")
    assert r.returncode == 2 and "--maxfail: must be >= 1, got 0" in r.stderr and not (tmp_path / "s").exists()


@pytest.mark.system
def test_campaign_k_runs_the_selection_and_resume_runs_the_rest(tmp_path):
    out = tmp_path / "c"
    r = rig("campaign", REPO / "smoke.yaml", "-k", "arnnc", "--workers", "1", "--quiet", "--no-figures", "--out", out)
    assert r.returncode in (0, 1), r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["runs_this_time"] == 4 and s["runs_planned"] == 8 and s["selection"]["deselected"] == 4
    assert {x["controller"] for x in s["controllers"]} == {"arnnc"} and f"--resume {out}" in r.stdout
    r = rig("campaign", REPO / "smoke.yaml", "--resume", out, "--jobs", "1", "--quiet", "--no-figures")
    s = json.loads((out / "summary.json").read_text())
    assert r.returncode in (0, 1) and s["runs_this_time"] == 4 and sum(s["counts"].values()) == 8, r.stderr


@pytest.mark.system
def test_campaign_maxfail_cancels_the_rest_and_the_verdict_is_the_runs(tmp_path):
    out = tmp_path / "c"
    r = rig("campaign", REPO / "smoke.yaml", "--maxfail", "1", "--workers", "1", "--quiet", "--no-figures",
            "--out", out, "--set", "criteria={s1rms_mm: {max: 1.0e-6}}")  # fmt: skip
    assert r.returncode == 1, r.stdout + r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["selection"]["stopped_at_maxfail"] and not s["interrupted"]
    assert 1 <= s["runs_this_time"] < 8 and "stopped at --maxfail 1" in r.stdout


@pytest.mark.system
def test_campaign_k_that_selects_nothing_is_one_line_and_writes_nothing(tmp_path):
    r = rig("campaign", REPO / "smoke.yaml", "-k", "drc", "--out", tmp_path / "c")
    assert r.returncode == 2 and "-k 'drc': selects none of the campaign's 8 runs" in r.stderr, r.stderr
    assert not (tmp_path / "c").exists()


def test_suite_dry_run_lists_the_selected_runs_and_writes_nothing(tmp_path):
    r = rig("suite", "paper/suite", "-k", "load and arc", "--dry-run", "--out", tmp_path / "s")
    assert r.returncode == 0 and r.stdout.splitlines()[:2] == [
        f"load_5kg[arc]  {REPO / 'profiles/paper/load_5kg.yaml'}  40 s",
        f"load_8kg[arc]  {REPO / 'profiles/paper/load_8kg.yaml'}  40 s",
    ]
    assert not (tmp_path / "s").exists()


@pytest.mark.system
def test_suite_and_campaign_json_is_the_summary_alone_on_stdout(tmp_path):
    r = rig("suite", "paper/suite", "-k", "step[arc] and not disturbance", "--json", "--quiet", "--rerun", "off",
            "--out", tmp_path / "s", *SHORT)  # fmt: skip
    s = json.loads(r.stdout)
    assert r.returncode in (0, 1) and [(x["profile"], x["controller"]) for x in s["runs"]] == [("step", "arc")]
    r = rig("campaign", REPO / "smoke.yaml", "-k", "arnnc", "--json", "--quiet", "--no-figures", "--workers", "1",
            "--out", tmp_path / "c")  # fmt: skip
    c = json.loads(r.stdout)
    assert r.returncode in (0, 1) and c["runs_this_time"] == 4 and c["selection"]["k"] == "arnnc", r.stderr
