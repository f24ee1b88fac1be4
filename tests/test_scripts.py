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
