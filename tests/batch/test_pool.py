"""The worker pool of suites and studies (rig/batch/pool.py): a signal early in a batch is never lost, its workers
never outlive it, and they leave no shared memory."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers import REPO, TESTS, echo_job, rig_popen, running

from rig.batch import pool
from rig.run.children import signals_ignored_by_children


def _shm_files(pids) -> set[str]:
    """The /dev/shm files (POSIX semaphores and shared memory) the processes have mapped or open."""
    out = set()
    for pid in pids:
        try:
            out.update(
                line.split()[-1] for line in Path(f"/proc/{pid}/maps").read_text().splitlines() if "/dev/shm/" in line
            )
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    out.add(target)
        except OSError:
            pass
    return out


@pytest.mark.system(serial=True)
def test_sigterm_to_a_suite_with_workers_leaves_no_process_and_no_shared_memory(tmp_path):
    p = rig_popen(
        "suite",
        str(REPO / "profiles" / "paper" / "suite.yaml"),
        "--jobs",
        "2",
        "--quiet",
        "--rerun",
        "off",
        "--out",
        str(tmp_path / "s"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        end = time.monotonic() + 120
        while not list((tmp_path / "s").glob("*/record.json")) and time.monotonic() < end:
            time.sleep(0.05)  # until the first run is under way
        assert list((tmp_path / "s").glob("*/record.json")), "no run started within 120 s"
        kids = [
            int(x)
            for x in subprocess.run(
                ["ps", "-o", "pid=", "--ppid", str(p.pid)], capture_output=True, text=True
            ).stdout.split()
        ]
        assert kids, "the suite started no worker"
        shm = _shm_files([p.pid, *kids])
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143  # stopped by SIGTERM, as a shell reports it
    end = time.monotonic() + 10
    while any(running(k) for k in kids) and time.monotonic() < end:
        time.sleep(0.05)
    alive = [k for k in kids if running(k)]
    assert not alive, f"workers outlived the suite: {alive}"
    assert shm and not [f for f in shm if Path(f).exists()], shm  # the suite's semaphores are gone with it
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["interrupted"]
    for rec in (tmp_path / "s").glob("*/record.json"):
        assert json.loads(rec.read_text())["outcome"] != "RUNNING", rec


@pytest.mark.system(serial=True)
def test_a_pool_interrupted_with_runs_still_queued_waits_only_for_the_runs_under_way():
    """A future the shutdown cancels never counts as done: the stop waited out its whole grace (60 s) for the
    cancelled runs of every interrupted suite with more than 2 × jobs + 1 runs, then killed the workers."""
    ctx = mp.get_context("spawn")
    executor = pool.cf.ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=pool._worker_init)
    with signals_ignored_by_children():
        futures = [executor.submit(echo_job, i) for i in range(12)]
    rows: list[dict] = []
    done = threading.Event()

    def stop() -> None:
        pool._stop_workers(executor, futures, set(), rows.append, grace_s=3600)
        done.set()

    threading.Thread(target=stop, daemon=True).start()
    assert done.wait(300), "the stop waited for runs the shutdown had cancelled"
    executor.shutdown(wait=True)
    assert rows and all(f.cancelled() or f.done() for f in futures)
    assert len(rows) == len({r["i"] for r in rows}) == sum(not f.cancelled() for f in futures)


@pytest.mark.system(serial=True)
def test_the_workers_of_a_batch_that_died_end_and_release_its_pipes(tmp_path):
    """A suite killed outright left its pool workers running its queued cases, re-parented to init, for minutes;
    idle ones waited on their call queue for ever and held the caller's pipes."""
    flag = tmp_path / "go"
    code = (
        "import os, sys, time\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "import multiprocessing as mp\n"
        "from helpers import wait_for_file_job\n"
        "from rig.batch import pool\n"
        "from rig.run.children import signals_ignored_by_children\n"
        "if __name__ == '__main__':\n"
        "    ex = pool.cf.ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context('spawn'),\n"
        "                                     initializer=pool._worker_init)\n"
        "    with signals_ignored_by_children():\n"
        "        fs = [ex.submit(wait_for_file_job, sys.argv[2]) for _ in range(6)]\n"
        "    ready = lambda: [w for w in mp.active_children() if pool._handles_sigterm(w.pid)]\n"
        "    end = time.monotonic() + 240\n"
        "    while len(ready()) < 2 and time.monotonic() < end:\n"
        "        time.sleep(0.05)\n"
        "    print(' '.join(str(p.pid) for p in mp.active_children()), flush=True)\n"
        "    os.kill(os.getpid(), 9)\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code, str(TESTS), str(flag)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    out, err = p.communicate(timeout=300)  # returns once every holder of its pipes (the workers) has gone
    workers = [int(w) for w in out.split()]
    assert p.returncode == -9 and len(workers) == 2, err
    for pid in workers:
        assert not running(pid), pid
