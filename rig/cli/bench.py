"""``rig bench``: speed figures, measured side by side in one invocation."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError
from rig.profile.overrides import load_overrides_file
from rig.record.schema import signal_exit_status
from rig.tools.bench.main import main


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help=COMMAND_HELP["bench"],
        description="Run the 40 s sine_025hz profile with the baseline controller in lockstep and "
        "the same plant integrated by scipy's solve_ivp once per tick, interleaved, and print the "
        "medians and their ratio.",
    )
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument(
        "--repeats", type=int, default=None, metavar="N", help="interleaved repeats (default 3; --startup 5)"
    )
    p.add_argument(
        "--peer-s", type=float, default=2.0, metavar="S", help="simulated seconds for the (slow) peer (default 2)"
    )
    p.add_argument(
        "--can",
        dest="can_s",
        nargs="?",
        type=float,
        const=20.0,
        default=None,
        metavar="S",
        help="also S seconds (default 20) of --realtime over the virtual CAN bus with the emulator",
    )
    p.add_argument(
        "--rerun",
        dest="rerun_s",
        nargs="?",
        type=float,
        const=20.0,
        default=None,
        metavar="S",
        help="also S seconds (default 20) of --realtime with --rerun off and save, and the paper suite both ways",
    )
    p.add_argument(
        "--readout",
        dest="readout_s",
        nargs="?",
        type=float,
        const=10.0,
        default=None,
        metavar="S",
        help="also S seconds (default 10) of --realtime with the live readout off and on, --repeats pairs "
        "interleaved: the loop's work p50/p99 side by side",
    )
    p.add_argument(
        "--realtime",
        dest="realtime_s",
        nargs="?",
        type=float,
        const=5.0,
        default=None,
        metavar="S",
        help="only the real-time tail: --repeats rounds (default 3), interleaved, of S seconds (default 5) each of the "
        "platform latency probe (rig doctor's, on the loop's CPU at its priority) and --realtime ARNNC runs on the sim "
        "and the virtual-CAN paths; prints each one's lateness p99.9 and max, the ratios rig / probe, and the runs' "
        "work per tick p99.9 and max",
    )
    p.add_argument(
        "--soak",
        dest="soak_s",
        nargs="?",
        type=float,
        const=3600.0,
        default=None,
        metavar="S",
        help="only a soak: S seconds (default 3600) of --realtime with ARNNC on the sim backend, printing missed "
        "ticks, lateness p99/max and the control process's memory (RSS) after set-up and at the end; progress every "
        "5 min on stderr; the run's record is kept under logs/",
    )
    p.add_argument(
        "--campaign",
        action="store_true",
        help="instead: the campaign figures (its CPU ratios first, as --campaign-cpu; 40 runs on 1 and 2 "
        "LocalCluster workers, against a bare loop of supervisor.run and `rig run` processes; a fresh worker's "
        "first run)",
    )
    p.add_argument(
        "--campaign-cpu",
        action="store_true",
        help="instead: only the campaign's CPU ratios (which --campaign prints first): the robustness campaign cut "
        "to 24 plants, per controller, as bare kernels, the per-run path and the whole rig campaign command "
        "(default and --workers 2), in CPU time so that a loaded machine does not change them",
    )
    p.add_argument(
        "--pools",
        action="store_true",
        help="instead: a suite's runs on its own worker processes against the campaign's Dask LocalCluster (the "
        "paper suite's 40 runs and a 2-run suite, 1 and 2 workers, start-up included)",
    )
    p.add_argument(
        "--startup",
        action="store_true",
        help="instead: how long commands take to start (rig --version, show --help, run --help, a 0.5 s run) "
        "against importing every command's module, --repeats rounds interleaved (default here 5)",
    )
    p.add_argument(
        "--robustness",
        action="store_true",
        help="with --campaign: also run the shipped robustness campaign (3000 runs) and estimate it on N workers",
    )
    p.add_argument(
        "--tuned",
        metavar="BEST_YAML",
        type=Path,
        help="instead: the 8 realistic cases, seeds 1-3, with suite_realistic.yaml's gains and with these "
        "(rig tune's best.yaml); mean s1rms per controller and the ordering",
    )
    p.add_argument(
        "--identify",
        dest="identify_seeds",
        nargs="?",
        type=int,
        const=1,
        default=0,
        metavar="N",
        help="instead: the identification goals (docs/identification.md): record a 60 s chirp on a perturbed plant, "
        "fit 8 parameters, predict held-out runs; N noise realisations (default 1; one to two minutes each)",
    )
    p.add_argument("--threads", type=int, default=None, metavar="N", help="threads for --identify (default: all)")
    p.set_defaults(handler=cmd_bench)


def _check_args(a: argparse.Namespace) -> None:
    if a.repeats is not None and a.repeats < 1:
        raise InputError(f"--repeats: must be >= 1, got {a.repeats}")
    for opt, value, most in (
        ("--peer-s", a.peer_s, 600.0),
        ("--can", a.can_s, 86400.0),
        ("--rerun", a.rerun_s, 86400.0),
        ("--readout", a.readout_s, 86400.0),
        ("--soak", a.soak_s, 86400.0),
        ("--realtime", a.realtime_s, 3600.0),
    ):
        if value is not None and not (math.isfinite(value) and 0 < value <= most):
            raise InputError(f"{opt}: must be > 0 and at most {most:g} seconds, got {value}")
    if a.realtime_s is not None and a.soak_s is not None:
        raise InputError("--realtime: not with --soak (each is a real-time run on its own)")
    if a.robustness and not a.campaign:
        raise InputError("--robustness: only with --campaign")
    if a.identify_seeds < 0:
        raise InputError(f"--identify: must be >= 1, got {a.identify_seeds}")
    if a.threads is not None and a.threads < 1:
        raise InputError(f"--threads: must be >= 1, got {a.threads}")


def cmd_bench(a: argparse.Namespace) -> int:
    _check_args(a)
    if a.startup:
        from rig.tools.bench.startup import format_startup, startup_bench

        r = startup_bench(repeats=a.repeats or 5)
        print(json.dumps(r, indent=2) if a.json else format_startup(r))
        return 0
    a.repeats = a.repeats or 3
    if a.pools:
        from rig.tools.bench.pool import format_pools, pool_bench

        r = pool_bench(repeats=a.repeats)
        print(json.dumps(r, indent=2) if a.json else format_pools(r))
        return 0
    if a.identify_seeds:
        from rig.tools.bench.identify import format_goals, identify_goals

        r = identify_goals(threads=a.threads, seeds=a.identify_seeds)
        print(json.dumps(r, indent=2) if a.json else format_goals(r))
        return 0
    if a.campaign or a.campaign_cpu or a.tuned:
        return _campaign_and_tuned(a)
    return main(a.json, a.repeats, a.peer_s, a.can_s, a.rerun_s, a.soak_s, a.readout_s, a.realtime_s)


def _campaign_and_tuned(a: argparse.Namespace) -> int:
    from rig.tools.bench.campaign import campaign_bench, format_campaign
    from rig.tools.bench.campaign_cpu import cpu_ratios, format_cpu_ratios
    from rig.tools.bench.tuned import format_tuned, tuned_comparison

    if a.tuned is not None:
        load_overrides_file(a.tuned)  # a bad file is one line before anything runs
    r = {}
    if a.campaign or a.campaign_cpu:
        r["campaign_cpu"] = cpu_ratios(repeats=a.repeats)
    if a.campaign:
        r["campaign"] = campaign_bench(robustness=a.robustness, repeats=a.repeats)
    if a.tuned is not None and not r.get("campaign", {}).get("interrupted_by"):
        r["tuned"] = tuned_comparison(a.tuned)
    if a.json:
        print(json.dumps(r, indent=2))
    else:
        if "campaign_cpu" in r:
            print(format_cpu_ratios(r["campaign_cpu"]))
        if "campaign" in r:
            print(format_campaign(r["campaign"]))
        if "tuned" in r:
            print(format_tuned(r["tuned"]))
    stopped = r.get("campaign", {}).get("interrupted_by")
    return signal_exit_status(stopped) if stopped else 0
