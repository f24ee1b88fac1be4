"""The Dask cluster of a campaign (rig/batch/campaign/cluster.py): a bad address is one line before anything is
written, an interrupt while the workers load is an interrupt. Nothing here leaves loopback."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time

import pytest
from helpers import REPO, one_line, rig

# ---------------------------------------------------------------------------------------------------------------
# 5. a bad Dask or Optuna address is one line before anything is written (nothing here leaves loopback)


def _refused_port() -> int:
    with socket.socket() as s:  # bound, never listening: a connection to it is refused at once
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.system
@pytest.mark.parametrize(
    "content, args, words",
    [
        ("{}", ["--scheduler-file", "{f}"], "not a Dask scheduler file (no address"),
        ("{not json", ["--scheduler-file", "{f}"], "not a Dask scheduler file (JSONDecodeError"),
        (None, ["--scheduler", "not a url"], "expected a Dask scheduler address such as tcp://HOST:8786"),
        (None, ["--scheduler", "tcp://127.0.0.1:{port}"], "no Dask scheduler answers at tcp://127.0.0.1:"),
    ],
    ids=["empty-file", "bad-json", "not-a-url", "refused"],
)
def test_a_bad_scheduler_is_one_line_and_leaves_no_directory(tmp_path, content, args, words):
    f = tmp_path / "sched.json"
    if content is not None:
        f.write_text(content)
    args = [x.format(f=f, port=_refused_port()) for x in args]
    r = rig("campaign", REPO / "smoke.yaml", *args, "--out", tmp_path / "out", "--quiet", timeout=120)
    assert words in one_line(r, 2)
    assert not (tmp_path / "out").exists()
    r = rig("campaign", REPO / "smoke.yaml", *args, "--out", tmp_path / "out", "--quiet", timeout=120)
    assert "holds a campaign already" not in r.stderr and words in one_line(r, 2)  # the same answer again


# ---------------------------------------------------------------------------------------------------------------
# 6. a signal while a campaign's workers load is an interrupt, not "the workers cannot run the rig"


def test_an_interrupt_while_the_workers_load_is_an_interrupt_not_a_worker_error():
    from rig.batch.campaign.cluster import prepare_workers
    from rig.core.errors import Aborted, RigError

    class Client:
        def __init__(self, exc):
            self.exc = exc

        def register_plugin(self, *a, **k):
            raise self.exc

    with pytest.raises(Aborted):
        prepare_workers(Client(Aborted("stopped by signal SIGTERM")), ["arc"], ["sim"], local=True)
    with pytest.raises(RigError, match="the Dask workers cannot run the rig: ImportError"):
        prepare_workers(Client(ImportError("no module named rig")), ["arc"], ["sim"], local=True)


@pytest.mark.system(serial=True)
def test_sigterm_to_a_campaign_at_random_moments_is_143_with_a_summary_and_no_traceback(tmp_path):
    import random

    # smoke.yaml with 15 seeds: 60 runs, ~20 CPU-s here, which no machine finishes inside the signal's window (a
    # trial that finished first would check nothing)
    long = tmp_path / "long.yaml"
    text = (REPO / "smoke.yaml").read_text().replace("seeds: [1, 2]", f"seeds: {list(range(1, 16))}")
    long.write_text(text.replace("profiles/paper/", f"{REPO}/profiles/paper/"))
    assert long.read_text() != (REPO / "smoke.yaml").read_text()
    rng = random.Random(6)
    for i in range(3):
        out = tmp_path / f"c{i}"
        cmd = [sys.executable, "-m", "rig", "campaign", long, "--workers", "2", "--out", out]
        p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 120
        while not (out / "campaign.json").exists() and p.poll() is None and time.monotonic() < end:
            time.sleep(0.02)
        # the moment is the test's input (a seeded random one: the cluster starting, the workers loading, the first
        # runs), not a wait for something to happen
        time.sleep(rng.uniform(0.0, 2.5))
        p.send_signal(signal.SIGTERM)
        try:
            _, err = p.communicate(timeout=180)
        finally:
            if p.poll() is None:  # it ignored the signal: never leave a campaign and its cluster behind
                p.kill()
                p.communicate()
        assert p.returncode == 143, err
        assert (out / "summary.json").is_file() and json.loads((out / "summary.json").read_text())["interrupted"]
        assert not any(w in err for w in ("Traceback", "internal error", "cannot run the rig")), err
