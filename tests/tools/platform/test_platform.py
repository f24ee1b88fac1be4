"""The platform a real-time run stands on (issue 26, items 2 and 3): ``rig doctor``, the record's ``platform``
section, a real plant refused where SCHED_FIFO is refused or the kernel is not preemptible, and an OS set-up that
cannot starve itself — under an outside ``chrt``/``taskset``, and beside another FIFO task on the last CPU.

Timing figures are printed by ``rig doctor``, never asserted here. The reproductions need root (SCHED_FIFO) and two
CPUs; every spinner a test starts is bounded and killed in a finally.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys

import pytest
from helpers import RT_MARGIN_ARGS, rig_env

import rig.tools.platform as platform_package
from rig.cli import main
from rig.core import host
from rig.run import cpus

SHORT = ["--set", "duration_s=1.5", "--set", "metrics.window_s=1", *RT_MARGIN_ARGS, "--rerun", "off", "--quiet"]
LAST = max(os.sched_getaffinity(0))


def _needs_fifo_and_two_cpus():
    if shutil.which("chrt") is None or shutil.which("taskset") is None:
        pytest.skip("chrt/taskset (util-linux) not installed")
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two CPUs: the loop's and the others'")
    ok, why = host.fifo_permitted(50)
    if not ok:
        pytest.skip(f"SCHED_FIFO refused here ({why})")


def _rescue(pid: int) -> None:
    """A run that went wrong may leave real-time tasks behind: back to SCHED_OTHER first (a starved FIFO task
    cannot even die), then killed."""
    for p in [pid, *cpus.descendants(pid)]:
        for tid in cpus._threads(p):
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
    try:
        os.killpg(pid, signal.SIGKILL)
    except OSError:
        pass


def _run(argv: list, timeout_s: float = 240) -> tuple[int, str]:
    """``argv`` ("RIG": the console script) in its own session; (status, stdout and stderr). Rescued if it hangs."""
    from helpers import RIG, rig_env

    proc = subprocess.Popen([str(RIG) if a == "RIG" else str(a) for a in argv], env=rig_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _rescue(proc.pid)
        out, _ = proc.communicate()
        return -1, out
    finally:
        if proc.poll() is None:
            _rescue(proc.pid)
    return proc.returncode, out


@pytest.mark.system(serial=True)
def test_under_an_outside_chrt_and_taskset_only_the_loop_is_realtime(tmp_path, short_file):
    """(a) ``chrt -f 50 taskset -c LAST rig run … --realtime``: the journal, readout and resource-tracker children
    inherited FIFO 50 and the loop's CPU (3 of 3 runs ERROR; one teardown spun for 23 minutes)."""
    _needs_fifo_and_two_cpus()
    out_dir = tmp_path / "r"
    status, out = _run(["chrt", "-f", "50", "taskset", "-c", LAST, "RIG", "run", short_file, "--realtime", *SHORT,
                        "--out", out_dir])  # fmt: skip
    assert status == 0, out
    rs = json.loads((out_dir / "record.json").read_text())["realtime_settings"]
    assert rs["outside"] == {"policy": "SCHED_FIFO", "priority": 50, "cpus": str(LAST), "rt": True, "pinned": True}
    assert rs["affinity_cpu"] == LAST and rs["priority"] == 50 and rs["sched_fifo"]
    assert rs["others"], "the run's other threads and children are listed"
    for t in rs["others"]:  # every other thread and child: ordinary, and off the loop's CPU
        assert t["policy"] == "SCHED_OTHER" and LAST not in host.parse_cpu_list(t["cpus"]), t


@pytest.mark.system(serial=True)
def test_a_fifo_spinner_on_the_last_cpu_does_not_capture_the_run(tmp_path, short_file):
    """(b) ``chrt -f 50 taskset -c LAST sh -c 'while :; do :; done'`` beside an ordinary --realtime run: the loop took
    FIFO 50 on that CPU and never ran again (not even SIGKILL ended it) until the spinner ended."""
    _needs_fifo_and_two_cpus()
    spin = "import time\nend = time.monotonic() + 120\nwhile time.monotonic() < end: pass"  # bounded by itself
    spinner = subprocess.Popen(["chrt", "-f", "50", "taskset", "-c", str(LAST), sys.executable, "-c", spin])
    try:
        out_dir = tmp_path / "r"
        status, out = _run(["RIG", "run", short_file, "--realtime", *SHORT, "--out", out_dir])
        assert spinner.poll() is None, "the spinner was still spinning when the run ended"
        assert status == 0, out
        rs = json.loads((out_dir / "record.json").read_text())["realtime_settings"]
        assert rs["affinity_cpu"] != LAST, rs
        assert spinner.pid in [c["pid"] for c in rs["competitors"]], rs["competitors"]
    finally:
        spinner.kill()
        spinner.wait()


@pytest.mark.system(serial=True)
def test_every_realtime_run_records_the_platform_and_the_loop_threads_faults(tmp_path, short_file, capsys):
    status = main(["run", str(short_file), "--realtime", *SHORT, "--out", str(tmp_path / "r")])
    assert status == 0, capsys.readouterr()
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    plat = rec["platform"]
    for key in ("preemption", "hypervisor", "isolated_cpus", "nohz_full_cpus", "loop_cpu_irqs", "rt_throttling",
                "loop_cpu_governor", "loop_cpu_smt_siblings", "limits", "cap_sys_nice", "cpu_dma_latency"):  # fmt: skip
        assert key in plat, key
    assert "floor" not in json.dumps(plat), "the latency probe is rig doctor's, never a run's"
    thread = rec["realtime_settings"]["loop_thread"]
    assert set(thread) == {"minor_page_faults", "major_page_faults", "involuntary_context_switches",
                           "voluntary_context_switches"}  # fmt: skip
    assert cpus.LOOP_CPU_ENV not in os.environ  # given back to an in-process caller


@pytest.mark.system(serial=True)
def test_a_lockstep_run_has_no_platform_section(tmp_path, short_file, capsys):
    assert main(["run", str(short_file), "--rerun", "off", "--out", str(tmp_path / "r")]) == 0
    assert "platform" not in json.loads((tmp_path / "r" / "record.json").read_text())


@pytest.mark.system(serial=True)
def test_doctor_names_the_kernel_the_hypervisor_the_loop_cpus_irqs_and_the_floor(capsys):
    assert main(["doctor", "--probe-s", "0.3", "--no-cyclictest"]) == 0
    out = capsys.readouterr().out
    facts = host.static_facts(None)
    pre = facts["preemption"]
    assert f"preemption {pre['model'] or 'unknown'}" in out and ("not preemptible" in out) == (not pre["preemptible"])
    assert "hypervisor" in out and (facts["hypervisor"] or "none (bare metal)") in out
    assert " IRQs " in out and "floor" in out and "verdict:" in out
    assert main(["doctor", "--probe-s", "0", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["floor"] is None and "facts" in report


@pytest.mark.system(serial=True)
def test_doctor_bad_probe_length_is_one_line_exit_2(capsys):
    assert main(["doctor", "--probe-s", "100"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--probe-s: expected seconds in 0..60, got 100" in err


def _real_station(tmp_path, text: str = ""):
    p = tmp_path / "real.yaml"
    p.write_text(f"schema_version: 1\nname: real\nsimulated_plant: false\nbackend: {{interface: virtual, channel: "
                 f"plat-{os.getpid()}, emulator: true}}\n{text}")  # fmt: skip
    return p


@pytest.mark.system(serial=True)
def test_a_real_plant_is_refused_where_sched_fifo_is_refused_naming_the_flag(tmp_path, short_file):
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to drop CAP_SYS_NICE")
    st = _real_station(tmp_path)
    status, out = _run(["setpriv", "--bounding-set", "-sys_nice", "RIG", "run", short_file, "--station", st,
                        "--realtime", "--yes", *SHORT, "--out", tmp_path / "r"])  # fmt: skip
    assert status == 2, out
    line = out.strip()
    assert len(line.splitlines()) == 1 and "SCHED_FIFO 50 is refused" in line and "--allow-unfit-platform" in line
    assert not (tmp_path / "r").exists()


@pytest.mark.system(serial=True)
def test_a_real_plant_on_a_kernel_that_is_not_preemptible_needs_the_flag(tmp_path, short_file, capsys, monkeypatch):
    monkeypatch.setattr(host, "fifo_permitted", lambda priority=50: (True, ""))
    monkeypatch.setattr(host, "preemption", lambda: {"kernel": "k", "version": "v", "model": "voluntary",
                                                     "source": "test", "rt": False, "preemptible": False})  # fmt: skip
    st = _real_station(tmp_path)
    argv = ["run", str(short_file), "--station", str(st), "--realtime", "--yes", *SHORT]
    assert main([*argv, "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "the kernel is not preemptible (preemption model voluntary" in err
    assert "--allow-unfit-platform runs it anyway" in err and not (tmp_path / "no").exists()
    status = main([*argv, "--allow-unfit-platform", "--out", str(tmp_path / "yes")])
    err = capsys.readouterr().err
    assert status in (0, 3), err  # ran (a loaded machine may stall the loop: a bench error, not a verdict)
    assert "rig: platform: the kernel is not preemptible" in err and "(--allow-unfit-platform)" in err


@pytest.mark.system(serial=True)
@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("scheduling: {priority: 99}", "scheduling.priority"),
        ("scheduling: {policy: deadline}", "scheduling.policy"),
        ("scheduling: {cpu: 4000}", "scheduling.cpu: expected one of the CPUs this process may use"),
    ],
)
def test_a_stations_bad_scheduling_is_one_line_exit_2(tmp_path, short_file, capsys, text, words):
    st = tmp_path / "st.yaml"
    st.write_text(f"schema_version: 1\nname: st\nbackend: {{name: sim}}\n{text}\n")
    assert main(["run", str(short_file), "--station", str(st), "--realtime", *SHORT, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err


@pytest.mark.system(serial=True)
def test_a_station_names_the_loops_cpu_priority_and_policy(tmp_path, short_file, capsys):
    ok, why = host.fifo_permitted(40)
    if not ok:
        pytest.skip(f"SCHED_RR refused here ({why})")
    st = tmp_path / "st.yaml"
    st.write_text("schema_version: 1\nname: st\nbackend: {name: sim}\nscheduling: {cpu: 0, priority: 40, policy: rr}\n")
    before = os.sched_getaffinity(0)
    assert main(["run", str(short_file), "--station", str(st), "--realtime", *SHORT, "--out", str(tmp_path / "r")]) == 0
    rs = json.loads((tmp_path / "r" / "record.json").read_text())["realtime_settings"]
    if rs["competitors"]:
        pytest.skip("another real-time task holds CPU 0 at priority 40 or above")
    assert (rs["affinity_cpu"], rs["priority"], rs["policy"]) == (0, 40, "SCHED_RR")
    assert os.sched_getaffinity(0) == before and cpus.LOOP_CPU_ENV not in os.environ  # given back in-process


@pytest.mark.system(serial=True)
def test_a_helper_started_from_the_pinned_loop_thread_leaves_its_cpu_and_priority():
    """keep_off_loop_cpu computed from the child's inherited affinity — {loop CPU} from a pinned parent — and so
    did nothing; and it kept an inherited real-time policy."""
    _needs_fifo_and_two_cpus()
    code = ("import os; from rig.run.children import keep_off_loop_cpu; keep_off_loop_cpu(); "
            "print(sorted(os.sched_getaffinity(0)), os.sched_getscheduler(0))")  # fmt: skip
    r = subprocess.run(["chrt", "-f", "10", "taskset", "-c", str(LAST), sys.executable, "-c", code], text=True,
                       capture_output=True, timeout=120, env={**os.environ, cpus.LOOP_CPU_ENV: str(LAST)})  # fmt: skip
    cpus_left, policy = r.stdout.rsplit("]", 1)
    assert LAST not in json.loads(cpus_left + "]") and int(policy) == os.SCHED_OTHER, r.stdout + r.stderr


@pytest.mark.system
def test_the_package_brings_nothing_into_the_probe_process(tmp_path):
    """The latency probe runs as ``python -m rig.tools.platform.probe`` at SCHED_FIFO: its process imports the
    package (rig/tools/platform/__init__.py) first, which must bring in nothing — not the doctor, not the host's
    facts, not numpy — before it measures."""
    code = "import json, sys, rig.tools.platform as p; print(json.dumps([p.__file__, sorted(sys.modules)]))"
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=rig_env(), capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    package_file, modules = json.loads(r.stdout)
    assert package_file == platform_package.__file__  # the package this process imports
    assert not {"rig.tools.platform.doctor", "rig.tools.platform.probe", "rig.core.host", "numpy"} & set(modules)
