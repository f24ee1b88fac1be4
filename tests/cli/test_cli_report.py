"""rig.cli.report: rig report DIR — where the page goes (--out a file or a directory), what it refuses before
writing, a damaged run's page written all the same with exit 2, and --pdf without a Chromium. The run is a 1 s
lockstep run on the sim; no browser is started."""

from __future__ import annotations

import shutil

import pytest
from helpers import SHORT_PROFILE, make_profile, one_line, rig

from rig.analysis.report import REPORT_HTML
from rig.cli import build_parser
from rig.cli import report as cli_report
from rig.run.plan import RunRequest
from rig.run.supervisor import run


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    d = tmp_path_factory.mktemp("report") / "r"
    res = run(RunRequest(make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"]), controller="baseline",
                         out_dir=d, rerun="off"))  # fmt: skip
    assert res.outcome == "PASS", res.reason
    return d


@pytest.fixture
def fresh(finished, tmp_path):
    d = tmp_path / "r"
    shutil.copytree(finished, d)
    return d


def _is_page(path):
    text = path.read_text()
    return text.lstrip().lower().startswith("<!doctype html") and "</html>" in text


def test_the_page_goes_into_the_run_by_default(fresh):
    r = rig("report", fresh)
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"report: {fresh / REPORT_HTML}\n" and _is_page(fresh / REPORT_HTML)


def test_out_a_file_or_a_directory(fresh, tmp_path):
    page = tmp_path / "page.html"
    r = rig("report", fresh, "-o", page)
    assert r.returncode == 0 and r.stdout == f"report: {page}\n" and _is_page(page)
    (tmp_path / "pages").mkdir()
    r = rig("report", fresh, "--out", tmp_path / "pages")
    assert r.returncode == 0 and r.stdout == f"report: {tmp_path / 'pages' / REPORT_HTML}\n"
    assert not (fresh / REPORT_HTML).exists()


@pytest.mark.parametrize(
    "out",
    ["{tmp}/page.htm", "{tmp}/page.pdf", "{tmp}/no/such/page.html"],
)
def test_an_out_that_is_not_an_html_file_in_a_directory_is_refused(finished, tmp_path, out):
    out = out.replace("{tmp}", str(tmp_path))
    before = sorted(finished.iterdir())
    line = one_line(rig("report", finished, "--out", out), 2)
    assert line == f"rig: error: --out {out}: expected a .html file in an existing directory"
    assert sorted(finished.iterdir()) == before and list(tmp_path.iterdir()) == []


def test_what_is_not_a_directory_or_not_a_run_is_refused(tmp_path):
    (tmp_path / "f").write_text("")
    assert one_line(rig("report", tmp_path / "f"), 2) == f"rig: error: {tmp_path / 'f'}: not a directory"
    (tmp_path / "empty").mkdir()
    one_line(rig("report", tmp_path / "empty"), 2)
    assert list((tmp_path / "empty").iterdir()) == []


def test_a_damaged_signals_file_still_gets_its_page_and_exit_2(fresh):
    (fresh / "signals.parquet").write_bytes(b"not parquet")
    r = rig("report", fresh)
    line = one_line(r, 2)
    assert r.stdout == f"report: {fresh / REPORT_HTML}\n" and _is_page(fresh / REPORT_HTML)
    assert "signals.parquet" in line and line.endswith(f"the page {fresh / REPORT_HTML} says so")


def test_pdf_without_a_chromium_writes_the_page_and_says_so(fresh):
    r = rig("report", fresh, "--pdf", env={"RIG_CHROMIUM": "/nonexistent/chromium"})
    line = one_line(r, 2)
    assert line == "rig: error: no Chromium found (apt install chromium, or set RIG_CHROMIUM to its path)"
    assert r.stdout == f"report: {fresh / REPORT_HTML}\n" and not (fresh / "report.pdf").exists()


def test_pdf_goes_beside_the_page(fresh, monkeypatch):
    printed = []
    monkeypatch.setattr(cli_report, "headless_chromium", lambda page, pdf: printed.append((page, pdf)))
    r = rig("report", fresh, "--pdf")
    assert r.returncode == 0, r.stderr
    page = fresh / REPORT_HTML
    assert printed == [(page, page.with_suffix(".pdf"))]
    assert r.stdout == f"report: {page}\npdf: {page.with_suffix('.pdf')}\n"


def test_a_suites_directory_gets_a_page_too(tmp_path):
    (tmp_path / "short.yaml").write_text(SHORT_PROFILE)
    (tmp_path / "s.yaml").write_text("schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [short.yaml]\n")
    sets = ["--set", "duration_s=1", "--set", "metrics.window_s=0.5"]
    assert rig("suite", tmp_path / "s.yaml", *sets, "--out", tmp_path / "out", "--quiet").returncode == 0
    r = rig("report", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    assert (
        r.stdout == f"report: {tmp_path / 'out' / REPORT_HTML}\n"
        and "short" in (tmp_path / "out" / REPORT_HTML).read_text()
    )


def test_the_options_and_their_defaults():
    a = build_parser(["report"]).parse_args(["report", "D"])
    assert (str(a.dir), a.out, a.pdf) == ("D", None, False) and a.handler is cli_report.cmd_report
