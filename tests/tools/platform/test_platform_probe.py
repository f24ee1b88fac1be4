"""The latency floor's probe (rig/tools/platform/probe.py): cyclictest's summary line read into figures, the rig's
own probe's figures and notes, the probe as the child process ``rig doctor`` starts, and the words of a probe that
failed or never finished. SCHED_FIFO and the CPU pinning are never taken by this (the test's) process."""

from __future__ import annotations

import os
import subprocess
import sys
from types import SimpleNamespace

import pytest

from rig.tools.platform import probe

CYCLICTEST_OUT = "T: 0 ( 4242) P:50 I:1000 C:   5000 Min:      2 Act:    3 Avg:    4 Max:      57\n"


def _processes(monkeypatch, result=None, raises=None, which=None):
    """subprocess.run and shutil.which as the probe sees them; the command lines it ran."""
    ran = []

    def run(cmd, **kw):
        ran.append((cmd, kw))
        if raises is not None:
            raise raises
        return result

    monkeypatch.setattr(probe, "subprocess", SimpleNamespace(run=run, TimeoutExpired=subprocess.TimeoutExpired))
    monkeypatch.setattr(probe, "shutil", SimpleNamespace(which=lambda name: which))
    return ran


def test_cyclictest_is_run_pinned_at_the_priority_and_its_summary_read(monkeypatch):
    ran = _processes(monkeypatch, subprocess.CompletedProcess([], 0, CYCLICTEST_OUT, ""), which="/usr/bin/cyclictest")
    r = probe.measure_floor(3, 70, 2.4)
    ((cmd, kw),) = ran
    assert cmd == [
        "/usr/bin/cyclictest",
        "--mlockall",
        "--quiet",
        "--threads=1",
        "--affinity=3",
        "--priority=70",
        "--interval=1000",
        "--duration=2",
    ]
    assert kw["timeout"] == pytest.approx(32.4)  # bounded: a starved probe cannot hang rig doctor
    assert r == {
        "tool": "cyclictest (--mlockall --quiet --threads=1 --affinity=3 --priority=70 --interval=1000 --duration=2)",
        "sched_fifo": True,
        "samples": 5000,
        "late_min_us": 2.0,
        "late_mean_us": 4.0,
        "late_max_us": 57.0,
        "notes": [],
    }


def test_cyclictest_runs_at_least_a_second(monkeypatch):
    ran = _processes(monkeypatch, subprocess.CompletedProcess([], 0, CYCLICTEST_OUT, ""), which="/x/cyclictest")
    probe.measure_floor(0, 50, 0.2)
    assert ran[0][0][-1] == "--duration=1"


@pytest.mark.parametrize(
    ("status", "out", "err"), [(1, "", "unable to change scheduling policy"), (0, "no summary here", "")]
)
def test_a_cyclictest_that_failed_or_printed_no_summary_is_a_runtime_error_with_its_words(
    monkeypatch, status, out, err
):
    _processes(monkeypatch, subprocess.CompletedProcess([], status, out, err), which="/x/cyclictest")
    with pytest.raises(RuntimeError, match=rf"^cyclictest failed \(exit {status}\): {err or out}$"):
        probe.measure_floor(0, 50, 1.0)


def test_without_cyclictest_or_told_not_to_the_own_probe_runs_as_a_child_of_this_interpreter(monkeypatch):
    ran = _processes(monkeypatch, subprocess.CompletedProcess([], 0, '{"samples": 7}', ""), which="/x/cyclictest")
    assert probe.measure_floor(1, 50, 0.5, use_cyclictest=False) == {"samples": 7}
    ((cmd, kw),) = ran
    assert cmd == [sys.executable, "-m", "rig.tools.platform.probe", "1", "50", "0.5"]
    assert kw["timeout"] == pytest.approx(31.5)


def test_the_own_probe_that_failed_or_hung_is_said_as_such(monkeypatch):
    _processes(monkeypatch, subprocess.CompletedProcess([], 1, "", "Traceback ...\nOSError: no\n"))
    with pytest.raises(RuntimeError, match=r"^the probe failed \(exit 1\): Traceback \.\.\.\nOSError: no$"):
        probe.measure_floor(0, 50, 0.1)
    _processes(monkeypatch, raises=subprocess.TimeoutExpired("probe", 30))
    with pytest.raises(
        RuntimeError, match=r"the probe on CPU 2 did not finish \(a real-time task there starves it\?\)"
    ):
        probe.measure_floor(2, 50, 0.1)


def test_the_own_probe_notes_what_it_was_refused_and_reports_sorted_percentiles(monkeypatch):
    def refused(*a):
        raise PermissionError(1, "Operation not permitted")

    # this process is never pinned nor made real-time: both are refused, as for a user without CAP_SYS_NICE
    monkeypatch.setattr(
        probe,
        "os",
        SimpleNamespace(
            sched_setaffinity=refused, sched_setscheduler=refused, SCHED_FIFO=os.SCHED_FIFO, sched_param=os.sched_param
        ),
    )
    r = probe._own(0, 50, 0.02)
    assert r["sched_fifo"] is False and r["samples"] == 20
    assert r["notes"] == [
        "not pinned (Operation not permitted)",
        "SCHED_FIFO refused (Operation not permitted): measured at SCHED_OTHER",
    ]
    assert 0 <= r["late_p99_us"] <= r["late_p999_us"] <= r["late_max_us"] and r["late_mean_us"] <= r["late_max_us"]
    assert r["tool"].startswith("rig probe (Python")


@pytest.mark.system
def test_the_probe_as_a_process_prints_its_figures_as_json():
    cpu = min(os.sched_getaffinity(0))
    # priority 1 and 30 ms: wherever SCHED_FIFO is permitted the child takes it, and it yields at every sleep
    r = probe.measure_floor(cpu, 1, 0.03, use_cyclictest=False)
    assert r["samples"] == 30 and r["tool"].startswith("rig probe")
    assert isinstance(r["sched_fifo"], bool) and (r["sched_fifo"] or any("SCHED_FIFO refused" in n for n in r["notes"]))
