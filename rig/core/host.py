"""What this machine offers a real-time loop, read from /proc and /sys (Linux; elsewhere most facts are None).

Every function here is cheap (file reads, no waiting) and never raises: a fact the machine does not show is None.
The latency probe, which takes seconds, lives in ``rig.tools.platform`` (``rig doctor``); a run records only these
static facts (:func:`static_facts`), in its record's ``platform`` section.
"""

from __future__ import annotations

import contextlib
import gzip
import os
import platform
import resource
import threading
from pathlib import Path
from typing import Any

SYS_CPU = Path("/sys/devices/system/cpu")
#: kernel thread (task flags, /proc/<pid>/stat field 9)
PF_KTHREAD = 0x00200000
#: capability bits in /proc/<pid>/status CapEff
CAP_IPC_LOCK = 14
CAP_SYS_NICE = 23
#: the preemption models a real-time task is preempted into at once, whatever the kernel is doing
PREEMPTIBLE_MODELS = ("full", "lazy", "rt")
POLICY_NAMES = {
    0: "SCHED_OTHER", 1: "SCHED_FIFO", 2: "SCHED_RR", 3: "SCHED_BATCH", 5: "SCHED_IDLE", 6: "SCHED_DEADLINE"
}  # fmt: skip
RT_POLICIES = (1, 2, 6)


def _read(path: str | Path) -> str | None:
    try:
        return Path(path).read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None


def parse_cpu_list(text: str | None) -> set[int]:
    """``"0-3,5"`` as {0, 1, 2, 3, 5}; empty or unreadable text is the empty set."""
    cpus: set[int] = set()
    for part in (text or "").replace("\n", ",").split(","):
        part = part.strip()
        if not part:
            continue
        try:
            lo, _, hi = part.partition("-")
            cpus.update(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            continue
    return cpus


def format_cpu_list(cpus: set[int] | list[int]) -> str:
    """{0, 1, 2, 5} as ``"0-2,5"``."""
    out: list[tuple[int, int]] = []
    for c in sorted(cpus):
        if out and c == out[-1][1] + 1:
            out[-1] = (out[-1][0], c)
        else:
            out.append((c, c))
    return ",".join(f"{a}" if a == b else f"{a}-{b}" for a, b in out)


def online_cpus() -> set[int]:
    return parse_cpu_list(_read(SYS_CPU / "online")) or set(range(os.cpu_count() or 1))


def isolated_cpus() -> set[int]:
    """The CPUs ``isolcpus=`` took out of the scheduler's balancing."""
    return parse_cpu_list(_read(SYS_CPU / "isolated"))


def nohz_full_cpus() -> set[int]:
    return parse_cpu_list(_read(SYS_CPU / "nohz_full"))


def allowed_cpus() -> set[int]:
    """The CPUs this process may be pinned to: its cgroup's cpuset (v2), else every online CPU."""
    cg = _read("/proc/self/cgroup") or ""
    for line in cg.splitlines():
        if line.startswith("0::"):
            eff = parse_cpu_list(_read(f"/sys/fs/cgroup{line[3:].rstrip('/')}/cpuset.cpus.effective"))
            if eff:
                return eff & online_cpus() or eff
    return online_cpus()


def default_cpus() -> set[int]:
    """Where a process started normally may run: the allowed CPUs less the isolated ones (isolcpus takes them out of
    every process's affinity at boot)."""
    allowed = allowed_cpus()
    return (allowed - isolated_cpus()) or allowed


def kernel_config() -> dict[str, str]:
    """The running kernel's build configuration (/proc/config.gz or /boot/config-RELEASE), CONFIG_ lines only."""
    text = None
    with contextlib.suppress(OSError, EOFError):
        text = gzip.decompress(Path("/proc/config.gz").read_bytes()).decode(errors="replace")
    if text is None:
        text = _read(f"/boot/config-{platform.release()}")
    out: dict[str, str] = {}
    for line in (text or "").splitlines():
        if line.startswith("CONFIG_PREEMPT") or line.startswith("CONFIG_NO_HZ") or line.startswith("CONFIG_HZ="):
            k, _, v = line.partition("=")
            out[k] = v
    return out


def preemption() -> dict[str, Any]:
    """The kernel's preemption model: ``model`` (none, voluntary, full, lazy, rt or None), where it was read
    (``source``), ``rt`` (a PREEMPT_RT kernel) and ``preemptible`` (a real-time task preempts the kernel at once)."""
    version = platform.version()
    rt = _read("/sys/kernel/realtime") == "1" or "PREEMPT_RT" in version
    model: str | None = None
    source = ""
    if rt:
        model, source = "rt", "PREEMPT_RT kernel"
    else:
        debug = _read("/sys/kernel/debug/sched/preempt")  # e.g. "none voluntary (full) lazy"
        if debug and "(" in debug:
            model, source = debug.split("(", 1)[1].split(")", 1)[0], "/sys/kernel/debug/sched/preempt"
    if model is None and "PREEMPT_DYNAMIC" in version:
        for word in (_read("/proc/cmdline") or "").split():
            if word.startswith("preempt="):
                model, source = word.split("=", 1)[1], f"kernel command line {word} (PREEMPT_DYNAMIC)"
    if model is None:
        cfg = kernel_config()
        for key, name in (("CONFIG_PREEMPT_RT", "rt"), ("CONFIG_PREEMPT_LAZY", "lazy"), ("CONFIG_PREEMPT", "full"),
                          ("CONFIG_PREEMPT_VOLUNTARY", "voluntary"), ("CONFIG_PREEMPT_NONE", "none")):  # fmt: skip
            if cfg.get(key) == "y":
                model, source = name, f"kernel config {key}=y" + (" (PREEMPT_DYNAMIC default)" if
                                                                  "PREEMPT_DYNAMIC" in version else "")  # fmt: skip
                break
    if model is None and " PREEMPT " in f" {version} ":
        model, source = "full", "uname -v"
    return {
        "kernel": platform.release(),
        "version": version,
        "model": model,
        "source": source or "unknown",
        "rt": rt,
        "preemptible": model in PREEMPTIBLE_MODELS,
    }


def hypervisor() -> str | None:
    """The hypervisor this machine is a guest of (a name, or "unknown"), None on bare metal."""
    xen = _read("/sys/hypervisor/type")
    if xen:
        return xen
    flags = ""
    for line in (_read("/proc/cpuinfo") or "").splitlines():
        if line.startswith("flags"):
            flags = line
            break
    if " hypervisor" not in flags:
        return None
    vendor = " ".join(filter(None, (_read("/sys/class/dmi/id/sys_vendor"), _read("/sys/class/dmi/id/product_name"))))
    return vendor or "unknown (the CPU's hypervisor flag is set)"


def cpu_times() -> dict[int, tuple[int, int]]:
    """Per CPU, (all jiffies, steal jiffies) since boot (/proc/stat)."""
    out: dict[int, tuple[int, int]] = {}
    for line in (_read("/proc/stat") or "").splitlines():
        if line.startswith("cpu") and line[3:4].isdigit():
            name, *vals = line.split()
            nums = [int(v) for v in vals[:8]]
            out[int(name[3:])] = (sum(nums), nums[7] if len(nums) > 7 else 0)
    return out


def steal_fraction(before: dict[int, tuple[int, int]], after: dict[int, tuple[int, int]], cpu: int) -> float | None:
    """The share of ``cpu``'s time the hypervisor gave to others between two :func:`cpu_times` (0..1)."""
    if cpu not in before or cpu not in after:
        return None
    total = after[cpu][0] - before[cpu][0]
    return (after[cpu][1] - before[cpu][1]) / total if total > 0 else 0.0


def irqs_on(cpu: int) -> list[dict[str, Any]]:
    """The device interrupts that may be delivered to ``cpu`` (effective affinity, else smp_affinity_list), with
    their count on it since boot."""
    lines = (_read("/proc/interrupts") or "").splitlines()
    if not lines:
        return []
    ncpu = len(lines[0].split())
    out = []
    for line in lines[1:]:
        head, _, rest = line.partition(":")
        irq = head.strip()
        if not irq.isdigit():
            continue
        cols = rest.split()
        counts = cols[:ncpu]
        aff = _read(f"/proc/irq/{irq}/effective_affinity_list") or _read(f"/proc/irq/{irq}/smp_affinity_list")
        if cpu not in parse_cpu_list(aff):
            continue
        count = int(counts[cpu]) if cpu < len(counts) and counts[cpu].isdigit() else None
        out.append({"irq": int(irq), "name": " ".join(cols[ncpu:])[-60:], "affinity": aff, "count": count})
    return out


def rt_throttling() -> dict[str, Any]:
    """RT throttling: real-time tasks get ``runtime_us`` of every ``period_us`` (runtime -1: never throttled)."""
    rt, period = _read("/proc/sys/kernel/sched_rt_runtime_us"), _read("/proc/sys/kernel/sched_rt_period_us")
    return {"runtime_us": int(rt) if rt else None, "period_us": int(period) if period else None}


def governor(cpu: int) -> str | None:
    """The CPU frequency governor of ``cpu`` (None: no cpufreq, as in most VMs)."""
    return _read(SYS_CPU / f"cpu{cpu}/cpufreq/scaling_governor")


def smt_siblings(cpu: int) -> list[int]:
    """The other hardware threads of ``cpu``'s core."""
    return sorted(parse_cpu_list(_read(SYS_CPU / f"cpu{cpu}/topology/thread_siblings_list")) - {cpu})


def _limit(which: int) -> dict[str, int | None]:
    soft, hard = resource.getrlimit(which)
    return {"soft": None if soft == resource.RLIM_INFINITY else soft,
            "hard": None if hard == resource.RLIM_INFINITY else hard}  # fmt: skip


def limits() -> dict[str, Any]:
    """memlock (bytes; None = unlimited) and rtprio (the highest real-time priority an unprivileged process may
    take) limits of this process."""
    return {"memlock_bytes": _limit(resource.RLIMIT_MEMLOCK), "rtprio": _limit(resource.RLIMIT_RTPRIO)}


def capabilities() -> dict[str, bool]:
    """CAP_SYS_NICE and CAP_IPC_LOCK in this process's effective set."""
    eff = 0
    for line in (_read("/proc/self/status") or "").splitlines():
        if line.startswith("CapEff:"):
            eff = int(line.split()[1], 16)
    return {"cap_sys_nice": bool(eff >> CAP_SYS_NICE & 1), "cap_ipc_lock": bool(eff >> CAP_IPC_LOCK & 1)}


def fifo_permitted(priority: int = 50) -> tuple[bool, str]:
    """Whether a thread of this process may take SCHED_FIFO at ``priority``: tried on a throwaway thread (which
    goes back to SCHED_OTHER at once), so that capabilities, rtprio limits and the cgroup's RT budget all count.
    Returns (permitted, the refusal's words)."""
    result: list[tuple[bool, str]] = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (AttributeError, OSError) as e:
            result.append((False, f"{type(e).__name__}: {e}"))
            return
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        result.append((True, ""))

    t = threading.Thread(target=attempt, name="rig-fifo-trial", daemon=True)
    t.start()
    t.join()
    return result[0] if result else (False, "the trial thread did not report")


def task_sched(tid: int) -> dict[str, Any] | None:
    """One task's (thread's) policy, real-time priority, kernel-thread flag, process and CPUs; None if it is gone."""
    stat = _read(f"/proc/{tid}/stat")
    if stat is None:
        return None
    comm = stat[stat.find("(") + 1 : stat.rfind(")")]
    rest = stat[stat.rfind(")") + 2 :].split()
    try:
        flags, prio, policy = int(rest[6]), int(rest[37]), int(rest[38])
        cpus = sorted(os.sched_getaffinity(tid))
    except (IndexError, ValueError, OSError):
        return None
    return {"tid": tid, "comm": comm, "policy": POLICY_NAMES.get(policy, str(policy)), "priority": prio,
            "rt": policy in RT_POLICIES, "kthread": bool(flags & PF_KTHREAD), "cpus": cpus}  # fmt: skip


def rt_competitors(cpu: int, priority: int, exclude_pids: set[int] | None = None) -> list[dict[str, Any]]:
    """User-space real-time tasks that may run on ``cpu`` at ``priority`` or above (other than ``exclude_pids``'s
    threads): a loop pinned there at ``priority`` waits behind one that spins, for ever — not even SIGKILL ends it.
    Kernel threads (migration, irq threads) are the kernel's and not counted. Each: pid, tid, comm, policy,
    priority, cpus."""
    exclude = exclude_pids or set()
    out = []
    try:
        pids = [int(p) for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        return []
    for pid in pids:
        if pid in exclude:
            continue
        try:
            tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        except OSError:
            continue
        for tid in tids:
            t = task_sched(tid)
            if t and t["rt"] and not t["kthread"] and t["priority"] >= priority and cpu in t["cpus"]:
                out.append({"pid": pid, **{k: t[k] for k in ("tid", "comm", "policy", "priority", "cpus")}})
    return out


def static_facts(cpu: int | None) -> dict[str, Any]:
    """The cheap facts of this machine for a real-time run's record (``platform``) and for ``rig doctor``: kernel
    and preemption model, hypervisor and steal time since boot, isolated and nohz_full CPUs, ``cpu``'s IRQs, SMT
    siblings and governor, RT throttling, limits and capabilities, /dev/cpu_dma_latency. Never raises."""
    times = cpu_times()
    facts: dict[str, Any] = {
        "preemption": preemption(),
        "hypervisor": hypervisor(),
        "online_cpus": format_cpu_list(online_cpus()),
        "isolated_cpus": format_cpu_list(isolated_cpus()),
        "nohz_full_cpus": format_cpu_list(nohz_full_cpus()),
        "irq_default_affinity": _read("/proc/irq/default_smp_affinity"),
        "rt_throttling": rt_throttling(),
        "limits": limits(),
        **capabilities(),
        "cpu_dma_latency": os.path.exists("/dev/cpu_dma_latency"),
        "loop_cpu": cpu,
    }
    if cpu is not None:
        irqs = irqs_on(cpu)
        total, steal = times.get(cpu, (0, 0))
        facts.update({
            "loop_cpu_irqs": irqs,
            "loop_cpu_smt_siblings": smt_siblings(cpu),
            "loop_cpu_governor": governor(cpu),
            "loop_cpu_steal_since_boot": round(steal / total, 6) if total else None,
            "loop_cpu_isolated": cpu in isolated_cpus(),
            "loop_cpu_nohz_full": cpu in nohz_full_cpus(),
        })  # fmt: skip
    return facts


def assess(facts: dict[str, Any], priority: int = 50) -> tuple[list[str], list[str]]:
    """What a real plant's run must refuse on this machine (SCHED_FIFO refused, a kernel that is not preemptible)
    and what it should be warned of, in words, from :func:`static_facts` ``facts``. Returns (refusals, warnings)."""
    refusals, warnings = [], []
    ok, why = fifo_permitted(priority)
    if not ok:
        refusals.append(f"SCHED_FIFO {priority} is refused ({why}; needs root, CAP_SYS_NICE or an rtprio limit)")
    pre = facts["preemption"]
    if not pre["preemptible"]:
        refusals.append(
            f"the kernel is not preemptible (preemption model {pre['model'] or 'unknown'}, from {pre['source']}): "
            "the loop waits behind the kernel for milliseconds; boot a PREEMPT_RT kernel (Debian: linux-image-rt-amd64)"
        )
    if facts["hypervisor"]:
        warnings.append(f"a virtual machine ({facts['hypervisor']}): the hypervisor can stop the loop's CPU")
    cpu = facts.get("loop_cpu")
    if cpu is not None:
        if not facts.get("loop_cpu_isolated"):
            warnings.append(f"CPU {cpu} is not isolated (isolcpus, nohz_full)")
        n = len(facts.get("loop_cpu_irqs") or [])
        if n:
            warnings.append(f"{n} device IRQs may be delivered to CPU {cpu} (irqaffinity)")
        if facts.get("loop_cpu_smt_siblings"):
            warnings.append(f"CPU {cpu} shares its core with CPU {format_cpu_list(facts['loop_cpu_smt_siblings'])}")
        gov = facts.get("loop_cpu_governor")
        if gov not in (None, "performance"):
            warnings.append(f"CPU {cpu}'s frequency governor is {gov}, not performance")
    thr = facts["rt_throttling"]
    if thr.get("runtime_us") in (-1, None) or thr["runtime_us"] >= (thr.get("period_us") or 0):
        warnings.append(
            "RT throttling is off (kernel.sched_rt_runtime_us): a real-time task that spins never yields its CPU"
        )
    if facts["limits"]["memlock_bytes"]["soft"] is not None and not facts["cap_ipc_lock"]:
        warnings.append("the memlock limit is finite: memory cannot be locked")
    return refusals, warnings
