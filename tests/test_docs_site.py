"""The docs as a site: ``mkdocs build --strict`` of mkdocs.yml passes (every link and anchor between the pages
resolves, no page is left out of the navigation), and the README stays a front page that points into it."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from helpers import REPO


def test_the_site_builds_strict_with_every_page_in_its_navigation(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(tmp_path / "site")],
        cwd=REPO, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    pages = sorted(p.stem for p in (REPO / "docs").glob("*.md"))
    nav = (REPO / "mkdocs.yml").read_text()
    assert [p for p in pages if f" {p}.md" not in nav] == []  # a page left out is one a reader cannot find
    # docs/README.md is the site's first page: index.html
    built = {"README": "index"}
    assert all((tmp_path / "site" / f"{built.get(p, p)}.html").is_file() for p in pages)


def test_the_readme_is_a_front_page_whose_links_into_docs_resolve():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    links = re.findall(r"\]\((docs/[^)#]+)(#[^)]*)?\)", text)
    assert len(links) > 15
    for path, _ in links:
        assert (REPO / path).is_file(), path
    for page in (REPO / "docs").glob("*.md"):
        if page.name != "README.md":
            assert f"docs/{page.name}" in text, f"the README's guide does not point to {page.name}"
