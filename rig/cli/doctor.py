"""``rig doctor``: can this machine run the loop in real time? The platform facts and the latency floor."""

from __future__ import annotations

import argparse
import json
import math

from rig.cli.common import station_arg
from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError
from rig.core.host import allowed_cpus, format_cpu_list


def register(sub) -> None:
    p = sub.add_parser(
        "doctor",
        help=COMMAND_HELP["doctor"],
        description="What this machine offers the 1 kHz loop: the kernel's preemption model (PREEMPT_RT?), a "
        "hypervisor and its steal time, isolated / nohz_full CPUs, the device IRQs routed to the loop's CPU, RT "
        "throttling, the frequency governor, SMT siblings, memlock and rtprio limits, CAP_SYS_NICE, and a latency "
        "probe at the loop's priority on the CPU a run would take (cyclictest when installed, else the rig's own). "
        "A real plant's run is refused where SCHED_FIFO is refused or the kernel is not preemptible, unless "
        "--allow-unfit-platform. Exit 0 with the report, 2 for bad options.",
    )
    p.add_argument("--station", metavar="FILE", default=None, help="use the station's scheduling (cpu, priority)")
    p.add_argument("--probe-s", type=float, default=5.0, metavar="S",
                   help="how long the latency probe runs (s, 0: no probe; default 5)")  # fmt: skip
    p.add_argument("--no-cyclictest", action="store_true", help="use the rig's own probe even if cyclictest is here")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(handler=cmd_doctor)


def cmd_doctor(a: argparse.Namespace) -> int:
    from rig.tools.platform.doctor import diagnose, format_report

    if not (math.isfinite(a.probe_s) and 0 <= a.probe_s <= 60):
        raise InputError(f"--probe-s: expected seconds in 0..60, got {a.probe_s:g}")
    station = station_arg(a)
    sched = station.scheduling if station is not None else None
    cpu = sched.cpu if sched is not None else None
    if cpu is not None and cpu not in allowed_cpus():
        raise InputError(f"{a.station}: scheduling.cpu: expected one of {format_cpu_list(allowed_cpus())}, got {cpu}")
    report = diagnose(cpu, sched.priority if sched is not None else None, a.probe_s, not a.no_cyclictest)
    print(json.dumps(report, indent=2) if a.json else format_report(report))
    return 0
