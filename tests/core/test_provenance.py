"""The version and provenance of a record (rig/core/provenance.py): the version line, and the commit and dirtiness
of the checkout the rig runs from (None, never an error, outside one)."""

from __future__ import annotations

import subprocess
from importlib import metadata

import pytest
from helpers import REPO, rig

from rig.core import provenance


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


# -- the module's functions: the version line, and the git state of a checkout made here -----------------------------


@pytest.fixture
def fresh_git_state():
    """git_state is read once per process: cleared before and after, so the test's answer is its own."""
    provenance.git_state.cache_clear()
    yield provenance.git_state
    provenance.git_state.cache_clear()


def test_the_version_line_names_a_dirty_checkouts_commit(monkeypatch):
    monkeypatch.setattr(provenance, "rig_version", lambda: "9.9.9")
    monkeypatch.setattr(provenance, "git_state", lambda: {"commit": "0123456789abcdef0123", "dirty": True})
    assert provenance.version_line() == "rig 9.9.9 (git 0123456789ab, dirty)"
    monkeypatch.setattr(provenance, "git_state", lambda: {"commit": "0123456789abcdef0123", "dirty": False})
    assert provenance.version_line() == "rig 9.9.9 (git 0123456789ab)"
    monkeypatch.setattr(provenance, "git_state", lambda: None)
    assert provenance.version_line() == "rig 9.9.9"


def test_a_rig_that_is_not_installed_says_so(monkeypatch):
    def not_installed(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(provenance.metadata, "version", not_installed)
    assert provenance.rig_version() == "unknown (not installed)"


def test_a_copy_outside_any_checkout_has_no_git_state(monkeypatch, tmp_path, fresh_git_state):
    monkeypatch.setattr(provenance, "SOURCE_ROOT", tmp_path)
    assert fresh_git_state() is None


def test_no_git_program_is_no_git_state_not_an_error(monkeypatch, tmp_path, fresh_git_state):
    (tmp_path / ".git").mkdir()
    monkeypatch.setattr(provenance, "SOURCE_ROOT", tmp_path)

    def no_git(*a, **k):
        raise FileNotFoundError("git")

    monkeypatch.setattr(provenance.subprocess, "run", no_git)
    assert fresh_git_state() is None


def _checkout(root):
    root.mkdir()
    for args in (("init", "-q"), ("config", "user.email", "t@example.org"), ("config", "user.name", "t")):
        _git_in(root, *args)
    (root / "tracked.txt").write_text("one\n")
    _git_in(root, "add", "tracked.txt")
    _git_in(root, "commit", "-q", "-m", "first")
    return _git_in(root, "rev-parse", "HEAD").stdout.strip()


def _git_in(root, *args):
    r = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    return r


@pytest.mark.system
def test_a_checkout_gives_its_commit_and_a_changed_tracked_file_makes_it_dirty(monkeypatch, tmp_path, fresh_git_state):
    root = tmp_path / "rig-checkout"
    commit = _checkout(root)
    monkeypatch.setattr(provenance, "SOURCE_ROOT", root)
    (root / "untracked.txt").write_text("not part of the rig's history\n")
    assert fresh_git_state() == {"commit": commit, "dirty": False}
    assert fresh_git_state() is fresh_git_state()  # read once per process
    (root / "tracked.txt").write_text("two\n")
    fresh_git_state.cache_clear()
    assert fresh_git_state() == {"commit": commit, "dirty": True}


@pytest.mark.system
def test_a_package_inside_some_other_repository_has_no_git_state(monkeypatch, tmp_path, fresh_git_state):
    root = tmp_path / "other"
    _checkout(root)
    inner = root / "site-packages"
    (inner / ".git").mkdir(parents=True)  # a stray .git beside the package does not make it a checkout of its own
    monkeypatch.setattr(provenance, "SOURCE_ROOT", inner)
    assert fresh_git_state() is None


@pytest.mark.system
def test_reading_the_git_state_never_writes_the_checkouts_index(monkeypatch, tmp_path, fresh_git_state):
    # a plain `git status` refreshes the index whenever a tracked file's stat data changed; a run doing that beside
    # the user's own `git commit` (or in make test-can's guest, over 9p) once left a truncated .git/index
    root = tmp_path / "rig-checkout"
    _checkout(root)
    index = root / ".git" / "index"
    before = index.stat().st_mtime_ns
    import os

    os.utime(root / "tracked.txt", ns=(before + 5_000_000_000, before + 5_000_000_000))  # same content, new stat
    monkeypatch.setattr(provenance, "SOURCE_ROOT", root)
    assert fresh_git_state()["dirty"] is False
    assert index.stat().st_mtime_ns == before
