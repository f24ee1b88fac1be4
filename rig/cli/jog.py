"""``rig jog``: a guarded move to a position, or a bounded valve pulse."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.cli.arming import Motion, arm
from rig.cli.common import add_bench_args, cli_can_options, report, run_options, station_arg
from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT
from rig.core.errors import InputError
from rig.profile.models import SafetySection
from rig.run.plan import RunRequest, plan_run
from rig.run.supervisor import run
from rig.tools.station.jog import (
    JOG_TOLERANCE_M,
    PULSE_MAX_MS,
    PULSE_MAX_V,
    check_pulse,
    format_pulse,
    jog_profile,
    position_now,
    pulse,
)
from rig.tools.station.session import bench_for


def register(sub) -> None:
    p = sub.add_parser(
        "jog",
        help=COMMAND_HELP["jog"],
        description="--to-m X: read where the piston is, then a run of its own (record under logs/, every "
        "interlock, safe stop; real time on a real plant) follows a slow jerk-limited trajectory to X under the "
        "baseline controller and dwells there; PASS when it holds X within --tolerance-m. --pulse-v DV: the valve "
        f"at 5 V + DV (|DV| <= {PULSE_MAX_V:g} V) for --pulse-ms (<= {PULSE_MAX_MS:g} ms) between holds at the "
        "centre, under the interlocks; prints how far the piston went. On a real plant it asks to be armed (or "
        "--yes).",
        epilog=EPILOG_EXIT,
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--to-m", type=float, metavar="X", help="move to X (m)")
    g.add_argument("--pulse-v", type=float, metavar="DV", help="a valve pulse DV (V) from the centre")
    p.add_argument("--pulse-ms", type=float, default=50.0, metavar="MS", help="the pulse's length (default 50 ms)")
    p.add_argument("--speed-mps", type=float, default=0.01, metavar="V", help="the move's top speed (default 0.01)")
    p.add_argument(
        "--tolerance-m", type=float, default=JOG_TOLERANCE_M, metavar="M",
        help=f"the largest error at the target over the dwell (default {JOG_TOLERANCE_M:g} m)",
    )  # fmt: skip
    p.add_argument("--out", metavar="DIR", type=Path, help="the jog's run directory (default: a new one under logs/)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier jog in --out")
    p.add_argument("--quiet", action="store_true", help="no live readout")
    add_bench_args(p, emulator=True, bus_log=False)
    p.set_defaults(handler=cmd_jog)


def cmd_jog(a: argparse.Namespace) -> int:
    station = station_arg(a)
    if a.pulse_v is not None:
        check_pulse(a.pulse_v, a.pulse_ms)  # a pulse out of bounds is refused before anyone is asked to arm
    bench = bench_for(station, cli_can_options(a), "rig jog")
    if a.pulse_v is not None:
        doing = f"a valve pulse of {a.pulse_v:+g} V from the centre for {a.pulse_ms:g} ms"
        arm(Motion("rig jog", bench.plan, safety=[SafetySection()], doing=doing), a.yes)
        print(format_pulse(pulse(bench, a.pulse_v, a.pulse_ms), bench.plan.where))
        return 0
    if not 0 < a.tolerance_m <= 0.05:
        raise InputError(f"--tolerance-m: must be > 0 and at most 0.05 m, got {a.tolerance_m}")
    prof = jog_profile(0.0, a.to_m, a.speed_mps, a.tolerance_m)  # the target and speed checked before anything opens
    ro = run_options(a)
    plan_run(RunRequest(prof, controller="baseline", out_dir=a.out, rerun="off", skip_start=True,
                        overwrite=a.overwrite, **ro))  # fmt: skip
    x_now = position_now(bench)
    prof = jog_profile(x_now, a.to_m, a.speed_mps, a.tolerance_m)
    plan = plan_run(RunRequest(prof, controller="baseline", out_dir=a.out, rerun="off", skip_start=True,
                               overwrite=a.overwrite, **ro))  # fmt: skip
    assert plan.bench is not None
    doing = f"from {x_now * 1e3:+.3f} mm to {a.to_m * 1e3:+.3f} mm at up to {a.speed_mps:g} m/s (baseline controller)"
    arm(Motion("rig jog", plan.bench, [prof.name], ["baseline"], [prof.spec.safety], doing=doing), a.yes)
    return report(a, run(plan), realtime=plan.realtime)
