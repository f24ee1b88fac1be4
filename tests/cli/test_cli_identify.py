"""rig.cli.identify: rig identify's options refused before the fit (nothing written), --list-params, the residual
signals it takes, and what a small fit of a 1 s lockstep run prints and writes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import SHORT_PROFILE, make_profile, one_line, read_signals, rig

from rig.cli import build_parser
from rig.cli import identify as cli_identify
from rig.core.errors import InputError
from rig.identify.params import DEFAULT_PARAMS, fittable_params
from rig.run.plan import RunRequest
from rig.run.supervisor import run

#: the smallest fit: one parameter, two evaluations, no scans, no figures
SMALL_FIT = ["--params", "v0a_m3", "--max-evals", "2", "--scan-rounds", "0", "--no-figures"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("identify") / "rec"
    res = run(RunRequest(make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"]), controller="baseline",
                         out_dir=d, rerun="off"))  # fmt: skip
    assert res.outcome == "PASS", res.reason
    return d


def test_list_params_prints_every_fittable_field_with_its_bounds(capsys):
    assert cli_identify.list_params() == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "fittable PlantParams fields (bounds are the fields' own validation bounds):"
    assert [ln.split()[0] for ln in lines[1:]] == fittable_params()
    assert {ln.split()[0] for ln in lines[1:] if ln.endswith("(default group)")} == set(DEFAULT_PARAMS)
    bore = next(ln for ln in lines if ln.split()[0] == "bore_m")
    assert bore.split()[1:] == ["(0,", "0.5]"]  # open below (gt), closed above (le)


def test_list_params_needs_no_run():
    r = rig("identify", "--list-params")
    assert r.returncode == 0 and "  u_null_v " in r.stdout and r.stderr == ""


@pytest.mark.parametrize(
    "text, got",
    [(None, None), ("x", ("x",)), (" pb , x, pa", ("x", "pa", "pb")), ("x,pa,pb", ("x", "pa", "pb"))],
)
def test_the_residual_signals_in_the_rigs_order(text, got):
    assert cli_identify._signals(text) == got


@pytest.mark.parametrize(
    "text, words",
    [
        ("x,y", "--signals y: expected a list of x, pa, pb"),
        ("pa,pb", "--signals: the position x is needed (the segments start from it)"),
        ("x,pa", "--signals: give both pressures or neither"),
        (",", "--signals: expected some of x, pa, pb, comma-separated"),
    ],
)
def test_residual_signals_it_cannot_fit_are_refused(text, words):
    with pytest.raises(InputError) as e:
        cli_identify._signals(text)
    assert str(e.value).startswith(words)


@pytest.mark.parametrize(
    "args, words",
    [
        ([], "rig identify: give at least one RUN_DIR (or --list-params)"),
        (["{rec}", "--segment-s", "0"], "--segment-s: must be > 0, got 0.0"),
        (["{rec}", "--smooth-ms", "-5"], "--smooth-ms: must be > 0, got -5.0"),
        (["{rec}", "--p-smooth-ms", "0"], "--p-smooth-ms: must be > 0, got 0.0"),
        (["{rec}", "--threads", "0"], "--threads: must be >= 1, got 0"),
        (["{rec}", "--max-evals", "1"], "--max-evals: must be >= 2, got 1"),
        (["{rec}", "--scan-rounds", "-1"], "--scan-rounds: must be >= 0, got -1"),
        (["{rec}", "--params", "bore_mm"], "--params bore_mm: no such PlantParams field"),
        (["{rec}", "--signals", "x,pa"], "--signals: give both pressures or neither"),
        (["{rec}", "--validate", "{rec}"], "--validate: a held-out run must not also be fitted"),
        (["{tmp}"], "{tmp}"),  # not a run
    ],
)
def test_bad_input_is_one_line_exit_2_before_the_fit_and_nothing_is_written(recording, tmp_path, args, words):
    out = tmp_path / "out"
    fill = lambda s: s.replace("{rec}", str(recording)).replace("{tmp}", str(tmp_path))  # noqa: E731
    assert fill(words) in one_line(rig("identify", *map(fill, args), "--out", out), 2)
    assert not out.exists()


def test_an_out_dir_that_holds_something_else_is_refused(recording, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    line = one_line(rig("identify", recording, *SMALL_FIT, "--out", tmp_path), 2)
    assert line == f"rig: error: --out {tmp_path}: exists and is not empty; choose a new directory"
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_a_small_fit_prints_the_parameters_and_writes_its_files(recording, tmp_path):
    out = tmp_path / "fit"
    r = rig("identify", recording, *SMALL_FIT, "--out", out)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "identified 1 of 1 parameters:"
    name, value, pm, se, base, base_value = lines[1].split()
    assert (name, pm, base) == ("v0a_m3", "±", "(base") and float(value) > 0 and float(se) > 0
    assert any(ln.startswith("weighted residual rms (1 = sensor noise): base plant ") for ln in lines)
    assert any(ln.startswith("  rec: rms x ") and ", pa " in ln for ln in lines)
    assert any(ln.endswith(" s") and " residual evaluations, " in ln for ln in lines)
    assert lines[-1] == f"written: {out / 'plant_fit.yaml'}, {out / 'identify.md'}, {out / 'identify.json'}"
    assert sorted(p.name for p in out.iterdir()) == ["identify.json", "identify.md", "plant_fit.yaml"]  # no figures
    settings = json.loads((out / "identify.json").read_text())["settings"]
    assert settings["params"] == ["v0a_m3"] and settings["max_evals"] == 2 and settings["scan_rounds"] == 0
    # again into the same directory (it holds an earlier identify.md), printing identify.json instead
    r = rig("identify", recording, *SMALL_FIT, "--signals", "x", "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == json.loads((out / "identify.json").read_text())
    assert json.loads(r.stdout)["settings"]["signals"] == {"rec": ["x"]}


def test_read_signals_reads_the_columns_a_frequency_response_needs(recording):
    got = cli_identify.read_signals(recording)
    assert sorted(got) == ["ref_x_m", "u_v", "y_x_m"]
    assert np.array_equal(got["u_v"], read_signals(recording)["u_v"])


def test_the_options_and_their_defaults():
    a = build_parser(["identify"]).parse_args(["identify"])
    assert (a.runs, a.params, a.segment_s, a.smooth_ms, a.p_smooth_ms, a.max_evals, a.scan_rounds) == (
        [], None, 0.5, None, None, 50, 2)  # fmt: skip
    assert (a.validate, a.seed_offset, a.threads, a.no_offsets, a.no_figures, a.json) == (
        [], 1000, None, False, False, False)  # fmt: skip
