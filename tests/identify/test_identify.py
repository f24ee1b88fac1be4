"""rig identify on short noise-free recordings of the sim with known parameters: recovery, a wrongly fixed parameter,
an undeterminable one, bad recordings, and the files it writes (plant_fit.yaml taken by --plant-fit)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from helpers import REPO, case_file, one_line, rig

from rig.cli import main
from rig.identify.base import Base
from rig.identify.fit import fit
from rig.identify.recordings import load_recording, prepare
from rig.identify.stats import undetermined
from rig.profile.load import load_profile
from rig.profile.overlays import load_plant_overlay
from rig.run.plan import RunRequest
from rig.run.supervisor import run

NOISE_FREE = [
    "plant.params.x_noise_m=0",
    "plant.params.x_quant_m=0",
    "plant.params.p_noise_pa=0",
    "plant.params.p_quant_pa=0",
    "plant.params.p_offset_max_pa=0",
]
TRUTH = {"fc_ext_n": 50.0, "fc_ret_n": 40.0, "v0a_m3": 3.6e-5}
SHORT = ["duration_s=4", "metrics.window_s=2", "reference.f0_hz=0.5", "reference.f1_hz=2.0"]
NOMINAL = Base("the default plant", "faithful", {})


def _record(tmp, name, profile="profiles/identify/chirp.yaml", extra=()):
    sets = NOISE_FREE + [f"plant.params.{k}={v}" for k, v in TRUTH.items()] + list(extra)
    res = run(RunRequest(load_profile(REPO / profile, sets), out_dir=tmp / name, rerun="off"))
    assert res.outcome == "PASS", res.reason
    return res.out_dir


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return _record(tmp_path_factory.mktemp("identify"), "chirp", extra=SHORT)


def _fit(rec_dir, names, **kw):
    rec = load_recording(rec_dir)
    prepare(rec, 0.5)
    kw.setdefault("scan_rounds", 0)
    return fit([rec], NOMINAL, names, threads=1, say=lambda m: None, **kw)


def test_noise_free_recording_recovers_the_true_values_to_1_percent(recording):
    res = _fit(recording, list(TRUTH))
    for p in res.params:
        assert p.status == "determined", p
        assert p.value == pytest.approx(TRUTH[p.name], rel=0.01), p
        assert p.base != pytest.approx(TRUTH[p.name], rel=0.1)  # it started far away
    assert res.rms_sigma["fit"] < 0.05 * res.rms_sigma["base"]
    assert res.stats["rank"] == len(res.labels)


def test_a_parameter_fixed_wrong_raises_the_residual(recording):
    full = _fit(recording, list(TRUTH))
    wrong = _fit(recording, ["fc_ext_n", "fc_ret_n"])  # v0a_m3 stays at the default 3.0e-5, the truth 3.6e-5
    assert wrong.rms_sigma["fit"] > 5 * full.rms_sigma["fit"]
    for name in ("x_m", "pa_pa"):
        assert wrong.rms["chirp"]["fit"][name] > 3 * full.rms["chirp"]["fit"][name]


def test_a_parameter_the_data_cannot_see_is_reported_as_such_not_as_a_number(recording, tmp_path, capsys):
    # the piston never reaches the end-stop pads (±60 mm of ±100 mm): nothing depends on their stiffness
    out = tmp_path / "id"
    rc = main(
        [
            "identify",
            str(recording),
            "--params",
            ",".join(TRUTH) + ",stop_k_n_m",
            "--base",
            str(REPO / "profiles/identify/chirp.yaml"),
            "--out",
            str(out),
            "--threads",
            "1",
            "--scan-rounds",
            "0",
            "--no-figures",
        ]
    )
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "stop_k_n_m" in stdout and "not determined" in stdout
    fit = yaml.safe_load((out / "plant_fit.yaml").read_text())
    assert set(fit["plant"]["params"]) == set(TRUTH)
    assert "do not depend on it" in fit["identified"]["not_determined"]["stop_k_n_m"]
    row = next(line for line in (out / "identify.md").read_text().splitlines() if "`stop_k_n_m`" in line)
    assert "not determined" in row and "| 5e+06 |" not in row.replace("5.0000e+06", "base")
    cells = [c.strip() for c in row.split("|")]
    assert cells[3] == "not determined" and cells[4] == "–"
    # the overlay runs a profile on the calibrated sim
    ov = load_plant_overlay(out / "plant_fit.yaml")
    prof = load_profile(REPO / "profiles/paper/sine_05hz.yaml", plant_overlay=ov)
    assert prof.plant.fc_ext_n == pytest.approx(TRUTH["fc_ext_n"], rel=0.01)
    assert prof.plant.stop_k_n_m == 5e6


def _rewrite(src, dst, fn):
    shutil.copytree(src, dst)
    t = pq.read_table(dst / "signals.parquet")
    pq.write_table(fn(t), dst / "signals.parquet")
    return dst


@pytest.mark.parametrize(
    "mutate, expect",
    [
        (lambda t: t.drop(["u_v"]), "no u_v column (the recorded valve command)"),
        (lambda t: t.filter(pa.array(np.arange(t.num_rows) != 1500)), "tick: gap after tick 1499 (next 1501)"),
        (lambda t: t.slice(0, 700), "too short: 0.699 s"),
        (lambda t: t.drop(["y_pa_pa"]), "no y_pa_pa / y_pb_pa columns: use --signals x"),
    ],
)
def test_bad_recordings_are_one_line_exit_2(recording, tmp_path, capsys, mutate, expect):
    bad = _rewrite(recording, tmp_path / "bad", mutate)
    args = ["identify", str(bad), "--out", str(tmp_path / "out"), "--params", "fc_ext_n"]
    if "y_pa_pa" in expect:
        args += ["--signals", "x,pa,pb"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert expect in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_not_a_run_directory_and_bad_arguments(tmp_path, recording, capsys):
    assert main(["identify", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "no signals.parquet" in capsys.readouterr().err
    assert main(["identify", str(recording), "--params", "x_noise_m"]) == 2
    assert "is not plant physics" in capsys.readouterr().err
    assert main(["identify", str(recording), "--params", "bogus"]) == 2
    assert "no such PlantParams field" in capsys.readouterr().err
    assert main(["identify", str(recording), "--validate", str(recording)]) == 2
    assert "must not also be fitted" in capsys.readouterr().err


def test_validation_on_a_held_out_run_open_and_closed_loop(recording, tmp_path):
    held = _record(tmp_path, "held", "profiles/paper/sine_05hz.yaml", ["duration_s=4", "metrics.window_s=2"])
    out = tmp_path / "id"
    rc = main(
        [
            "identify",
            str(recording),
            "--params",
            ",".join(TRUTH),
            "--base",
            str(REPO / "profiles/identify/chirp.yaml"),
            "--validate",
            str(held),
            "--out",
            str(out),
            "--threads",
            "1",
            "--scan-rounds",
            "0",
        ]
    )
    assert rc == 0

    rep = json.loads((out / "identify.json").read_text())
    v = rep["validation"][0]
    assert v["open_loop"]["fit"]["x_m"] < 0.2 * v["open_loop"]["base"]["x_m"]
    cl = v["closed_loop"]
    rec_rms = cl["recorded"]["s1rms_mm"]
    assert abs(cl["calibrated"]["s1rms_mm"] - rec_rms) < abs(cl["base"]["s1rms_mm"] - rec_rms)
    assert (out / "fit_chirp.png").stat().st_size > 10_000 and (out / "validate_held.png").is_file()
    assert "Validation on held-out recordings" in (out / "identify.md").read_text()
    # the chirp's frequency response, measured against the same run on the calibrated sim (the sine has none)
    assert (out / "bode_chirp.png").stat().st_size > 10_000 and not (out / "bode_held.png").exists()
    assert "![bode_chirp.png](bode_chirp.png)" in (out / "identify.md").read_text()


def test_plant_overlays_from_a_file_and_a_station(tmp_path, capsys):
    (tmp_path / "fit.yaml").write_text("plant:\n  params: {fc_ext_n: 47.5, v0a_m3: 3.3e-5}\nidentified: {by: hand}\n")
    (tmp_path / "station.yaml").write_text("plant:\n  params: {fc_ext_n: 45.0, spool_hz: 250}\n")
    prof = REPO / "profiles/paper/sine_05hz.yaml"
    out = tmp_path / "run"
    args = ["run", str(prof), "--set", "duration_s=13", "--rerun", "off", "--out", str(out)]
    assert main(args + ["--plant-fit", str(tmp_path / "fit.yaml"), "--station", str(tmp_path / "station.yaml")]) == 0

    rec = json.loads((out / "record.json").read_text())
    # the station's plant first, --plant-fit over it, the profile's own params beneath both
    assert rec["backend"]["plant"]["fc_ext_n"] == 47.5 and rec["backend"]["plant"]["spool_hz"] == 250
    assert rec["profile"]["plant_overlay"]["params"]["v0a_m3"] == 3.3e-5
    capsys.readouterr()
    (tmp_path / "bad.yaml").write_text("plant:\n  params: {fc_ext_n: -1}\n")
    assert main(["run", str(prof), "--plant-fit", str(tmp_path / "bad.yaml")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: plant.params.fc_ext_n" in err and err.count("\n") == 1
    (tmp_path / "bad2.yaml").write_text("plant:\n  params: {payload_kg: 5}\n")
    assert main(["run", str(prof), "--plant-fit", str(tmp_path / "bad2.yaml")]) == 2
    assert "plant.params.payload_kg: not in an overlay" in capsys.readouterr().err
    assert main(["suite", str(REPO / "profiles/paper/suite.yaml"), "--plant-fit", str(tmp_path / "nope.yaml")]) == 2
    assert "no such plant overlay file" in capsys.readouterr().err


def test_the_three_reasons_a_parameter_is_not_determined():
    """A zero Jacobian column, a null direction of the scaled Jacobian, a standard error beyond half the scale."""
    from types import SimpleNamespace

    names = ["a", "b", "c", "d", "e"]
    prob = SimpleNamespace(n_plant=5, names=names, labels=names, scale=np.ones(5))
    null = np.array([0.0, 0.7071, -0.7071, 0.0, 0.0])  # the data see b + c, never b - c
    stats = {
        "col_norm": np.array([0.0, 1.0, 1.0, 1.0, 1.0]),
        "null_dirs": [null],
        "rank": 4,
        "se": np.array([0.0, 1.0, 1.0, 0.8, 0.1]),
        "corr": np.eye(5),
    }
    und = undetermined(prob, stats)
    assert set(und) == {0, 1, 2, 3}
    assert "do not depend on it" in und[0]
    assert "rank-deficient" in und[1] and "combination with c" in und[1]
    assert "standard error 0.8 exceeds 50% of its scale 1" in und[3]


# ---------------------------------------------------------------------------------------------------------------
# 11. minor: what the one-line messages say


def test_identify_on_a_run_without_ticks_says_so_not_a_negative_duration(tmp_path):
    step = case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})  # trips at tick 0
    assert rig("run", step, "--rerun", "off", "--out", tmp_path / "r").returncode == 3
    r = rig("identify", tmp_path / "r", "--out", tmp_path / "id", "--no-figures")
    line = one_line(r, 2)
    assert "no ticks: the run ended before its first tick" in line and "-0.001" not in line, line
