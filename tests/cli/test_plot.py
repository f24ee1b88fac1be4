"""rig.cli.plot: rig plot's --range, --panels, --dpi and --out refused before a figure is drawn, the default file,
and the line naming the panels it drew. The runs are 1 s lockstep runs on the sim."""

from __future__ import annotations

import shutil

import pytest
from helpers import SHORT_PROFILE, make_profile, one_line, rig

from rig.analysis.plots import PLOT_PANELS
from rig.cli import build_parser
from rig.cli import plot as cli_plot
from rig.cli.plot import parse_range
from rig.core.errors import InputError
from rig.run.plan import RunRequest
from rig.run.supervisor import run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("plot")
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"])
    out = []
    for ctl in ("baseline", "arc"):
        res = run(RunRequest(prof, controller=ctl, out_dir=root / ctl, rerun="off"))
        assert res.outcome == "PASS", res.reason
        out.append(res.out_dir)
    return out


@pytest.mark.parametrize("text, got", [(None, None), ("", None), ("0:1", (0.0, 1.0)), ("0.25:0.5", (0.25, 0.5))])
def test_parse_range(text, got):
    assert parse_range(text) == got


@pytest.mark.parametrize(
    "text, words",
    [
        ("30", "--range 30: expected T0:T1 in seconds, e.g. 30:40"),
        ("a:b", "--range a:b: expected T0:T1 in seconds"),
        ("1:2:3", "--range 1:2:3: expected T0:T1 in seconds"),
        ("2:1", "--range 2:1: expected 0 <= T0 < T1"),
        ("1:1", "--range 1:1: expected 0 <= T0 < T1"),
        ("-1:2", "--range -1:2: expected 0 <= T0 < T1"),
    ],
)
def test_parse_range_refuses_what_is_not_a_span(text, words):
    with pytest.raises(InputError) as e:
        parse_range(text)
    assert str(e.value).startswith(words)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--panels", "position,torque"], f"--panels: unknown panel 'torque'; valid: {', '.join(PLOT_PANELS)}"),
        (["--panels", ","], "--panels: expected some of position, "),
        (["--dpi", "19"], "--dpi: expected 20 to 600, got 19"),
        (["--dpi", "601"], "--dpi: expected 20 to 600, got 601"),
        (["--out", "{tmp}/fig.jpg"], "fig.jpg: expected a .png, .svg, .pdf file"),
        (["--out", "{tmp}/no/fig.png"], "fig.png: no such directory {tmp}/no"),
        (["--range", "5:6"], "--range 5:6: starts after the runs end (they span 0 to 1.001 s)"),
        (["--range", "x"], "--range x: expected T0:T1"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_no_figure_is_written(runs, tmp_path, args, words):
    fill = lambda s: s.replace("{tmp}", str(tmp_path))  # noqa: E731
    before = sorted(runs[0].iterdir())
    assert fill(words) in one_line(rig("plot", runs[0], *map(fill, args)), 2)
    assert sorted(runs[0].iterdir()) == before and list(tmp_path.iterdir()) == []


def test_a_directory_that_is_not_a_run_is_exit_2(tmp_path):
    assert str(tmp_path) in one_line(rig("plot", tmp_path), 2)


def test_one_run_is_drawn_beside_it_naming_the_panels(runs, tmp_path):
    d = tmp_path / "r"
    shutil.copytree(runs[0], d)
    r = rig("plot", d, "--panels", "position, command", "--dpi", "40")
    assert r.returncode == 0, r.stderr
    out = d / "plot.png"
    assert r.stdout == f"{out}: 2 panels (position, command)\n" and out.read_bytes()[:4] == b"\x89PNG"


def test_several_runs_are_overlaid_and_an_out_directory_takes_the_default_name(runs, tmp_path):
    r = rig("plot", *runs, "--panels", "error", "--range", "0.2:0.8", "--dpi", "40", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"{tmp_path / 'overlay.png'}: 1 panels (error)\n"
    assert [p.name for p in tmp_path.iterdir()] == ["overlay.png"]


def test_a_vector_figure_by_its_suffix(runs, tmp_path):
    out = tmp_path / "fig.svg"
    r = rig("plot", runs[1], "--panels", "position", "--out", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"{out}: 1 panels (position)\n" and "<svg" in out.read_text()


def test_the_options_and_their_defaults():
    a = build_parser(["plot"]).parse_args(["plot", "R"])
    assert (a.runs, a.out, a.t_range, a.panels, a.dpi) == (["R"], None, None, None, 110)
    assert a.handler is cli_plot.cmd_plot
