"""The process around a real-time loop: which CPU and priority the loop thread takes, and everything else kept off
them, so that the rig cannot starve itself.

Only the loop thread runs at real-time priority and on the loop's CPU (:func:`rig.run.pacing.realtime_setup`, with
SCHED_RESET_ON_FORK). Before any helper process or thread starts, :func:`prepare_process`

* undoes an outside ``chrt``: every thread of this process (and any real-time child it already has, such as
  multiprocessing's resource tracker) goes back to SCHED_OTHER — the journal, readout and tracker children had
  inherited FIFO 50 and the loop's CPU and starved it, and one teardown spun in the kernel for 23 minutes; the
  outside policy and priority become the loop thread's (unless the station names its own);
* undoes an outside ``taskset``: the loop thread takes the CPU it named, every other thread and child the other
  allowed CPUs;
* chooses the loop CPU (:func:`choose_loop_cpu`) away from real-time tasks that would starve it — a FIFO task at the
  loop's priority spinning on the last CPU kept a pinned loop from ever running again, SIGKILL included;
* keeps every other thread of this process off that CPU, and tells the helper processes it (``RIG_LOOP_CPU``).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from typing import Any

from rig.core import host

#: the loop CPU, for the helper processes' first steps (rig.run.children.keep_off_loop_cpu)
LOOP_CPU_ENV = "RIG_LOOP_CPU"
DEFAULT_PRIORITY = 50


@dataclass(frozen=True)
class LoopSched:
    """What the loop thread asks for: ``cpu`` (None: chosen), ``priority`` 1..98 (None: the outside chrt's, else
    50) and ``policy`` fifo or rr (None: the outside chrt's, else fifo)."""

    cpu: int | None = None
    priority: int | None = None
    policy: str | None = None


@dataclass
class ProcessSetup:
    """What :func:`prepare_process` chose and changed, for the record and for :func:`restore_process`."""

    cpu: int | None
    cpu_why: str
    priority: int
    policy: str  # "fifo" or "rr"
    take_rt: bool = True  # False: a competitor holds the named CPU, the loop stays SCHED_OTHER and unpinned
    outside: dict[str, Any] | None = None  # the outside chrt/taskset found at the start
    housekeeping: set[int] = field(default_factory=set)
    competitors: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    reset_tasks: list[int] = field(default_factory=list)
    _old_affinity: dict[int, set[int]] = field(default_factory=dict)
    _old_env: str | None = None

    def describe(self) -> dict[str, Any]:
        return {
            "loop_cpu": self.cpu,
            "loop_cpu_why": self.cpu_why,
            "priority": self.priority,
            "policy": "SCHED_RR" if self.policy == "rr" else "SCHED_FIFO",
            "housekeeping_cpus": host.format_cpu_list(self.housekeeping),
            "outside": self.outside,
            "reset_to_sched_other": self.reset_tasks,
            "competitors": self.competitors,
        }


def _threads(pid: int) -> list[int]:
    try:
        return [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        return []


def descendants(pid: int) -> list[int]:
    """This process's children, grandchildren ... (/proc/PID/task/TID/children)."""
    out: list[int] = []
    todo = [pid]
    while todo:
        p = todo.pop()
        for tid in _threads(p):
            for c in (host._read(f"/proc/{p}/task/{tid}/children") or "").split():
                if int(c) not in out:
                    out.append(int(c))
                    todo.append(int(c))
    return out


def detect_outside() -> dict[str, Any] | None:
    """The real-time policy or CPU pin this process was started under (``chrt``, ``taskset``), None if neither."""
    me = host.task_sched(os.getpid())
    if me is None:
        return None
    cpus = set(me["cpus"])
    pinned = cpus != host.default_cpus() and cpus != host.allowed_cpus()
    if not me["rt"] and not pinned:
        return None
    return {"policy": me["policy"], "priority": me["priority"], "cpus": host.format_cpu_list(cpus),
            "rt": me["rt"], "pinned": pinned}  # fmt: skip


def choose_loop_cpu(candidates: set[int], priority: int, exclude_pids: set[int]) -> tuple[int | None, str, list]:
    """The loop's CPU among ``candidates``: none where a user-space real-time task at ``priority`` or above may run
    (it would starve the loop), an isolated (isolcpus) or nohz_full one first, then any but CPU 0, then the one the
    fewest device IRQs are routed to, then the highest-numbered (``irqaffinity=0`` leaves the last CPUs quiet).
    Returns (cpu or None when every candidate has a competitor, why in words, the competitors seen)."""
    seen: list[dict[str, Any]] = []
    free = []
    for c in sorted(candidates):
        comp = host.rt_competitors(c, priority, exclude_pids)
        seen += [x for x in comp if x not in seen]
        if not comp:
            free.append(c)
    if not free:
        return None, "every allowed CPU may run a real-time task at this priority or above", seen
    isolated, nohz = host.isolated_cpus(), host.nohz_full_cpus()
    irqs = {c: len(host.irqs_on(c)) for c in free}
    # CPU 0 last: it keeps the kernel's housekeeping (timers, RCU, the boot's IRQs: irqaffinity=0 on a bench)
    best = min(free, key=lambda c: (c not in isolated, c not in nohz, c == 0, irqs[c], -c))
    why = [
        "isolated" if best in isolated else "",
        "nohz_full" if best in nohz else "",
        "not CPU 0 (housekeeping)" if len(free) > 1 and best != 0 else "",
        f"{irqs[best]} device IRQs routed to it" if len(free) > 1 else "",
        f"no real-time task at priority >= {priority} may run there" if seen else "",
    ]
    return best, "; ".join(w for w in why if w) or "the only CPU", seen


def _set_affinity(tid: int, cpus: set[int], old: dict[int, set[int]]) -> None:
    with contextlib.suppress(OSError):
        before = os.sched_getaffinity(tid)
        if before != cpus:
            os.sched_setaffinity(tid, cpus)
            old.setdefault(tid, before)


def _loop_cpu(want: LoopSched, outside: dict[str, Any] | None, priority: int, mine: set[int], notes: list[str]):
    """(cpu or None, why, whether to take real-time priority, competitors): the station's CPU, else one of an
    outside taskset's, else :func:`choose_loop_cpu`'s; never one a real-time task at ``priority`` may hold."""
    if want.cpu is not None:
        comp = host.rt_competitors(want.cpu, priority, mine)
        cpu: int | None = want.cpu
        why, take_rt = "named by the station", not comp
        if comp:
            notes.append(
                f"CPU {want.cpu} (the station's) may run {_who(comp)} at priority >= {priority}: a loop pinned there "
                "would never run; the loop stays SCHED_OTHER and unpinned"
            )
            cpu = None
    else:
        outside_cpus = host.parse_cpu_list(outside["cpus"]) if outside and outside["pinned"] else set()
        candidates = outside_cpus or host.default_cpus()
        if host.isolated_cpus() & host.allowed_cpus() and not outside_cpus:
            candidates = host.isolated_cpus() & host.allowed_cpus()
        cpu, why, comp = choose_loop_cpu(candidates, priority, mine)
        if outside and outside_cpus and cpu is not None:  # outside_cpus is only ever non-empty with an outside taskset
            why = f"named by the outside taskset ({outside['cpus']}); " + why
        if cpu is None and outside_cpus:  # the taskset's CPUs all have competitors: any other allowed one
            cpu, why, comp2 = choose_loop_cpu(host.default_cpus() - outside_cpus, priority, mine)
            comp += [c for c in comp2 if c not in comp]
        take_rt = cpu is not None
        if cpu is None:
            notes.append(
                f"every CPU may run {_who(comp)} at priority >= {priority}: the loop stays SCHED_OTHER and unpinned"
            )
    return cpu, why, take_rt, comp


def prepare_process(want: LoopSched | None = None) -> ProcessSetup:
    """Before any helper starts: undo an outside chrt/taskset, choose the loop's CPU and priority, keep this
    process's other threads (and children) off that CPU. Never raises; what it could not do becomes a note."""
    want = want or LoopSched()
    pid = os.getpid()
    outside = detect_outside()
    priority = want.priority or (outside["priority"] if outside and outside["rt"] else DEFAULT_PRIORITY)
    policy = want.policy or ("rr" if outside and outside["policy"] == "SCHED_RR" else "fifo")
    reset: list[int] = []
    # explicit resets: this process's threads and children (the resource tracker) inherit an outside chrt
    for p in [pid, *descendants(pid)]:
        for tid in _threads(p):
            t = host.task_sched(tid)
            if t and t["rt"]:
                try:
                    os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                    reset.append(tid)
                except OSError:
                    pass
    allowed = host.allowed_cpus()
    notes = []
    if outside and outside["rt"]:
        notes.append(
            f"started under {outside['policy']} {outside['priority']} (chrt): every other thread and child reset to "
            f"SCHED_OTHER ({len(reset)} tasks); only the loop thread runs at priority {priority}"
        )
    cpu, why, take_rt, comp = _loop_cpu(want, outside, priority, {pid, *descendants(pid)}, notes)
    s = ProcessSetup(cpu=cpu, cpu_why=why, priority=priority, policy=policy, take_rt=take_rt, outside=outside,
                     competitors=comp, notes=notes, reset_tasks=reset)  # fmt: skip
    base = allowed if outside and outside["pinned"] else (host.default_cpus() | ({cpu} if cpu is not None else set()))
    s.housekeeping = base - {cpu} if cpu is not None and len(base) > 1 else set(base)
    if outside and outside["pinned"]:
        notes.append(
            f"started pinned to CPU {outside['cpus']} (taskset): the loop thread takes CPU {cpu}, every other thread "
            f"and child CPU {host.format_cpu_list(s.housekeeping)}"
        )
    for p in [pid, *descendants(pid)]:
        for tid in _threads(p):
            _set_affinity(tid, s.housekeeping, s._old_affinity)
    s._old_env = os.environ.get(LOOP_CPU_ENV)
    if cpu is not None:
        os.environ[LOOP_CPU_ENV] = str(cpu)
    return s


def _who(comp: list[dict[str, Any]]) -> str:
    shown = ", ".join(f"pid {c['pid']} ({c['comm']}, {c['policy']} {c['priority']})" for c in comp[:3])
    return shown + (f" and {len(comp) - 3} more" if len(comp) > 3 else "")


def restore_process(s: ProcessSetup) -> None:
    """Give this process's threads back the CPUs they had (an in-process caller's); never raises. An outside
    real-time policy is not given back: nothing after the loop needs it."""
    mine = set(_threads(os.getpid()))  # the children keep the CPUs they were given: off the loop's
    for tid, cpus in s._old_affinity.items():
        if tid not in mine:
            continue
        with contextlib.suppress(OSError):
            os.sched_setaffinity(tid, cpus)
    if s._old_env is None:
        os.environ.pop(LOOP_CPU_ENV, None)
    else:
        os.environ[LOOP_CPU_ENV] = s._old_env


def helpers_sched(exclude_tid: int | None = None) -> list[dict[str, Any]]:
    """Every thread of this process but ``exclude_tid`` (the loop's) and every child's: policy, priority, CPUs —
    the record's evidence that only the loop runs at real-time priority on the loop's CPU."""
    pid = os.getpid()
    out = []
    for p in [pid, *descendants(pid)]:
        for tid in _threads(p):
            if tid == exclude_tid:
                continue
            t = host.task_sched(tid)
            if t:
                out.append({"pid": p, "tid": tid, "comm": t["comm"], "policy": t["policy"], "priority": t["priority"],
                            "cpus": host.format_cpu_list(set(t["cpus"]))})  # fmt: skip
    return out
