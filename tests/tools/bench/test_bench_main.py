"""``rig bench`` without a section flag (rig/tools/bench/main.py): which sections run for which options, in what
order they print, text or JSON — every benchmark replaced by one that returns given figures — and the options
``rig bench`` refuses before anything runs."""

from __future__ import annotations

import json

import pytest
from helpers import one_line, rig

from rig.tools.bench import main as bench_main

FIGURES = {
    "bench": {"speed_factor": 100.0},
    "can_realtime": {"ticks": 1},
    "rerun_overhead": {"suite_runs": 2},
    "readout_overhead": {"work_p99_ratio": 1.1},
    "soak": {"missed": 0},
    "realtime_bench": {"sources": ["probe"]},
}


@pytest.fixture
def sections(monkeypatch):
    """Every section returns its FIGURES entry and prints as ``<name> text True`` when given its figures; the
    calls, with their arguments."""
    calls = []

    def fake(name):
        def section(*args, **kw):
            calls.append((name, args, kw))
            return dict(FIGURES[name])

        return section

    for name in FIGURES:
        monkeypatch.setattr(bench_main, name, fake(name))
    for fmt, name in (
        ("format_report", "bench"),
        ("format_can", "can_realtime"),
        ("format_rerun", "rerun_overhead"),
        ("format_readout", "readout_overhead"),
        ("format_soak", "soak"),
        ("format_realtime", "realtime_bench"),
    ):
        monkeypatch.setattr(bench_main, fmt, lambda r, name=name: f"{name} text {FIGURES[name].items() <= r.items()}")
    return calls


def test_the_default_is_the_loop_figures_alone(sections, capsys):
    assert bench_main.main(False, 3, 2.0) == 0
    assert sections == [("bench", (), {"repeats": 3, "peer_s": 2.0, "quiet": False})]
    assert capsys.readouterr().out == "bench text True\n"


def test_sections_asked_for_follow_the_loop_figures_in_text_and_in_json(sections, capsys):
    assert bench_main.main(False, 2, 1.0, can_s=4.0, rerun_s=5.0, readout_s=6.0) == 0
    assert [c[0] for c in sections] == ["bench", "can_realtime", "rerun_overhead", "readout_overhead"]
    assert (
        sections[1][1] == (4.0,)
        and sections[2][1] == (5.0,)
        and sections[3] == ("readout_overhead", (6.0,), {"repeats": 2})
    )
    assert capsys.readouterr().out.splitlines() == [
        "bench text True",
        "can_realtime text True",
        "rerun_overhead text True",
        "readout_overhead text True",
    ]
    sections.clear()
    assert bench_main.main(True, 2, 1.0, can_s=4.0, readout_s=6.0) == 0
    d = json.loads(capsys.readouterr().out)
    assert d == {**FIGURES["bench"], "can_realtime": FIGURES["can_realtime"], "readout": FIGURES["readout_overhead"]}


@pytest.mark.parametrize(
    ("kw", "key", "name"), [({"soak_s": 60.0}, "soak", "soak"), ({"realtime_s": 5.0}, "realtime", "realtime_bench")]
)
def test_a_soak_or_the_real_time_tail_runs_on_its_own(sections, capsys, kw, key, name):
    # the lockstep figures (and the other sections) would only disturb a long real-time run
    assert bench_main.main(True, 4, 2.0, can_s=3.0, rerun_s=3.0, **kw) == 0
    assert [c[0] for c in sections] == [name]
    assert json.loads(capsys.readouterr().out) == {key: FIGURES[name]}
    assert bench_main.main(False, 4, 2.0, **kw) == 0
    assert capsys.readouterr().out == f"{name} text True\n"
    if name == "realtime_bench":
        assert sections[0] == ("realtime_bench", (5.0,), {"repeats": 4})


def test_rig_bench_gives_each_section_its_default_seconds(sections):
    r = rig("bench", "--json", "--can", "--rerun", "--readout")
    assert r.returncode == 0, r.stderr
    by_name = {c[0]: c for c in sections}
    assert by_name["bench"][2] == {"repeats": 3, "peer_s": 2.0, "quiet": False}
    assert by_name["can_realtime"][1] == (20.0,) and by_name["rerun_overhead"][1] == (20.0,)
    assert by_name["readout_overhead"][1:] == ((10.0,), {"repeats": 3})


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--repeats", "0"], "--repeats: must be >= 1, got 0"),
        (["--peer-s", "nan"], "--peer-s: must be > 0 and at most 600 seconds, got nan"),
        (["--can", "0"], "--can: must be > 0 and at most 86400 seconds, got 0.0"),
        (["--realtime", "3601"], "--realtime: must be > 0 and at most 3600 seconds, got 3601.0"),
        (["--soak", "10", "--realtime", "1"], "--realtime: not with --soak"),
        (["--robustness"], "--robustness: only with --campaign"),
        (["--identify", "-1"], "--identify: must be >= 1, got -1"),
        (["--threads", "0"], "--threads: must be >= 1, got 0"),
    ],
)
def test_bad_options_are_one_line_exit_2_before_anything_runs(sections, args, words):
    assert words in one_line(rig("bench", *args), 2)
    assert sections == []
