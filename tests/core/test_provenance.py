"""The version and provenance of a record (rig/core/provenance.py)."""

from __future__ import annotations

import subprocess
from importlib import metadata

import pytest
from helpers import REPO, rig


def test_version_matches_the_package_metadata():
    r = rig("--version")
    assert r.returncode == 0 and r.stdout.startswith(f"rig {metadata.version('rig')}")


def _git(*args):
    return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=30)


@pytest.mark.system
@pytest.mark.skipif(not (REPO / ".git").exists(), reason="not a git checkout")
def test_a_record_made_from_a_checkout_names_its_commit(sim_run):
    head = _git("rev-parse", "HEAD")
    if head.returncode != 0:
        pytest.skip("git cannot read this checkout")
    v = sim_run.record["versions"]
    assert v["rig_commit"] == head.stdout.strip()
    assert v["rig_dirty"] == bool(_git("status", "--porcelain", "--untracked-files=no").stdout.strip())
    for pkg in ("rig", "numpy", "numba", "python-can", "cantools", "rerun-sdk"):
        assert v[pkg] == metadata.version(pkg)
