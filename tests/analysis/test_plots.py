from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import QUICK, REPO, SHORT_PROFILE, make_profile, rig

from rig.analysis.plots import run_figure, suite_figures
from rig.cli import main
from rig.core.errors import InputError
from rig.record import files as records
from rig.record.read import open_run
from rig.run.plan import RunRequest
from rig.run.supervisor import run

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


def test_plot_of_a_can_run_has_no_truth_and_no_empty_network_panels(socketcan_run, tmp_path):
    panels = run_figure([open_run(socketcan_run.out_dir)], tmp_path / "c.png")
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
    assert (sig["u_ctrl_v"] == sig["u_v"]).all()  # this run's premise: the clamp never acted
    assert {p.name: p for p in panels}["command"].series == ["u (applied)", "clamp 0 / 10 V"]  # one line, not two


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


@pytest.mark.system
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


def test_a_criterion_on_the_largest_error_is_drawn_over_the_window_with_its_verdict(tmp_path):
    prof = make_profile(SHORT_PROFILE, ["criteria.s1m_mm.max=0.0001", "criteria.true_s1m_mm.max=100"])
    res = run(RunRequest(prof, out_dir=tmp_path / "r", rerun="off"))
    assert res.outcome == "FAIL"
    panels = run_figure([open_run(res.out_dir)], tmp_path / "p.png")
    error = next(p for p in panels if p.name == "error")
    assert "s1m_mm ≤ 0.0001 mm (FAIL)" in error.series and "true_s1m_mm ≤ 100 mm (PASS)" in error.series
    assert error.ylim[1] >= 100 and error.ylim[0] <= -100  # the band is in view
    # s1rms (an average) bounds no tick: not drawn; and an overlay of runs draws no one run's criteria
    assert not any(s.startswith("s1rms_mm") for s in error.series)
    both = run_figure([open_run(res.out_dir), open_run(res.out_dir)], tmp_path / "q.png")
    assert not any("≤" in s for p in both for s in p.series)


def test_the_title_of_one_runs_figure_has_its_verdict(sim_run, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    seen = []
    real = Figure.suptitle
    monkeypatch.setattr(Figure, "suptitle", lambda self, t, **kw: seen.append(t) or real(self, t, **kw))
    run_figure([open_run(sim_run.out_dir)], tmp_path / "p.png")
    assert seen == [f"{open_run(sim_run.out_dir).label} — {sim_run.outcome}"]
