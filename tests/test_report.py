"""rig report (rig/analysis/report.py): one self-contained HTML page of a run or a suite, rendered by headless
Chromium where the machine has one (CI installs Debian's chromium: .ci/run)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import SHORT_PROFILE, rig
from matplotlib import image

from rig.analysis.report import find_chromium, headless_chromium

needs_chromium = pytest.mark.skipif(find_chromium() is None, reason="no Chromium (apt install chromium)")


def _self_contained(page: str, figures: int) -> None:
    """No script, and every reference an embedded PNG (``figures`` of them)."""
    assert "<script" not in page
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert len(refs) == figures and all(r.startswith("data:image/png;base64,") for r in refs), refs[:3]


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
    _self_contained(page, figures=1)
    assert '<span class="FAIL">FAIL</span>' in page and "s1rms_mm = " in page
    assert "<h2>Criteria</h2>" in page and "<h2>Profile (resolved)</h2>" in page and "name: strict" in page
    assert "<h2>Versions</h2>" in page and "rig" in page


def test_a_suite_report_renders_its_summary(suite_dir):
    image.imsave(suite_dir / "fig_extra.png", np.linspace(0, 1, 64).reshape(8, 8))
    r = rig("report", suite_dir, "--out", suite_dir / "page.html")
    assert r.returncode == 0, r.stderr
    page = (suite_dir / "page.html").read_text()
    _self_contained(page, figures=1)  # the directory's one figure
    assert "<table>" in page and "<td>strict</td>" in page and "Not passed" in page


def test_a_directory_that_is_neither_is_one_line(tmp_path):
    r = rig("report", tmp_path)
    assert r.returncode == 2 and "not a run, suite or campaign directory" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "report.html").exists()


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
