"""rig report (rig/analysis/report.py): one self-contained HTML page of a run or a suite, rendered by headless
Chromium where the machine has one (CI installs Debian's chromium: .ci/run)."""

from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import REPO, SHORT_PROFILE, rig
from matplotlib import image

from rig.analysis.report import find_chromium, headless_chromium
from rig.cli import main

needs_chromium = pytest.mark.skipif(find_chromium() is None, reason="no Chromium (apt install chromium)")


def _self_contained(page: str, figures: int, where: Path) -> None:
    """No script; every image an embedded PNG (``figures`` of them); every link a relative one to a file that is
    there (the run's files, its own page, the batch's page: nothing on a network)."""
    assert "<script" not in page
    srcs = re.findall(r'src="([^"]*)"', page)
    assert len(srcs) == figures and all(r.startswith("data:image/png;base64,") for r in srcs), srcs[:3]
    for href in re.findall(r'href="([^"]*)"', page):
        assert ":" not in href and not href.startswith("/"), href
        assert (where / href).is_file(), href


@pytest.fixture(scope="module")
def suite_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    (tmp / "short.yaml").write_text(SHORT_PROFILE)
    (tmp / "strict.yaml").write_text(
        SHORT_PROFILE.replace("name: short", "name: strict").replace("{max: 50}", "{max: 0.0001}")
    )
    (tmp / "s.yaml").write_text(
        "schema_version: 1\nname: t\ncontrollers: [baseline]\nprofiles: [short.yaml, strict.yaml]\n"
    )
    r = rig("suite", tmp / "s.yaml", "--out", tmp / "out", "--seed", "1", "--quiet")
    assert r.returncode == 1, r.stderr
    return tmp / "out"


def test_a_run_report_holds_verdict_criteria_profile_versions_and_an_embedded_figure(suite_dir):
    run = suite_dir / "strict_baseline"
    r = rig("report", run)
    assert r.returncode == 0, r.stderr
    page = (run / "report.html").read_text()
    _self_contained(page, figures=1, where=run)
    assert '<span class="FAIL">FAIL</span>' in page and "s1rms_mm = " in page
    assert "<h2>Criteria</h2>" in page and "<h2>Profile (resolved)</h2>" in page and "name: strict" in page
    assert "<h2>Versions</h2>" in page and "rig" in page


def test_a_suite_report_renders_its_summary(suite_dir):
    image.imsave(suite_dir / "fig_extra.png", np.linspace(0, 1, 64).reshape(8, 8))
    r = rig("report", suite_dir, "--out", suite_dir / "page.html")
    assert r.returncode == 0, r.stderr
    page = (suite_dir / "page.html").read_text()
    _self_contained(page, figures=1, where=suite_dir)  # the directory's one figure
    assert "<table>" in page and "<td>strict</td>" in page and "Not passed" in page


def test_a_directory_that_is_neither_is_one_line(tmp_path):
    r = rig("report", tmp_path)
    assert r.returncode == 2 and "not a run, suite or campaign directory" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "report.html").exists()


@pytest.mark.system
@needs_chromium
def test_headless_chromium_renders_the_suite_report_and_prints_a_pdf(suite_dir, tmp_path):
    r = rig("report", suite_dir, "--pdf")
    assert r.returncode == 0, r.stderr
    assert (suite_dir / "report.pdf").read_bytes().startswith(b"%PDF")
    shot = tmp_path / "shot.png"
    headless_chromium(suite_dir / "report.html", png=shot)
    px = image.imread(shot)
    assert px.shape[1] == 1280
    ink = np.mean(px[..., :3], axis=2) < 0.5  # dark pixels: text and table rules drawn
    assert 0.002 < ink.mean() < 0.5, ink.mean()  # neither a blank page nor a black one


# -- issue 28, 8: a damaged signals.parquet is said on the page, on stderr and in the exit status ------------------


def _damage(signals: Path, how: str) -> None:
    data = signals.read_bytes()
    if how == "truncated":
        signals.write_bytes(data[: len(data) // 2])
    elif how == "garbage":
        signals.write_bytes(np.random.default_rng(28).bytes(len(data)))
    else:
        signals.unlink()


@pytest.mark.parametrize("how", ["truncated", "garbage", "deleted"])
def test_a_run_report_of_damaged_signals_says_so_where_the_figure_would_be_and_exits_2(
    suite_dir, tmp_path, how, capsys
):
    run = tmp_path / "r"
    shutil.copytree(suite_dir / "short_baseline", run)
    signals = run / "signals.parquet"
    _damage(signals, how)
    assert main(["plot", str(run)]) == 2 and main(["export", str(run), "--out", str(tmp_path / "x")]) == 2
    capsys.readouterr()
    assert main(["report", str(run)]) == 2  # it was 0, with a page that had no figure and no word of why
    out, err = capsys.readouterr()
    problem = f"{run}: no signals.parquet (the record counts " if how == "deleted" else f"{signals}: not a readable"
    (line,) = err.splitlines()
    assert line.startswith(f"rig: error: {problem}") and line.endswith(f"{run / 'report.html'} says so"), line
    assert out.splitlines() == [f"report: {run / 'report.html'}"]  # the page is still written: all but the figure
    page = (run / "report.html").read_text()
    _self_contained(page, figures=0, where=run)
    note = re.search(r'<h2>Signals</h2>\s*<p class="damaged">([^<]*)</p>', page)
    assert note and note.group(1).startswith(f"No figure: {html.escape(problem)}"), page[-3000:]
    assert "<h2>Criteria</h2>" in page and "<h2>Profile (resolved)</h2>" in page


def test_a_run_report_of_a_run_that_ended_at_tick_0_says_why_there_is_no_figure_and_exits_0(tmp_path, capsys):
    data = yaml.safe_load((REPO / "profiles" / "paper" / "step.yaml").read_text())
    data.update(duration_s=1, metrics={"window_s": 0.5}, safety={**data.get("safety", {}), "x_limit_m": 0.05})
    (tmp_path / "step.yaml").write_text(yaml.safe_dump(data))  # -90 mm at t = 0: trips before a command
    run = tmp_path / "r"
    assert main(["run", str(tmp_path / "step.yaml"), "--rerun", "off", "--out", str(run)]) == 3
    capsys.readouterr()
    assert main(["report", str(run)]) == 0  # nothing is damaged: there was never a tick to draw
    out, err = capsys.readouterr()
    page = (run / "report.html").read_text()
    assert not err and re.search(r'<h2>Signals</h2>\s*<p class="meta">No figure: ', page), err


def test_a_suite_report_names_the_runs_whose_signals_are_damaged_and_exits_2(suite_dir, tmp_path, capsys):
    suite = tmp_path / "suite"
    shutil.copytree(suite_dir, suite)
    summary = json.loads((suite / "summary.json").read_text())
    for r in summary["runs"]:  # the copy's own runs
        r["out_dir"] = str(suite / Path(r["out_dir"]).name)
    (suite / "summary.json").write_text(json.dumps(summary))
    assert main(["report", str(suite)]) == 0
    capsys.readouterr()
    signals = suite / "strict_baseline" / "signals.parquet"
    _damage(signals, "truncated")
    assert main(["report", str(suite)]) == 2  # it was 0: the suite's figures leave such a run out, without a word
    out, err = capsys.readouterr()
    (line,) = err.splitlines()
    assert line.startswith(f"rig: error: {signals}: not a readable Parquet file"), line
    page = (suite / "report.html").read_text()
    note = re.search(r'<p class="damaged">([^<]*)</p>\s*<ul><li>([^<]*)</li></ul>', page)
    assert note and note.group(2).startswith(html.escape(f"{signals}: not a readable Parquet file")), page[-3000:]


def test_a_run_report_names_the_unit_under_test_and_a_record_from_before_says_it_was_not_recorded(suite_dir, tmp_path):
    from rig.analysis.report import build_report

    suite_page, _ = build_report(suite_dir)  # the suite ran without --dut or a station: its summary says so
    assert "Unit under test: DUT not given · operator not given · station none (no station file)." in suite_page
    run = tmp_path / "run"
    shutil.copytree(suite_dir / "strict_baseline", run)
    rec = json.loads((run / "record.json").read_text())
    assert rec["uut"] == {"dut": None, "operator": None, "station": None}
    rec["uut"] = {"dut": "SN-<1>", "operator": "Zoë", "station": "bench-7"}
    (run / "record.json").write_text(json.dumps(rec))
    page, _ = build_report(run)
    assert "<h2>Unit under test</h2>" in page
    for row in (
        "<td>DUT</td><td>SN-&lt;1&gt;</td>",
        "<td>operator</td><td>Zoë</td>",
        "<td>station</td><td>bench-7</td>",
    ):
        assert row in page, row
    del rec["uut"]
    (run / "record.json").write_text(json.dumps(rec))
    page, _ = build_report(run)
    assert '<h2>Unit under test</h2>\n<p class="meta">not recorded (written before the rig recorded it)</p>' in page


def test_a_suite_page_written_elsewhere_or_of_a_copied_suite_links_to_the_right_runs(suite_dir, tmp_path):
    from rig.analysis.report import write_report

    elsewhere = tmp_path / "pages" / "suite.html"
    elsewhere.parent.mkdir()
    page_path, _ = write_report(suite_dir, elsewhere)
    page = page_path.read_text()
    _self_contained(page, figures=len(list(suite_dir.glob("*.png"))), where=elsewhere.parent)  # every link resolves
    run_page = (suite_dir / "strict_baseline" / "report.html").read_text()
    back = re.search(r'<a href="([^"]+)">back to suite', run_page)
    assert back and (suite_dir / "strict_baseline" / back.group(1)).resolve() == elsewhere.resolve()
    copy = tmp_path / "copy"
    shutil.copytree(suite_dir, copy)
    for f in copy.glob("*/report.html"):
        f.unlink()
    before = (suite_dir / "strict_baseline" / "report.html").stat().st_mtime_ns
    write_report(copy)
    assert (copy / "strict_baseline" / "report.html").is_file()  # the copy's own runs get their pages
    assert (suite_dir / "strict_baseline" / "report.html").stat().st_mtime_ns == before  # the original is left alone
    _self_contained((copy / "report.html").read_text(), figures=len(list(copy.glob("*.png"))), where=copy)


def test_user_text_never_becomes_markup_or_a_script_link(suite_dir, tmp_path):
    from rig.analysis.report import _md, build_report

    html_out = str(
        _md("DUT [SN1](javascript:alert(1)) and <script>x()</script>, [docs](docs/a.md), [w](https://x.org)")
    )
    assert 'href="#"' in html_out and "javascript:" not in html_out and "<script" not in html_out
    assert 'href="docs/a.md"' in html_out and 'href="https://x.org"' in html_out
    page, _ = build_report(suite_dir / "strict_baseline")
    assert "&#34;" not in page.split("</style>")[0]  # the stylesheet is the rig's own: not escaped as text
