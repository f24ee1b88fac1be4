"""rig report in a browser: headless Chromium opens a suite's page, follows the row of the run that FAILed to that
run's own page, and finds its events, the backend's counters and the units there; both pages are screenshotted
(kept under the test's directory)."""

from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path
from urllib.parse import urljoin, urlparse

import pytest
from helpers import REPO, SHORT_PROFILE, rig

from rig.analysis.report import find_chromium, headless_chromium

pytestmark = [
    pytest.mark.system,
    pytest.mark.skipif(find_chromium() is None, reason="no Chromium (apt install chromium)"),
]


def _dom(url: str) -> str:
    """The page at ``url`` as Chromium renders it (its DOM after load)."""
    with tempfile.TemporaryDirectory() as profile:
        p = subprocess.run(
            [find_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
             "--no-first-run", "--disable-extensions", "--disable-background-networking", f"--user-data-dir={profile}",
             "--dump-dom", url],
            capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
    assert p.returncode == 0 and "<html" in p.stdout, p.stderr[-500:]
    return p.stdout


def test_a_suites_page_leads_to_the_failed_runs_page_with_its_events_counters_and_units(tmp_path):
    (tmp_path / "short.yaml").write_text(SHORT_PROFILE)
    (tmp_path / "strict.yaml").write_text(
        SHORT_PROFILE.replace("name: short", "name: strict").replace("{max: 50}", "{max: 0.0001}")
    )
    (tmp_path / "s.yaml").write_text(
        "schema_version: 1\nname: t\ncontrollers: [baseline]\nprofiles: [short.yaml, strict.yaml]\n"
    )
    out = tmp_path / "suite"
    station = REPO / "profiles" / "stations" / "virtual_demo.yaml"  # a CAN bus: the backend counts its frames
    r = rig("suite", tmp_path / "s.yaml", "--out", out, "--station", station, "--set", "duration_s=1",
            "--set", "metrics.window_s=0.5", "--quiet", "--yes")  # fmt: skip
    assert r.returncode == 1, r.stdout + r.stderr  # strict FAILs by design
    assert rig("report", out).returncode == 0
    suite_url = (out / "report.html").resolve().as_uri()
    suite = _dom(suite_url)
    # the FAIL row's verdict is the link to that run's own page, resolved as the browser resolves it
    link = re.search(r'<tr><td>strict</td>.*?<a class="run" href="([^"]+)">FAIL</a>', suite, re.S)
    assert link, suite[-3000:]
    page_url = urljoin(suite_url, link.group(1))
    page_path = Path(urlparse(page_url).path)
    assert page_path == (out / "strict_baseline" / "report.html").resolve() and page_path.is_file()
    run = _dom(page_url)
    assert '<span class="FAIL">FAIL</span>' in run and "<title>FAIL · " in run
    events = re.search(r'<table class="events">(.*?)</table>', run, re.S)
    assert events and "armed" in events.group(1) and "loop started" in events.group(1)
    counters = re.search(r'<table class="counters">(.*?)</table>', run, re.S)
    assert counters and "frames_tx" in counters.group(1), run[-3000:]
    assert "<td>s1rms_mm</td>" in run and "<td>mm</td>" in run  # a metric beside its unit
    assert "<td>lateness p99</td>" in run and "<td>µs</td>" in run  # the loop's figures in words, with units
    assert re.search(r'<a href="signals.parquet">signals.parquet</a>', run)
    back = re.search(r'<a href="([^"]+)">back to suite t</a>', run)
    assert back and Path(urlparse(urljoin(page_url, back.group(1))).path) == (out / "report.html").resolve()
    for name, page in (("suite", out / "report.html"), ("run", page_path)):  # what a reader sees, kept
        headless_chromium(page, png=tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
