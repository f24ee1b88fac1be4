"""After the run, as a test engineer uses the rig every day: rig show, plot, compare, export, station files, the
version and provenance of a record, and the paper-style figures of a suite (issue 13; issue 8 item 4)."""

from __future__ import annotations

import html
import json
import os
import re
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest
import scipy.io
from helpers import REPO, SHORT_PROFILE, make_profile, read_signals, rig

from rig.analysis.export import export_run, read_csv
from rig.analysis.plots import run_figure, suite_figures
from rig.cli import main
from rig.core.errors import InputError
from rig.record import files as records
from rig.record.read import open_run
from rig.record.units import unit_of
from rig.run.plan import RunRequest
from rig.run.supervisor import run

QUICK = ["duration_s=2", "metrics.window_s=1"]


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim") / "r"
    return run(RunRequest(make_profile(SHORT_PROFILE, QUICK), controller="arnnc", seed=4, out_dir=d, rerun="off"))


@pytest.fixture(scope="module")
def can_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("can") / "r"
    opts = {"interface": "virtual", "channel": "everyday-can", "emulator": True}
    return run(
        RunRequest(
            make_profile(SHORT_PROFILE, QUICK), controller="arc", backend="socketcan", out_dir=d, backend_options=opts,
            rerun="off",
        )
    )  # fmt: skip


# -- rig show -------------------------------------------------------------------------------------------------------


def test_show_json_is_the_record_with_file_sizes(sim_run, capsys):
    assert main(["show", str(sim_run.out_dir), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    rec = records.read_record(sim_run.out_dir)
    assert {k: shown[k] for k in rec} == rec
    assert shown["run_dir"] == str(sim_run.out_dir)
    for name in rec["artifacts"]:
        assert shown["artifact_bytes"][name] == (sim_run.out_dir / name).stat().st_size


def test_show_text_has_what_a_reader_looks_for(can_run, capsys):
    assert main(["show", str(can_run.out_dir)]) == 0
    out = capsys.readouterr().out
    rec = can_run.record
    assert f"outcome  {rec['outcome']}: {rec['outcome_reason']}" in out
    assert "criteria" in out and "PASS  s1rms_mm" in out
    assert "metrics" in out and "s1rms_mm" in out and " mm" in out
    assert f"{rec['loop']['ticks']} of {rec['loop']['ticks_planned']} ticks" in out
    assert f"frames tx {rec['backend']['counts']['frames_tx']}" in out  # the CAN counters
    assert "bus.log" in out and "signals.parquet" in out and "kB" in out
    assert "events" in out and "loop started" in out


@pytest.mark.parametrize("content", [None, "{not json", "[1, 2]", "{}"])
def test_show_refuses_what_is_not_a_run(tmp_path, content):
    d = tmp_path / "x"
    d.mkdir()
    if content is not None:
        (d / "record.json").write_text(content)
    r = rig("show", d)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "damage, field",
    [
        ({"outcome": 3}, "outcome"),
        ({"metrics": [1]}, "metrics"),
        ({"metrics": {"s1rms_mm": "1.2"}}, "metrics.s1rms_mm"),
        ({"loop": {"wall_s": "slow"}}, "loop.wall_s"),
        ({"measurements": [1]}, "measurements[0]"),
        ({"measurements": [{"name": "s1rms_mm", "max": "x"}]}, "measurements[0].max"),
        ({"events": [{"t_s": "now"}]}, "events[0].t_s"),
        ({"backend": "sim"}, "backend"),
    ],
)
def test_a_damaged_record_is_one_line_naming_the_field(sim_run, tmp_path, damage, field):
    d = tmp_path / "damaged"
    d.mkdir()
    (d / "record.json").write_text(json.dumps({**sim_run.record, **damage}))
    for cmd in (["show", d], ["compare", d, sim_run.out_dir, "--no-plot"]):
        r = rig(*cmd)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert f"record.json: {field}: expected" in r.stderr


# -- rig plot --------------------------------------------------------------------------------------------------------


def test_plot_of_a_sim_run_has_its_panels(sim_run, tmp_path):
    png = tmp_path / "p.png"
    panels = run_figure([open_run(sim_run.out_dir)], png)
    names = [p.name for p in panels]
    assert names[:5] == ["position", "error", "command", "pressure", "velocity"]
    assert {"theta:ctrl_theta1", "theta:ctrl_theta4", "nn_weights", "nn_outputs"} <= set(names)
    by = {p.name: p for p in panels}
    assert by["position"].series == ["reference", "measured", "true"]
    assert by["command"].series[-1] == "clamp 0 / 10 V" and by["command"].ylim[0] <= 0 and by["command"].ylim[1] >= 10
    assert any("metric window" in s for s in by["error"].shaded)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_plot_of_a_can_run_has_no_truth_and_no_empty_network_panels(can_run, tmp_path):
    panels = run_figure([open_run(can_run.out_dir)], tmp_path / "c.png")
    by = {p.name: p for p in panels}
    assert by["position"].series == ["reference", "measured"] and by["error"].series == ["measured"]
    assert "nn_weights" not in by  # ARC has no networks: all-zero diagnostics are not drawn
    assert "theta:ctrl_theta1" in by


def test_rig_plot_overlays_runs_and_marks_a_trip(sim_run, tmp_path, capsys):
    prof = make_profile(SHORT_PROFILE + "safety: {x_limit_m: 0.03}\n", [*QUICK, "reference.phase_rad=0"])
    trip = run(RunRequest(prof, controller="baseline", out_dir=tmp_path / "trip", rerun="off"))
    assert trip.outcome == "FAIL" and trip.record["ended_by"] == "interlock"  # the controller's trip (exit 1)
    assert trip.record["loop"]["ticks"] > 100  # trips part way
    out = tmp_path / "o.png"
    assert main(["plot", str(sim_run.out_dir), str(trip.out_dir), "-o", str(out), "--range", "0:2"]) == 0
    assert out.exists() and "panels (position, error" in capsys.readouterr().out
    panels = run_figure([open_run(sim_run.out_dir), open_run(trip.out_dir)], out)
    assert (
        panels[0].markers == 1 and "measured — arnnc" in panels[0].series and "measured — baseline" in panels[0].series
    )
    assert main(["plot", str(sim_run.out_dir), "--panels", "bogus"]) == 2
    assert main(["plot", str(sim_run.out_dir), "--range", "1000:2000"]) == 2  # after the run: nothing to draw
    assert "starts after the runs end" in capsys.readouterr().err


def test_plot_writes_svg_and_pdf_and_refuses_other_formats(sim_run, tmp_path):
    for suffix, magic in ((".svg", b"<?xml"), (".pdf", b"%PDF")):
        out = tmp_path / f"p{suffix}"
        assert rig("plot", sim_run.out_dir, "-o", out, "--panels", "position,error").returncode == 0
        assert out.read_bytes()[:5].startswith(magic)
    r = rig("plot", sim_run.out_dir, "-o", tmp_path / "p.jpg")
    assert r.returncode == 2 and "expected a .png, .svg, .pdf file" in r.stderr


def test_the_legend_names_only_the_shading_a_figure_draws_and_a_repeated_line_is_left_out(sim_run, tmp_path):
    import matplotlib.figure

    legends = []
    real = matplotlib.figure.Figure.legend

    def spy(self, *a, **k):
        legends.append([h.get_label() for h in k.get("handles", [])])
        return real(self, *a, **k)

    run_dir = open_run(sim_run.out_dir)
    assert not run_dir.disturbance_intervals()  # the short sinusoid: no disturbance, no end stop
    matplotlib.figure.Figure.legend = spy
    try:
        panels = run_figure([run_dir], tmp_path / "p.png")
    finally:
        matplotlib.figure.Figure.legend = real
    assert legends == [["metric window"]]  # it listed disturbance and end-stop contact too
    sig = run_dir.signals()
    if (sig["u_ctrl_v"] == sig["u_v"]).all():  # the clamp never acted: one line, not two on top of each other
        assert {p.name: p for p in panels}["command"].series == ["u (applied)", "clamp 0 / 10 V"]


def test_an_overlay_gives_each_run_its_own_line_style(sim_run, tmp_path):
    import matplotlib.axes

    styles = []
    real = matplotlib.axes.Axes.plot

    def spy(self, *a, **k):
        if str(k.get("label", "")).startswith("u (applied)"):
            styles.append(k.get("ls"))
        return real(self, *a, **k)

    matplotlib.axes.Axes.plot = spy
    try:
        run_figure([open_run(sim_run.out_dir), open_run(sim_run.out_dir)], tmp_path / "o.png", panels=["command"])
    finally:
        matplotlib.axes.Axes.plot = real
    assert styles == ["-", "--"]  # the second run's command no longer hides under the first's


# -- rig compare ------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def baseline_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    prof = make_profile(SHORT_PROFILE, QUICK)
    a = run(RunRequest(prof, controller="baseline", seed=5, out_dir=d / "a", rerun="off"))
    b = run(RunRequest(prof, controller="baseline", seed=5, out_dir=d / "b", rerun="off"))
    weak = make_profile(SHORT_PROFILE, [*QUICK, "controller.params.baseline.kp_v_per_m=30"])
    c = run(RunRequest(weak, controller="baseline", seed=5, out_dir=d / "c", rerun="off"))
    return a, b, c


def test_compare_a_seeded_repeat_is_exit_0(baseline_runs, capsys):
    a, b, _ = baseline_runs
    assert main(["compare", str(a.out_dir), str(b.out_dir), "--tolerance", "0", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["changed"] == [] and d["regressed"] == []
    assert all(m["ratio"] in (1.0, None) for m in d["metrics"])
    assert (b.out_dir / "compare.png").exists()


def test_compare_a_changed_gain_is_exit_1_and_names_it(baseline_runs, capsys):
    a, _, c = baseline_runs
    assert main(["compare", str(a.out_dir), str(c.out_dir), "--tolerance", "0", "--no-plot"]) == 1
    out = capsys.readouterr().out
    assert "controller.params.kp_v_per_m" in out and "profile.controller.params.baseline.kp_v_per_m" in out
    assert "REGRESSED" in out and "s1rms_mm" in out
    # a loose enough tolerance lets it through; an unknown metric is bad input
    ratio = c.record["metrics"]["s1rms_mm"] / a.record["metrics"]["s1rms_mm"]
    s1m = c.record["metrics"]["s1m_mm"] / a.record["metrics"]["s1m_mm"]
    tol = max(ratio, s1m)  # comfortably above both ratios - 1
    assert main(["compare", str(a.out_dir), str(c.out_dir), "--tolerance", f"{tol:.3f}", "--no-plot"]) == 0
    assert main(["compare", str(a.out_dir), str(c.out_dir), "--metric", "nonsense_mm", "--no-plot"]) == 2


# -- rig export ------------------------------------------------------------------------------------------------------


def test_export_csv_mat_parquet_mf4_read_back_equal(sim_run, tmp_path):
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq
    from asammdf import MDF

    r = open_run(sim_run.out_dir)
    sig = read_signals(sim_run.out_dir)
    path, n_cols, n_rows = export_run(r, "csv", tmp_path / "s.csv")
    assert (n_cols, n_rows) == (len(sig), len(sig["tick"]))
    header = path.read_text().splitlines()[0]
    assert header.split(",")[:3] == ['"tick"', '"t_s"', '"ref_x_m"'] and "[" not in header  # the unit is in the name
    types = {f.name: f.type for f in pacsv.read_csv(path).schema}
    assert all(types[k] == "double" for k in sig if sig[k].dtype.kind == "f"), types  # floats stay floats
    back = read_csv(path)
    assert list(back) == list(sig)
    for k in sig:
        assert np.array_equal(back[k], sig[k]), k  # bit for bit
    path, _, _ = export_run(r, "mat", tmp_path / "s.mat")
    m = scipy.io.loadmat(path, simplify_cells=True)
    for k in sig:
        assert np.array_equal(np.ravel(m[k]), sig[k]), k
    assert m["units"]["y_x_m"] == "m" and m["record"]["controller"]["name"] == "arnnc"
    assert m["record"]["seed"] == 4 and json.loads(m["record_json"])["outcome"] == sim_run.outcome
    path, _, _ = export_run(r, "parquet", tmp_path / "s.parquet", timing=True)
    t = pq.read_table(path)
    assert t.column("late_us").to_numpy().shape == sig["tick"].shape
    assert json.loads(t.schema.metadata[b"rig.record"])["seed"] == 4
    for k in sig:
        assert np.array_equal(t.column(k).to_numpy(), sig[k]), k
    path, _, _ = export_run(r, "mf4", tmp_path / "s.mf4")
    with MDF(path) as mdf:
        for k in ("y_x_m", "y_pa_pa", "u_v", "ctrl_theta1"):
            ch = mdf.get(k)
            assert ch.unit == unit_of(k) and np.array_equal(ch.samples, sig[k]), k
            assert np.array_equal(ch.timestamps, sig["t_s"])
        text = html.unescape(re.search(r"<TX>(.*)</TX>", mdf.header.comment, re.S).group(1))  # MDF 4's XML comment
        assert json.loads(text)["controller"] == "arnnc"


def test_export_cli_columns_and_bad_input(sim_run, tmp_path, capsys):
    out = tmp_path / "few.csv"
    assert main(["export", str(sim_run.out_dir), "--columns", "t_s,y_x_m,u_v", "-o", str(out)]) == 0
    assert read_csv(out).keys() == {"t_s", "y_x_m", "u_v"}
    assert main(["export", str(sim_run.out_dir), "--columns", "t_s,nope"]) == 2
    assert main(["export", str(sim_run.out_dir), "-f", "mat", "-o", str(tmp_path / "x.csv")]) == 2
    assert "nope" in capsys.readouterr().err


def test_units_come_from_the_names():
    assert [unit_of(c) for c in ("t_s", "y_pa_pa", "ref_a_mps2", "ctrl_q_bar_s", "true_ta_k", "ctrl_theta1")] == [
        "s", "Pa", "m/s^2", "bar/s", "K", "1/kg",
    ]  # fmt: skip


def test_every_signal_column_carries_its_unit_in_the_parquet_field_metadata(sim_run, can_run):
    import pyarrow.parquet as pq

    for run_dir in (sim_run.out_dir, can_run.out_dir):
        schema = pq.read_schema(run_dir / "signals.parquet")
        units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}
        assert all(units.values()), [k for k, v in units.items() if not v]  # every column of these runs has one
        assert units["y_pa_pa"] == "Pa" and units["t_s"] == "s" and units["u_v"] == "V"
        assert units == {k: unit_of(k) for k in units}


# -- station files, version, provenance, small things ------------------------------------------------------------


def test_the_virtual_station_runs(tmp_path):
    station = REPO / "profiles/stations/virtual_demo.yaml"
    r = rig("run", REPO / "profiles/paper/sine_025hz.yaml", "--station", station, "--set", "duration_s=1",
            "--set", "metrics.window_s=0.5", "--rerun", "off", "--out", tmp_path / "r")  # fmt: skip
    assert r.returncode == 0, r.stderr
    rec = records.read_record(tmp_path / "r")
    assert rec["backend"]["name"] == "can" and rec["backend"]["interface"] == "virtual"
    assert rec["backend"]["emulator"]["ticks"] >= 1001


def test_station_files_validate_and_bad_ones_are_named(tmp_path):
    files = sorted((REPO / "profiles" / "stations").glob("*.yaml"))
    assert {f.stem for f in files} >= {"virtual_demo", "can0", "vcan0"}
    r = rig("validate", *files)
    assert r.returncode == 0 and r.stdout.count(": station, backend can") == len(files), r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("backend: {interface: socketcan, channel: can0, bitrate: 250000}\n")
    r = rig("validate", bad)
    assert r.returncode == 2 and "bad.yaml: backend: bus load" in r.stderr


def test_rig_run_given_a_suite_or_a_station_says_what_to_do():
    r = rig("run", REPO / "profiles/paper/suite.yaml")
    assert r.returncode == 2 and "run it with: rig suite" in r.stderr
    r = rig("run", REPO / "profiles/stations/can0.yaml")
    assert r.returncode == 2 and "give it as --station" in r.stderr


def test_version_matches_the_package_metadata():
    r = rig("--version")
    assert r.returncode == 0 and r.stdout.startswith(f"rig {metadata.version('rig')}")


def _git(*args):
    return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=30)


@pytest.mark.skipif(not (REPO / ".git").exists(), reason="not a git checkout")
def test_a_record_made_from_a_checkout_names_its_commit(sim_run):
    head = _git("rev-parse", "HEAD")
    if head.returncode != 0:
        pytest.skip("git cannot read this checkout")
    v = sim_run.record["versions"]
    assert v["rig_commit"] == head.stdout.strip()
    assert v["rig_dirty"] == bool(_git("status", "--porcelain", "--untracked-files=no").stdout.strip())
    for pkg in ("rig", "numpy", "numba", "python-can", "cantools", "rerun-sdk"):
        assert v[pkg] == metadata.version(pkg)


def test_replay_of_a_bad_record_is_one_line(tmp_path):
    for content in ("{not json", "{}", "[1,2]"):
        d = tmp_path / f"r{len(content)}"
        d.mkdir()
        (d / "record.json").write_text(content)
        (d / "bus.log").write_text("")
        r = rig("replay", d)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, content


# -- the paper-style figures of a suite (issue 8 item 4) -----------------------------------------------------------


def _toy_run(d, case, ctl, duration=40.0, lockup=False, trip_at=None, disturbance=None):
    """A run directory with a record and signals shaped like the rig's, made up (no simulation): ``lockup`` puts
    the piston on the bottom stop from 16 to 24 s, with a 190 mm error, as the disturbance-step case does."""
    d.mkdir(parents=True)
    t = np.arange(int(duration * 1000) + 1) / 1000.0
    ref = 0.09 * np.sin(0.5 * np.pi * t - 0.5 * np.pi)
    err = 0.0005 * np.sin(7 * t) * (1 + (ctl == "drc"))
    x = ref + err
    if lockup:
        on = (t >= 16) & (t < 24)
        x[on] = -0.1
    cols = {
        "tick": np.arange(len(t)), "t_s": t, "ref_x_m": ref, "y_x_m": x, "true_x_m": x,
        "s1_mm": (x - ref) * 1e3, "true_s1_mm": (x - ref) * 1e3, "u_v": 5 + np.sin(t),
    }  # fmt: skip
    if ctl != "drc":
        for i in range(1, 5):
            cols[f"ctrl_theta{i}"] = np.full(len(t), float(i))
    records.write_parquet(d / "signals.parquet", cols)
    events = [{"t_s": 0.0, "state": "running", "message": "loop started"}]
    if trip_at is not None:
        events.append({"t_s": trip_at, "state": "fault", "message": "interlock: chamber pressure out of range"})
    rec = {
        "outcome": "ERROR" if trip_at else "PASS",
        "profile": {"name": case, "loaded": {"duration_s": duration, "metrics": {"window_s": 12.0},
                                             "disturbances": disturbance or []}},
        "controller": {"name": ctl}, "backend": {"name": "sim", "plant": {"stroke_m": 0.2}}, "seed": 1,
        "events": events, "artifacts": ["signals.parquet", "record.json"],
    }  # fmt: skip
    records.write_json(d / "record.json", rec)
    return {"profile": case, "controller": ctl, "outcome": rec["outcome"], "out_dir": str(d)}


def test_the_suite_figures_of_a_two_case_toy_suite(tmp_path):
    dist = [{"kind": "sensor_step", "magnitude_m": 0.01, "start_s": 12.0, "end_s": 24.0}]
    ctls = ["drc", "arc", "arnnc"]
    rows = [_toy_run(tmp_path / f"sine_{c}", "sine_025hz", c, trip_at=(20.0 if c == "drc" else None)) for c in ctls]
    rows += [
        _toy_run(tmp_path / f"dist_{c}", "disturbance_step", c, lockup=(c == "arc"), disturbance=dist) for c in ctls
    ]
    figs = suite_figures(rows, ctls, tmp_path, ["sine_025hz", "disturbance_step"], {"sine_025hz": "sine"}, str.upper)
    names = sorted(p.name for p in figs)
    assert names == ["fig_disturbance_step_error.png", "fig_sine_025hz_command.png", "fig_sine_025hz_error.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in figs)
    err = {p.name: p for p in figs[tmp_path / "fig_disturbance_step_error.png"]}
    # one row per controller, three columns each: the whole run and the paper's 0–10 s and 30–40 s zooms
    assert list(err) == [f"{c}: {a}" for c in ctls for a in ("0–40 s", "0–10 s", "30–40 s")]
    assert err["arc: 0–10 s"].xlim == (0.0, 10.0) and err["arc: 30–40 s"].xlim == (30.0, 40.0)
    full = err["arnnc: 0–40 s"]
    assert "metric window (last 12 s)" in full.shaded and "sensor step 12–24 s" in full.shaded
    assert err["arnnc: 30–40 s"].shaded == ["metric window (last 12 s)"]
    assert any("bottom end stop" in s for s in err["arc: 0–40 s"].shaded)
    assert not any("end stop" in s for s in full.shaded)
    # separate axes: ARC's lock-up (≈190 mm) does not flatten ARNNC's sub-millimetre error
    span = {c: err[f"{c}: 0–40 s"].ylim[1] - err[f"{c}: 0–40 s"].ylim[0] for c in ctls}
    assert span["arc"] > 150 and span["arnnc"] < 2
    sine = {p.name: p for p in figs[tmp_path / "fig_sine_025hz_error.png"]}
    assert sine["drc: 0–40 s"].markers == 1 and sine["arc: 0–40 s"].markers == 0  # the interlock trip, marked
    cmd = [p.name for p in figs[tmp_path / "fig_sine_025hz_command.png"]]
    assert cmd == ["drc: u", "arc: u", "arnnc: u", "theta1", "theta2", "theta3", "theta4"]
    theta1 = figs[tmp_path / "fig_sine_025hz_command.png"][3]
    assert theta1.series == ["arc", "arnnc"]  # DRC adapts nothing: no θ̂ column


def test_figures_leave_out_runs_without_signals(tmp_path):
    rows = [_toy_run(tmp_path / "a", "sine_025hz", "arc"), {"profile": "sine_025hz", "controller": "arnnc",
                                                            "out_dir": str(tmp_path / "missing")}]  # fmt: skip
    figs = suite_figures(rows, ["arc", "arnnc"], tmp_path, ["sine_025hz"], {})
    assert [p.name for p in figs[tmp_path / "fig_sine_025hz_error.png"]][0] == "arc: 0–40 s"
    with pytest.raises(InputError):
        open_run(tmp_path / "missing")


def test_figures_need_no_display_and_leave_pyplot_alone(sim_run, tmp_path):
    code = (
        "import sys; from rig.analysis.plots import run_figure; from rig.record.read import open_run; "
        f"run_figure([open_run({str(sim_run.out_dir)!r})], __import__('pathlib').Path({str(tmp_path / 'f.png')!r})); "
        "print('pyplot' if 'matplotlib.pyplot' in sys.modules else 'no pyplot')"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "no pyplot", r.stderr
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_compare_against_a_run_that_stopped_early_is_a_regression(baseline_runs, tmp_path, capsys):
    a = baseline_runs[0]
    prof = make_profile(SHORT_PROFILE + "safety: {x_limit_m: 0.03}\n", [*QUICK, "reference.phase_rad=0"])
    trip = run(RunRequest(prof, controller="baseline", seed=5, out_dir=tmp_path / "trip", rerun="off"))
    assert trip.outcome == "FAIL" and trip.record["ended_by"] == "interlock"
    assert trip.record["metrics"]["s1rms_mm"] is None
    assert main(["compare", str(a.out_dir), str(trip.out_dir), "--no-plot"]) == 1
    assert "missing in B" in capsys.readouterr().out
    assert main(["compare", str(trip.out_dir), str(a.out_dir), "--no-plot"]) == 2  # nothing to compare against


def test_plot_out_may_be_a_directory_as_for_run_and_export(sim_run, tmp_path):
    d = tmp_path / "figs"
    d.mkdir()
    r = rig("plot", sim_run.out_dir, "--out", d, "--panels", "position")
    assert r.returncode == 0 and (d / "plot.png").read_bytes()[:4] == b"\x89PNG", r.stderr


def test_plot_of_panels_the_run_has_none_of_is_one_line(tmp_path):
    prof = make_profile(SHORT_PROFILE, QUICK)
    res = run(RunRequest(prof, controller="baseline", out_dir=tmp_path / "b", rerun="off"))
    r = rig("plot", res.out_dir, "--panels", "theta")  # the baseline has no θ̂: it was an internal error
    assert r.returncode == 2 and "none of the asked-for panels has data" in r.stderr and "internal" not in r.stderr
