"""``rig doctor``: what this machine offers the 1 kHz loop, each fact with a verdict (ok, warn, bad), and the
measured latency floor at the loop's priority on the CPU a run would take."""

from __future__ import annotations

import os
from typing import Any

from rig.core import host
from rig.run.cpus import DEFAULT_PRIORITY, choose_loop_cpu
from rig.tools.platform.probe import measure_floor


def diagnose(cpu: int | None = None, priority: int | None = None, probe_s: float = 5.0,
             use_cyclictest: bool = True) -> dict[str, Any]:  # fmt: skip
    """The facts (:func:`rig.core.host.static_facts`) of the CPU a real-time run would take (``cpu``: a station's),
    the refusals and warnings a real plant's run would meet, and the latency floor over ``probe_s`` seconds (0: not
    measured). Never raises: a probe that cannot run is reported as such."""
    prio = priority or DEFAULT_PRIORITY
    competitors: list[dict[str, Any]] = []
    if cpu is None:
        cpu, why, competitors = choose_loop_cpu(host.default_cpus(), prio, {os.getpid()})
    else:
        why = "named by the station"
        competitors = host.rt_competitors(cpu, prio, {os.getpid()})
    facts = host.static_facts(cpu)
    refusals, warnings = host.assess(facts, prio)
    report: dict[str, Any] = {"facts": facts, "loop_cpu": cpu, "loop_cpu_why": why, "priority": prio,
                              "competitors": competitors, "refusals": refusals, "warnings": warnings}  # fmt: skip
    floor: dict[str, Any] | None = None
    # the probe at FIFO on a CPU where another real-time task spins would never run: only on a free one
    if probe_s > 0 and cpu is not None and not any(cpu in c["cpus"] for c in competitors):
        before = host.cpu_times()
        try:
            floor = measure_floor(cpu, prio, probe_s, use_cyclictest)
        except (RuntimeError, OSError, ValueError) as e:
            floor = {"error": str(e)}
        floor["steal_during_probe"] = host.steal_fraction(before, host.cpu_times(), cpu)
    elif probe_s > 0:
        floor = {"error": "not measured: no CPU is free of real-time tasks at this priority"}
    report["floor"] = floor
    return report


def _lines(r: dict[str, Any]) -> list[tuple[str, str, str]]:
    f = r["facts"]
    pre = f["preemption"]
    cpu = r["loop_cpu"]
    out = [
        ("bad" if not pre["preemptible"] else "ok", "kernel",
         f"{pre['kernel']}; preemption {pre['model'] or 'unknown'} (from {pre['source']})"
         + ("; PREEMPT_RT" if pre["rt"] else "; not PREEMPT_RT" + ("" if pre["preemptible"] else ", not preemptible"))),
        ("warn" if f["hypervisor"] else "ok", "hypervisor", f["hypervisor"] or "none (bare metal)"),
        ("ok" if f["isolated_cpus"] else "warn", "isolation",
         f"isolcpus {f['isolated_cpus'] or 'none'}, nohz_full {f['nohz_full_cpus'] or 'none'}"),
        ("ok" if cpu is not None else "bad", "loop CPU",
         f"CPU {cpu} ({r['loop_cpu_why']}), priority {r['priority']}" if cpu is not None else r["loop_cpu_why"]),
    ]  # fmt: skip
    if r["competitors"]:
        out.append(("bad", "competitors", "; ".join(
            f"pid {c['pid']} {c['comm']} {c['policy']} {c['priority']} on CPU {host.format_cpu_list(c['cpus'])}"
            for c in r["competitors"][:5])))  # fmt: skip
    if cpu is not None:
        irqs = f["loop_cpu_irqs"]
        out.append(("warn" if irqs else "ok", f"CPU {cpu} IRQs", (f"{len(irqs)}: " + ", ".join(
            f"{i['irq']} {i['name'].split()[-1] if i['name'] else ''} ({i['count']})" for i in irqs)) if irqs else
            "none routed to it"))  # fmt: skip
        sib = f["loop_cpu_smt_siblings"]
        out.append(("warn" if sib else "ok", "SMT siblings", host.format_cpu_list(sib) or "none"))
        gov = f["loop_cpu_governor"]
        out.append(("ok" if gov in (None, "performance") else "warn", "governor", gov or "no cpufreq"))
        steal = f["loop_cpu_steal_since_boot"]
        out.append(("warn" if steal else "ok", "steal time", f"{(steal or 0) * 100:.2f} % of CPU {cpu} since boot"))
    thr = f["rt_throttling"]
    off = thr["runtime_us"] in (-1, None) or thr["runtime_us"] >= (thr["period_us"] or 0)
    out.append(("warn" if off else "ok", "RT throttling",
                f"{thr['runtime_us']} of {thr['period_us']} µs" + (" (off: a spinning RT task never yields)" if off
                                                                    else "")))  # fmt: skip
    lim = f["limits"]
    mem = lim["memlock_bytes"]["soft"]
    out.append(
        (
            "ok" if mem is None or f["cap_ipc_lock"] else "warn",
            "memlock",
            ("unlimited" if mem is None else f"{mem // 1024} KiB") + f", CAP_IPC_LOCK {f['cap_ipc_lock']}",
        )
    )
    out.append(("ok" if f["cap_sys_nice"] or (lim["rtprio"]["soft"] or 0) >= r["priority"] else "bad", "rtprio",
                f"limit {lim['rtprio']['soft']}, CAP_SYS_NICE {f['cap_sys_nice']}"))  # fmt: skip
    out.append(("ok" if f["cpu_dma_latency"] else "warn", "cpu_dma_latency",
                "present" if f["cpu_dma_latency"] else "absent"))  # fmt: skip
    fl = r["floor"]
    if fl is not None:
        if "error" in fl:
            out.append(("bad", "floor", fl["error"]))
        else:
            extra = "".join(f", {k.removeprefix('late_').removesuffix('_us')} {fl[k]:g} µs" for k in
                            ("late_p99_us", "late_p999_us", "late_mean_us") if k in fl)  # fmt: skip
            steal = fl.get("steal_during_probe")
            out.append(("warn" if fl["late_max_us"] > 100 else "ok", "floor",
                        f"max {fl['late_max_us']:g} µs{extra} over {fl['samples']} wake-ups on CPU {cpu} at FIFO "
                        f"{r['priority']} ({fl['tool'].split(' (')[0]}"
                        + (f"; steal {steal * 100:.2f} %" if steal is not None else "") + ")"
                        + ("".join(f"; {n}" for n in fl.get("notes", [])))))  # fmt: skip
    return out


def format_report(r: dict[str, Any]) -> str:
    """The report as lines: one per fact, its verdict first; then what a real plant's run would do."""
    rows = [f"  {v:<4}  {k:<15} {text}" for v, k, text in _lines(r)]
    if r["refusals"]:
        verdict = "a real plant is refused here (--allow-unfit-platform overrides): " + "; ".join(r["refusals"])
    else:
        verdict = "a real plant may run here" + (f" ({len(r['warnings'])} warnings)" if r["warnings"] else "")
    return "\n".join(["rig doctor: this machine for the 1 kHz real-time loop", *rows, f"verdict: {verdict}"])
