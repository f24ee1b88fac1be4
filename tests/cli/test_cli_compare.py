"""rig.cli.compare: rig compare RUN_A RUN_B — the gate's exit status, the text, --json, --junit and the figure, and
the options it refuses before anything is written. The runs are two 1 s lockstep runs on the sim that differ only
in their seed (seed 3 tracks a little better than the profile's seed 7)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest
from helpers import SHORT_PROFILE, make_profile, one_line, rig

from rig.cli import build_parser
from rig.cli import compare as cli_compare
from rig.run.plan import RunRequest
from rig.run.supervisor import run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """(worse, better): the same 1 s run with seeds 7 and 3."""
    root = tmp_path_factory.mktemp("compare")
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"])
    out = []
    for name, seed in (("seed7", 7), ("seed3", 3)):
        res = run(RunRequest(prof, controller="baseline", seed=seed, out_dir=root / name, rerun="off"))
        assert res.outcome == "PASS", res.reason
        out.append(res.out_dir)
    w, b = out
    m = lambda d: json.loads((d / "record.json").read_text())["metrics"]  # noqa: E731
    assert m(w)["s1rms_mm"] > m(b)["s1rms_mm"] and m(w)["s1m_mm"] > m(b)["s1m_mm"]
    return w, b


def test_an_improvement_passes_the_gate_and_says_what_changed(runs):
    worse, better = runs
    r = rig("compare", worse, better, "--no-plot")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert out.startswith(f"A  {worse}  ") and f"\nB  {better}  " in out
    assert "what changed (" in out and "seed" in out
    assert out.rstrip().endswith("no regression beyond 0.05 (5%) in s1rms_mm, s1m_mm")
    assert "figure:" not in out and not (better / "compare.png").exists()


def test_a_worsening_beyond_the_tolerance_is_exit_1_naming_the_metric(runs):
    worse, better = runs
    r = rig("compare", better, worse, "--tolerance", "0", "--metric", "s1rms_mm", "--no-plot")
    assert r.returncode == 1, r.stderr
    assert "REGRESSED beyond 0 (0%): s1rms_mm " in r.stdout and "s1m_mm" not in r.stdout.splitlines()[-1]
    # a tolerance wider than the worsening lets it through
    assert rig("compare", better, worse, "--tolerance", "1", "--no-plot").returncode == 0


def test_json_has_the_gate_and_no_figure_with_no_plot(runs):
    worse, better = runs
    r = rig("compare", better, worse, "--tolerance", "0", "--json", "--no-plot")
    assert r.returncode == 1
    d = json.loads(r.stdout)
    assert d["a"]["run_dir"] == str(better) and d["b"]["run_dir"] == str(worse)
    assert d["tolerance"] == 0 and d["regressed"] == ["s1rms_mm", "s1m_mm"] and d["exit_status"] == 1
    assert d["figure"] is None
    assert {"key": "seed", "a": 3, "b": 7} in d["changed"]
    gated = {m["name"]: m for m in d["metrics"] if m["gated"]}
    assert set(gated) == {"s1rms_mm", "s1m_mm"} and all(m["ratio"] > 1 for m in gated.values())


def test_junit_has_a_case_per_gated_metric_and_a_regression_a_failure(runs, tmp_path):
    worse, better = runs
    junit = tmp_path / "compare.xml"
    r = rig("compare", better, worse, "--metric", "s1rms_mm", "--metric", "du_rms_v", "--tolerance", "0",
            "--junit", junit, "--no-plot")  # fmt: skip
    assert r.returncode == 1
    root = ET.parse(junit).getroot()
    cases = {c.get("name"): c for c in root.iter("testcase")}
    assert set(cases) == {"s1rms_mm", "du_rms_v"}
    assert cases["s1rms_mm"].find("failure") is not None
    props = {p.get("name"): p.get("value") for p in root.iter("property")}
    assert props["a.run_dir"] == str(better) and props["b.outcome"] == "PASS"


def test_the_overlaid_figure_goes_to_plot_or_beside_run_b(runs, tmp_path):
    worse, better = runs
    fig = tmp_path / "both.png"
    r = rig("compare", worse, better, "--plot", fig)
    assert r.returncode == 0, r.stderr
    assert r.stdout.rstrip().endswith(f"figure: {fig}") and fig.stat().st_size > 0
    assert not (better / "compare.png").exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (["--plot", "{tmp}/fig.jpg"], "fig.jpg: expected a .png, .svg, .pdf file in an existing directory"),
        (["--plot", "{tmp}/no/such/fig.png"], "fig.png: expected a .png, .svg, .pdf file in an existing directory"),
        (["--metric", "s1rms_nm", "--no-plot"], "s1rms_nm"),
        (["--tolerance", "much"], "argument --tolerance: invalid float value: 'much'"),
        (["--junit", "{tmp}"], "argument --junit: {tmp}: is a directory"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_is_written(runs, tmp_path, args, words):
    worse, better = runs
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    before = sorted(better.iterdir())
    assert words.replace("{tmp}", str(tmp_path)) in one_line(rig("compare", worse, better, *args), 2)
    assert sorted(better.iterdir()) == before and list(tmp_path.iterdir()) == []


def test_a_directory_that_is_not_a_run_is_exit_2(runs, tmp_path):
    assert str(tmp_path) in one_line(rig("compare", runs[0], tmp_path, "--no-plot"), 2)


def test_the_options_and_their_defaults():
    a = build_parser(["compare"]).parse_args(["compare", "A", "B"])
    assert (a.a, a.b, a.metrics, a.tolerance, a.json, a.junit, a.plot, a.no_plot) == (
        "A", "B", None, 0.05, False, None, None, False)  # fmt: skip
    assert a.handler is cli_compare.cmd_compare
