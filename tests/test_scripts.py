"""The adversarial checks as a user meets them (scripts/adversarial.py), bounded and seeded."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from helpers import REPO

# ---------------------------------------------------------------------------------------------------------------
# items 1-9 as a user meets them: scripts/adversarial.py, bounded and seeded (make test-slow)


@pytest.mark.system(serial=True)  # real-time runs, kill -9, signals and busy loops
@pytest.mark.slow
def test_the_adversarial_checks_hold(tmp_path):
    args = ["--seed", "19", "--profiles", "40", "--sets", "20", "--cli", "20", "--kills", "3", "--trials", "2"]
    r = subprocess.run(
        [sys.executable, REPO / "scripts" / "adversarial.py", *args, "--only", "fuzz,kill,suite,listen,faults"],
        cwd=REPO, capture_output=True, text=True, timeout=600, env={**os.environ, "TMPDIR": str(tmp_path)},
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]


@pytest.mark.system(serial=True)  # real-time runs, kill -9, signals and busy loops
@pytest.mark.slow
def test_the_round_three_checks_hold(tmp_path):
    # issue 28's list (scripts/adversarial_round3.py) on its own, one signal trial of each kind: some 1-3 minutes,
    # kept apart from the bounded set above so that it does not crowd that one's 600 s timeout
    args = ["--seed", "28", "--trials", "1", "--only", "round3"]
    r = subprocess.run([sys.executable, REPO / "scripts" / "adversarial.py", *args], cwd=REPO, capture_output=True,
                       text=True, timeout=600, env={**os.environ, "TMPDIR": str(tmp_path)})  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]


# ---------------------------------------------------------------------------------------------------------------
# the Makefile's plans (make -n: what each target would run, nothing run), on a fresh venv that does not exist


def _plan(*targets: str, **variables: str) -> list[str]:
    fresh = f"/tmp/rig-no-such-venv-{os.getpid()}"
    args = ["make", "-n", "--no-print-directory", f"VENV={fresh}", *(f"{k}={v}" for k, v in variables.items())]
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}  # under make test
    r = subprocess.run([*args, *targets], cwd=REPO, capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    return [ln for ln in r.stdout.splitlines() if not ln.startswith("make[")]


def test_make_run_installs_what_running_needs_and_ends_with_the_reports_path():
    plan = _plan("run", RUN_OUT="logs/paper-x")
    installs = [ln for ln in plan if "pip install" in ln]
    assert any(ln.endswith(" -e .") for ln in installs)
    assert not [ln for ln in installs if "test" in ln or "lint" in ln or "examples" in ln]
    assert any("rig suite profiles/paper/suite.yaml" in ln and "--out logs/paper-x" in ln for ln in plan)
    assert any("rig report logs/paper-x" in ln for ln in plan)
    assert plan[-1] == 'echo "open: logs/paper-x/report.html"'


def test_make_test_installs_the_test_and_lint_tools_on_top():
    installs = [ln for ln in _plan("test") if "pip install" in ln]
    assert any(ln.endswith(" -e .") for ln in installs) and any("-e '.[test,lint]'" in ln for ln in installs)
