"""``rig tune``: Optuna studies of controller gains, trials evaluated in parallel on Dask."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rig.batch.campaign.runner import removed_on_bad_input
from rig.batch.tune.report import best_trial_text, tune_exit_status
from rig.batch.tune.runner import run_tune
from rig.batch.tune.spec import BEST_FILE, base_params, load_tune, trial_tasks
from rig.cli.campaign import add_cluster_args, cluster_choice, on_bench
from rig.cli.common import add_bench_args, add_set_args, spec_of_kind
from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT
from rig.core.errors import InputError
from rig.core.formats import count_of
from rig.core.naming import stamped_dir
from rig.profile.catalog import spec_path


def register(sub) -> None:
    p = sub.add_parser(
        "tune",
        help=COMMAND_HELP["tune"],
        description="One Optuna study per controller of the tune file: each trial runs the file's profiles × seeds "
        "with gains from the declared space, its value the objective's aggregate of the metric (an ERROR run counts "
        "as the penalty). The study is stored in SQLite under the output directory (resumable with --resume) or in "
        "--storage. Writes best.yaml (an overrides file for rig run / rig suite --set-file), trials_*.parquet, "
        "history and importance plots, tune_summary.md.",
        epilog=EPILOG_EXIT,
    )
    p.add_argument(
        "tune", metavar="TUNE", type=spec_path, help="tune YAML file, or a shipped one (campaigns/tune_realistic)"
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--out", metavar="DIR", type=Path, help="tune directory (default: a new one under logs/)")
    g.add_argument("--resume", metavar="DIR", type=Path, help="continue the studies in DIR")
    p.add_argument("--trials", type=int, metavar="N", help="trials per controller (default: the file's trials)")
    p.add_argument(
        "--storage",
        metavar="URL",
        help="an Optuna storage URL shared by several tuners (e.g. postgresql://…, sqlite:///study.db); "
        "default sqlite:///DIR/study.db",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, no live readout")
    p.add_argument("--dry-run", action="store_true", help="validate the tune file (the space, the profiles, the "
                   "base gains' runs) and print the plan; run nothing")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the summary (per controller: the best and base "
                   "trials, the validation) as JSON instead of the text")  # fmt: skip
    add_set_args(p)
    add_cluster_args(p)
    add_bench_args(p)
    p.set_defaults(handler=cmd_tune)


def cmd_tune(a: argparse.Namespace) -> int:
    if a.trials is not None and a.trials < 1:
        raise InputError(f"--trials: must be >= 1, got {a.trials}")
    cluster = cluster_choice(a)
    a.tune = spec_of_kind(a.tune, "tune")
    tune = load_tune(a.tune, tuple(a.overrides))
    dims = {c: len(s) for c, s in tune.spaces.items()}
    runs = len(tune.bases) * len(tune.spec.seeds)
    print(
        f"tune {tune.spec.name}: {', '.join(f'{c} ({n} parameters)' for c, n in dims.items())}; "
        f"{count_of(a.trials or tune.spec.trials, 'trial')} each, {count_of(runs, 'run')} per trial",
        file=sys.stderr if a.json else sys.stdout,  # --json: stdout holds the JSON only
    )
    base_tasks = [
        t for c in tune.spec.controllers for t in trial_tasks(tune, c, base_params(tune, c), [tune.spec.seeds[0]])
    ]
    if a.dry_run:  # before the bench is armed: a dry run moves nothing and asks nothing
        for note in tune.notes:
            print(f"  note: {note}")
        print("nothing run (--dry-run)")
        return 0
    bench, ro = on_bench(a, f"rig tune {tune.spec.name}", base_tasks, cluster)
    out = a.resume or a.out or stamped_dir("tune", tune.spec.name)
    with removed_on_bad_input(out, a.resume is not None):
        summary = run_tune(
            tune, out, storage=a.storage, resume=a.resume is not None, trials=a.trials, progress=not a.quiet,
            serial=bench.serialised, run_options=ro or None, **cluster,
        )  # fmt: skip
    if a.json:
        print(json.dumps(summary, indent=2, default=str))
        return tune_exit_status(summary)
    for ctl, res in summary["controllers"].items():
        if "best" not in res:
            print(f"{ctl}: no complete trial")
            continue
        base = res.get("base")
        print(
            f"{ctl}: best {best_trial_text(res)}: objective "
            f"{res['best']['value']:.4g}" + (f" (base gains {base['value']:.4g})" if base else "")
        )
        for k, v in res["best"]["params"].items():
            print(f"    {k} = {v:.5g}" if isinstance(v, float) else f"    {k} = {v}")
        val = res.get("validation")
        if val:
            print(
                f"  validation, seeds {val['seeds']}: mean {val['base']['metric']} base {val['base']['mean']:.4f}, "
                f"best {val['best']['mean']:.4f} ({val['change_pct']:+.1f} %)"
            )
    if summary.get("best_file"):
        print(f"best gains: {summary['best_file']}  (rig run PROFILE --set-file {out / BEST_FILE})")
    if summary["interrupted"]:
        print(f"interrupted; continue with: rig tune {a.tune} --resume {out}")
    print(f"summary: {out / 'tune_summary.md'}")
    return tune_exit_status(summary)
