"""``rig doctor`` (rig/tools/platform/doctor.py): what it reports for a given platform — each fact's verdict line,
the CPU it would take and why, the latency floor or why it was not measured, and the verdict on a real plant. The
machine is built here: the host's facts, the CPU choice, SCHED_FIFO's answer and the probe are replaced, so nothing
depends on this machine's own answers."""

from __future__ import annotations

import json
import os

import pytest
from helpers import one_line, rig

from rig.core import host
from rig.tools.platform import doctor
from rig.tools.platform.doctor import diagnose, format_report

#: a probe's figures as cyclictest reports them
FLOOR = {
    "tool": "cyclictest (--mlockall --quiet --threads=1)",
    "sched_fifo": True,
    "samples": 5000,
    "late_min_us": 1.0,
    "late_mean_us": 3.0,
    "late_max_us": 42.0,
    "notes": [],
}


def fit_facts(cpu: int | None, **changes) -> dict:
    """The facts of a machine fit for the loop: PREEMPT_RT, bare metal, ``cpu`` isolated and quiet, RT throttling
    on, the limits raised."""
    facts = {
        "preemption": {
            "kernel": "6.12.0-rt",
            "version": "#1 SMP PREEMPT_RT",
            "model": "rt",
            "source": "PREEMPT_RT kernel",
            "rt": True,
            "preemptible": True,
        },
        "hypervisor": None,
        "online_cpus": "0-3",
        "isolated_cpus": "3",
        "nohz_full_cpus": "3",
        "irq_default_affinity": "1",
        "rt_throttling": {"runtime_us": 950000, "period_us": 1000000},
        "limits": {"memlock_bytes": {"soft": None, "hard": None}, "rtprio": {"soft": 95, "hard": 95}},
        "cap_sys_nice": False,
        "cap_ipc_lock": False,
        "cpu_dma_latency": True,
        "loop_cpu": cpu,
    }
    if cpu is not None:
        facts.update(
            {
                "loop_cpu_irqs": [],
                "loop_cpu_smt_siblings": [],
                "loop_cpu_governor": "performance",
                "loop_cpu_steal_since_boot": 0.0,
                "loop_cpu_isolated": True,
                "loop_cpu_nohz_full": True,
            }
        )
    facts.update(changes)
    return facts


@pytest.fixture
def machine(monkeypatch):
    """The machine doctor sees, set by the test: ``m.facts(cpu)``, ``m.choice`` (choose_loop_cpu's answer),
    ``m.competitors`` (on a station's CPU), ``m.fifo`` (SCHED_FIFO's answer), ``m.floor`` (the probe's figures, or
    an exception it raises); ``m.calls`` what was asked of it."""

    class Machine:
        facts = staticmethod(fit_facts)
        choice = (3, "isolated; nohz_full", [])
        competitors: list = []
        fifo = (True, "")
        floor: dict | Exception = FLOOR
        calls: list = []

    m = Machine()
    m.calls = []

    def measure_floor(cpu, priority, seconds, use_cyclictest):
        m.calls.append(("probe", cpu, priority, seconds, use_cyclictest))
        if isinstance(m.floor, Exception):
            raise m.floor
        return dict(m.floor)

    def choose(cands, prio, exclude):
        m.calls.append(("choose", prio, exclude))
        return m.choice

    def competitors(cpu, prio, exclude):
        m.calls.append(("competitors", cpu, prio, exclude))
        return m.competitors

    monkeypatch.setattr(host, "static_facts", lambda cpu: m.facts(cpu))
    monkeypatch.setattr(host, "fifo_permitted", lambda priority=50: m.fifo)
    monkeypatch.setattr(host, "default_cpus", lambda: {0, 1, 2, 3})
    monkeypatch.setattr(host, "rt_competitors", competitors)
    monkeypatch.setattr(host, "cpu_times", lambda: {c: (1000, 0) for c in range(4)})
    monkeypatch.setattr(host, "steal_fraction", lambda before, after, cpu: 0.0)
    monkeypatch.setattr(doctor, "choose_loop_cpu", choose)
    monkeypatch.setattr(doctor, "measure_floor", measure_floor)
    return m


def _lines(report: dict) -> dict[str, tuple[str, str]]:
    """The report's fact lines by name: (verdict, text)."""
    return {k: (v, text) for v, k, text in doctor._lines(report)}


def test_a_fit_machine_is_ok_on_every_line_and_may_run_a_real_plant(machine):
    r = diagnose(probe_s=2.0)
    assert (r["loop_cpu"], r["loop_cpu_why"], r["priority"]) == (3, "isolated; nohz_full", 50)
    assert r["refusals"] == [] and r["warnings"] == []
    assert machine.calls == [("choose", 50, {os.getpid()}), ("probe", 3, 50, 2.0, True)]
    lines = _lines(r)
    assert {k: v for k, (v, _) in lines.items() if v != "ok"} == {}
    assert list(lines) == [
        "kernel",
        "hypervisor",
        "isolation",
        "loop CPU",
        "CPU 3 IRQs",
        "SMT siblings",
        "governor",
        "steal time",
        "RT throttling",
        "memlock",
        "rtprio",
        "cpu_dma_latency",
        "floor",
    ]
    assert lines["kernel"][1] == "6.12.0-rt; preemption rt (from PREEMPT_RT kernel); PREEMPT_RT"
    assert lines["loop CPU"][1] == "CPU 3 (isolated; nohz_full), priority 50"
    assert lines["floor"][1] == "max 42 µs, mean 3 µs over 5000 wake-ups on CPU 3 at FIFO 50 (cyclictest; steal 0.00 %)"
    text = format_report(r).splitlines()
    assert text[0] == "rig doctor: this machine for the 1 kHz real-time loop"
    assert text[1] == "  ok    kernel          6.12.0-rt; preemption rt (from PREEMPT_RT kernel); PREEMPT_RT"
    assert text[-1] == "verdict: a real plant may run here"


def test_an_unfit_machine_is_named_fact_by_fact_and_a_real_plant_is_refused(machine):
    machine.facts = lambda cpu: fit_facts(
        cpu,
        preemption={
            "kernel": "6.1.0",
            "version": "#1 SMP PREEMPT_DYNAMIC",
            "model": "voluntary",
            "source": "/sys/kernel/debug/sched/preempt",
            "rt": False,
            "preemptible": False,
        },
        hypervisor="KVM",
        isolated_cpus="",
        nohz_full_cpus="",
        loop_cpu_isolated=False,
        loop_cpu_nohz_full=False,
        loop_cpu_irqs=[
            {"irq": 24, "name": "PCI-MSI 512000-edge ahci", "affinity": "3", "count": 90},
            {"irq": 30, "name": "", "affinity": "3", "count": 0},
        ],
        loop_cpu_smt_siblings=[7],
        loop_cpu_governor="powersave",
        loop_cpu_steal_since_boot=0.0123,
        rt_throttling={"runtime_us": -1, "period_us": 1000000},
        limits={"memlock_bytes": {"soft": 65536, "hard": 65536}, "rtprio": {"soft": 0, "hard": 0}},
        cpu_dma_latency=False,
    )
    machine.fifo = (False, "Operation not permitted")
    machine.floor = {**FLOOR, "late_max_us": 250.0}
    r = diagnose(probe_s=1.0)
    lines = _lines(r)
    assert lines["kernel"] == (
        "bad",
        "6.1.0; preemption voluntary (from /sys/kernel/debug/sched/preempt); not PREEMPT_RT, not preemptible",
    )
    assert lines["hypervisor"] == ("warn", "KVM")
    assert lines["isolation"] == ("warn", "isolcpus none, nohz_full none")
    assert lines["CPU 3 IRQs"] == ("warn", "2: 24 ahci (90), 30  (0)")
    assert lines["SMT siblings"] == ("warn", "7") and lines["governor"] == ("warn", "powersave")
    assert lines["steal time"] == ("warn", "1.23 % of CPU 3 since boot")
    assert lines["RT throttling"] == ("warn", "-1 of 1000000 µs (off: a spinning RT task never yields)")
    assert lines["memlock"] == ("warn", "64 KiB, CAP_IPC_LOCK False")
    assert lines["rtprio"] == ("bad", "limit 0, CAP_SYS_NICE False")
    assert lines["cpu_dma_latency"] == ("warn", "absent")
    assert lines["floor"][0] == "warn"  # beyond 100 µs
    verdict = format_report(r).splitlines()[-1]
    assert verdict.startswith(
        "verdict: a real plant is refused here (--allow-unfit-platform overrides): SCHED_FIFO 50 "
        "is refused (Operation not permitted; "
    )
    assert "; the kernel is not preemptible (preemption model voluntary" in verdict


def test_warnings_alone_let_a_real_plant_run_and_are_counted(machine):
    machine.facts = lambda cpu: fit_facts(cpu, hypervisor="KVM", loop_cpu_governor="ondemand")
    r = diagnose(probe_s=0)
    assert len(r["warnings"]) == 2 and r["refusals"] == []
    assert format_report(r).splitlines()[-1] == "verdict: a real plant may run here (2 warnings)"


def test_no_cpu_free_of_real_time_tasks_is_bad_and_the_probe_is_not_run_there(machine):
    spinner = {"pid": 77, "tid": 77, "comm": "spin", "policy": "SCHED_FIFO", "priority": 60, "cpus": {0, 1, 2, 3}}
    machine.choice = (None, "every allowed CPU may run a real-time task at this priority or above", [spinner])
    r = diagnose(probe_s=5.0)
    assert r["floor"] == {"error": "not measured: no CPU is free of real-time tasks at this priority"}
    assert not [c for c in machine.calls if c[0] == "probe"]  # at FIFO behind a spinner it would never run
    lines = _lines(r)
    assert lines["loop CPU"] == ("bad", "every allowed CPU may run a real-time task at this priority or above")
    assert lines["competitors"] == ("bad", "pid 77 spin SCHED_FIFO 60 on CPU 0-3")
    assert lines["floor"] == ("bad", "not measured: no CPU is free of real-time tasks at this priority")
    assert not any(k.endswith(" IRQs") or k in ("governor", "steal time") for k in lines)  # no CPU: no CPU facts


def test_a_stations_cpu_and_priority_are_used_as_named(machine):
    r = diagnose(cpu=2, priority=70, probe_s=0.5, use_cyclictest=False)
    assert (r["loop_cpu"], r["loop_cpu_why"], r["priority"]) == (2, "named by the station", 70)
    assert machine.calls == [("competitors", 2, 70, {os.getpid()}), ("probe", 2, 70, 0.5, False)]
    assert _lines(r)["loop CPU"] == ("ok", "CPU 2 (named by the station), priority 70")
    # a real-time task that may run on the station's CPU at that priority: no probe there
    machine.competitors = [{"pid": 9, "tid": 9, "comm": "irq/9", "policy": "SCHED_FIFO", "priority": 80, "cpus": {2}}]
    machine.calls.clear()
    r = diagnose(cpu=2, priority=70, probe_s=0.5)
    assert "error" in r["floor"] and not [c for c in machine.calls if c[0] == "probe"]


def test_a_probe_that_cannot_run_is_reported_never_raised(machine):
    machine.floor = RuntimeError("the probe failed (exit 1): boom")
    r = diagnose(probe_s=1.0)
    assert r["floor"] == {"error": "the probe failed (exit 1): boom", "steal_during_probe": 0.0}
    assert _lines(r)["floor"] == ("bad", "the probe failed (exit 1): boom")


def test_no_probe_no_floor_line(machine):
    r = diagnose(probe_s=0)
    assert r["floor"] is None and "floor" not in _lines(r)
    assert not [c for c in machine.calls if c[0] == "probe"]


def test_the_own_probes_floor_names_its_percentiles_its_notes_and_the_steal_during_it(machine, monkeypatch):
    machine.floor = {
        "tool": "rig probe (Python, clock_nanosleep to absolute 1 ms deadlines)",
        "sched_fifo": False,
        "samples": 1000,
        "late_max_us": 80.5,
        "late_p99_us": 20.0,
        "late_p999_us": 60.0,
        "late_mean_us": 5.5,
        "notes": ["SCHED_FIFO refused (Operation not permitted): measured at SCHED_OTHER"],
    }
    monkeypatch.setattr(host, "steal_fraction", lambda before, after, cpu: 0.015)
    r = diagnose(probe_s=1.0, use_cyclictest=False)
    assert r["floor"]["steal_during_probe"] == 0.015
    assert _lines(r)["floor"] == (
        "ok",
        "max 80.5 µs, p99 20 µs, p999 60 µs, mean 5.5 µs over 1000 wake-ups on CPU 3 "
        "at FIFO 50 (rig probe; steal 1.50 %); SCHED_FIFO refused (Operation not "
        "permitted): measured at SCHED_OTHER",
    )


def test_rig_doctor_prints_the_report_or_its_json(machine):
    r = rig("doctor", "--probe-s", "0")
    assert r.returncode == 0, r.stderr
    assert r.stdout == format_report(diagnose(probe_s=0)) + "\n"
    r = rig("doctor", "--probe-s", "1.5", "--json", "--no-cyclictest")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["floor"]["late_max_us"] == 42.0 and report["loop_cpu"] == 3 and report["facts"]["hypervisor"] is None
    assert ("probe", 3, 50, 1.5, False) in machine.calls


def test_rig_doctor_takes_a_stations_scheduling_and_refuses_a_cpu_it_may_not_use(machine, tmp_path):
    st = tmp_path / "st.yaml"
    cpu = min(host.allowed_cpus())  # this process's own: a station may name it
    st.write_text(f"schema_version: 1\nname: st\nbackend: {{name: sim}}\nscheduling: {{cpu: {cpu}, priority: 60}}\n")
    r = rig("doctor", "--station", st, "--probe-s", "0", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert (d["loop_cpu"], d["loop_cpu_why"], d["priority"]) == (cpu, "named by the station", 60)
    st.write_text("schema_version: 1\nname: st\nbackend: {name: sim}\nscheduling: {cpu: 4000}\n")
    assert "scheduling.cpu: expected one of " in one_line(rig("doctor", "--station", st, "--probe-s", "0"), 2)
