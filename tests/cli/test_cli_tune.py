"""rig.cli.tune: rig tune's options refused before anything is written, the plan a dry run prints, what it prints
of a tuning's summary (the tuning itself stubbed: its studies are tests/batch/tune's), and one small tuning on a
plant outside the run (a DaqEmulator on python-can's in-process virtual bus), whose trials run one after another
in this process with no Dask cluster to start."""

from __future__ import annotations

import json
import os

import pytest
from helpers import SHORT_PROFILE, one_line, rig

from rig.cli import build_parser
from rig.cli import tune as cli_tune
from rig.record.schema import SIGNAL_EXIT_STATUS

SPACE = "space: {controller.params.baseline.kp_v_per_m: {low: 50, high: 200}}\n"


@pytest.fixture
def tune_file(tmp_path):
    (tmp_path / "p.yaml").write_text(SHORT_PROFILE)
    p = tmp_path / "t.yaml"
    p.write_text(f"schema_version: 1\nname: t\nprofiles: [{tmp_path / 'p.yaml'}]\ncontrollers: [baseline]\n"
                 f"seeds: [1]\noverrides: [duration_s=1, metrics.window_s=0.5]\ntrials: 2\n{SPACE}")  # fmt: skip
    return p


def _summary(out, **kw):
    best = {"trial": 1, "value": -2.5, "params": {"controller.params.baseline.kp_v_per_m": 132.32201, "mode": "x"}}
    s = {
        "interrupted": False,
        "interrupted_by": None,
        "best_file": str(out / "best.yaml"),
        "controllers": {
            "baseline": {"trials": 2, "trials_complete": 2, "best": best, "base": {"value": -2.25},
                         "validation": {"seeds": [2, 3], "base": {"metric": "s1rms_mm", "mean": 0.0612},
                                        "best": {"mean": 0.0585}, "change_pct": -4.4}},
        },
    }  # fmt: skip
    s.update(kw)
    return s


@pytest.fixture
def tuned(monkeypatch):
    """run_tune replaced: returns ``tuned.summary(out)``, records how it was called."""

    class Tuned:
        calls: list = []
        summary = staticmethod(_summary)

    def run_tune(tune, out, **kw):
        Tuned.calls.append((tune.spec.name, out, kw))
        return Tuned.summary(out)

    monkeypatch.setattr(cli_tune, "run_tune", run_tune)
    Tuned.calls = []
    return Tuned


@pytest.mark.parametrize(
    "args, words",
    [
        (["--trials", "0"], "--trials: must be >= 1, got 0"),
        (["--workers", "0"], "--workers: must be >= 1, got 0"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--workers and --scheduler: give only one"),
        (["--connect-timeout", "-1"], "--connect-timeout: must be > 0, got -1.0"),
        (["--out", "{tmp}/o", "--resume", "{tmp}/o"], "argument --resume: not allowed with argument --out"),
        (["--set", "duration_s=-1"], "duration_s"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_is_written(tune_file, tmp_path, tuned, args, words):
    fill = lambda s: s.replace("{tmp}", str(tmp_path))  # noqa: E731
    before = sorted(tmp_path.iterdir())
    assert fill(words) in one_line(rig("tune", tune_file, *map(fill, args), cwd=tmp_path), 2)
    assert sorted(tmp_path.iterdir()) == before and tuned.calls == []


def test_a_dry_run_prints_the_plan_and_runs_nothing(tune_file, tmp_path, tuned):
    r = rig("tune", tune_file, "--dry-run", "--trials", "5", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["tune t: baseline (1 parameters); 5 trials each, 1 run per trial",
                                     "nothing run (--dry-run)"]  # fmt: skip
    r = rig("tune", tune_file, "--dry-run", "--json", cwd=tmp_path)
    assert "tune t: baseline (1 parameters); 2 trials each" in r.stderr and r.stdout == "nothing run (--dry-run)\n"
    assert tuned.calls == [] and not (tmp_path / "logs").exists()


def test_the_summary_names_the_best_gains_their_validation_and_where_they_are(tune_file, tmp_path, tuned):
    out = tmp_path / "to"
    r = rig("tune", tune_file, "--out", out, "--trials", "3", "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [
        "tune t: baseline (1 parameters); 3 trials each, 1 run per trial",
        "baseline: best trial #1 (numbered from 0; 2 of 2 trials complete): objective -2.5 (base gains -2.25)",
        "    controller.params.baseline.kp_v_per_m = 132.32",
        "    mode = x",
        "  validation, seeds [2, 3]: mean s1rms_mm base 0.0612, best 0.0585 (-4.4 %)",
        f"best gains: {out / 'best.yaml'}  (rig run PROFILE --set-file {out / 'best.yaml'})",
        f"summary: {out / 'tune_summary.md'}",
    ]
    ((name, got_out, kw),) = tuned.calls
    assert (name, got_out, kw["trials"], kw["progress"], kw["resume"], kw["serial"]) == ("t", out, 3, False, False,
                                                                                         False)  # fmt: skip
    assert kw["run_options"] is None and kw["workers"] is None  # the profiles' own choice; the default cluster


def test_a_study_without_a_complete_trial_is_an_error(tune_file, tmp_path, tuned):
    tuned.summary = lambda out: _summary(out, best_file=None, controllers={"baseline": {"trials_complete": 0}})
    r = rig("tune", tune_file, "--out", tmp_path / "to", "--quiet")
    assert r.returncode == 3 and "baseline: no complete trial" in r.stdout and "best gains" not in r.stdout


def test_an_interrupted_tuning_says_how_to_go_on_and_exits_with_its_signal(tune_file, tmp_path, tuned):
    tuned.summary = lambda out: _summary(out, interrupted=True, interrupted_by="SIGINT")
    out = tmp_path / "to"
    r = rig("tune", tune_file, "--out", out, "--quiet")
    assert r.returncode == SIGNAL_EXIT_STATUS["SIGINT"]
    assert f"interrupted; continue with: rig tune {tune_file} --resume {out}" in r.stdout.splitlines()


def test_json_is_the_summary_alone(tune_file, tmp_path, tuned):
    r = rig("tune", tune_file, "--out", tmp_path / "to", "--quiet", "--json")
    assert r.returncode == 0
    assert json.loads(r.stdout) == json.loads(json.dumps(_summary(tmp_path / "to"), default=str))


@pytest.fixture
def outside_plant():
    from rig.drivers.can.emulator import DaqEmulator
    from rig.plant.params import PlantParams

    ch = f"cli-tune-{os.getpid()}"
    emu = DaqEmulator({"interface": "virtual", "channel": ch}, PlantParams(), 1e-3, 600_000, 1, -0.05)
    emu.start()
    yield ch
    emu.stop()


def test_a_small_tuning_on_a_plant_outside_the_run_writes_its_best_gains(tune_file, tmp_path, outside_plant, capsys):
    st = tmp_path / "st.yaml"
    st.write_text(f"schema_version: 1\nname: ext\nsimulated_plant: true\nstart: {{kind: none}}\n"
                  f"backend: {{interface: virtual, channel: {outside_plant}}}\n")  # fmt: skip
    out = tmp_path / "to"
    a = build_parser(["tune"]).parse_args(["tune", str(tune_file), "--station", str(st), "--out", str(out), "--quiet"])
    assert cli_tune.cmd_tune(a) == 0
    captured = capsys.readouterr()
    assert "Dask" not in captured.err
    lines = captured.out.splitlines()
    assert lines[1].startswith("baseline: best trial #") and "(numbered from 0; 2 of 2 trials complete)" in lines[1]
    assert lines[2].startswith("    controller.params.baseline.kp_v_per_m = ")
    assert lines[-1] == f"summary: {out / 'tune_summary.md'}"
    assert "controller.params.baseline.kp_v_per_m=" in (out / "best.yaml").read_text()


def test_the_options_and_their_defaults():
    a = build_parser(["tune"]).parse_args(["tune", "t.yaml"])
    assert (a.out, a.resume, a.trials, a.storage, a.quiet, a.dry_run, a.json, a.overrides) == (
        None, None, None, None, False, False, False, [])  # fmt: skip
    assert (a.workers, a.connect_timeout) == (None, 10.0) and a.handler is cli_tune.cmd_tune
