"""rig.cli.arming: the one question before a real cylinder moves — what it shows, --yes, no terminal, an answer
other than yes — and the batch helpers that arm once for every run and serialise a bench with one plant.

Every bench here is a plan (nothing opens) or the emulator on python-can's in-process virtual bus declared a real
plant: nothing real is ever moved."""

from __future__ import annotations

import io

import pytest
from helpers import SHORT_PROFILE, make_profile

from rig.cli import arming
from rig.cli.arming import Motion, arm, bench_of_batch, describe, interlock_text, serialised_jobs
from rig.core.errors import Aborted, InputError
from rig.profile.models import SafetySection
from rig.profile.stations import StartSpec, station_of
from rig.run.plan import RunRequest
from rig.run.station import StationPlan


def _bench(real: bool = True, external: bool = True, start: StartSpec | None = None, **options) -> StationPlan:
    opts = options or {"interface": "socketcan", "channel": "can0"}
    return StationPlan(
        where=f"{opts.get('interface', '?')}/{opts.get('channel', '?')}", real_plant=real, external_plant=external,
        realtime_required=real, why="a socketcan interface: a real plant", start=start, options=opts,
    )  # fmt: skip


class Terminal(io.StringIO):
    """stdin as a terminal, with the user's answer typed in."""

    def isatty(self) -> bool:
        return True


class Broken:
    """A stream whose isatty fails (closed, or not a file at all)."""

    def isatty(self):
        raise ValueError("I/O operation on closed file")


def _real_station(tmp_path, name="real"):
    """The in-process emulator on a virtual channel, declared a real plant (as a cylinder on can0 is)."""
    p = tmp_path / f"{name}.yaml"
    p.write_text(
        f"schema_version: 1\nname: {name}\nsimulated_plant: false\n"
        f"backend: {{interface: virtual, channel: arming-{name}, emulator: true}}\n"
    )
    return station_of(p)


def test_interlock_text_has_every_limit_in_its_unit():
    text = interlock_text(SafetySection())
    assert text == (
        "position within ±101.0 mm, pa and pb within 20–690 kPa, at most 100 missed ticks, no tick later than 10 ms"
    )


def test_a_long_list_is_cut_to_eight_names_and_a_count_without_repeats():
    assert arming._listed(["a", "b", "a"]) == "a, b"
    names = [f"p{i}" for i in range(12)]
    assert arming._listed(names) == "p0, p1, p2, p3, p4, p5, p6, p7, … (12 in all)"
    assert arming._listed(names, most=2) == "p0, p1, … (12 in all)"


def test_describe_shows_the_bench_the_runs_and_the_interlocks():
    m = Motion(
        "rig suite paper", _bench(start=StartSpec(kind="home"), bitrate=500_000, interface="socketcan",
                                  channel="can0"),
        profiles=["sine", "step", "sine"], controllers=["arc", "arnnc"], safety=[SafetySection(), SafetySection()],
    )  # fmt: skip
    lines = describe(m)
    assert lines[0] == "rig suite paper will drive a real cylinder: a socketcan interface: a real plant"
    assert lines[1] == "  station    none (the command line's options)"
    assert lines[2] == "  bus        interface socketcan, channel can0, bitrate 500000 bit/s"
    assert "  profiles   sine, step" in lines and "  controller arc, arnnc" in lines
    # the same interlocks twice are said once, without "sets among the profiles"
    assert [ln for ln in lines if "position within" in ln] == [f"  interlocks {interlock_text(SafetySection())}"]
    assert lines[-1] == "  start      home before each run (the station's start:)"


def test_describe_says_what_moves_and_how_many_sets_of_interlocks_there_are():
    tight = SafetySection(x_limit_m=0.05)
    m = Motion("rig jog", _bench(), safety=[SafetySection(), tight], doing="a valve pulse of +0.3 V")
    lines = describe(m)
    assert "  bus        interface socketcan, channel can0, bitrate 1000000 bit/s" in lines  # the default bitrate
    assert "  doing      a valve pulse of +0.3 V" in lines
    assert not any(ln.startswith("  profiles") or ln.startswith("  controller") for ln in lines)
    limits = [ln for ln in lines if "position within" in ln]
    assert limits[0].endswith("(2 sets among the profiles)") and limits[0].startswith("  interlocks ")
    assert limits[1] == f"  {'':10s} {interlock_text(tight)}"


def test_a_simulated_plant_asks_nothing_and_reads_nothing():
    stdin, stderr = Terminal("no\n"), io.StringIO()
    arm(Motion("rig run", _bench(real=False)), yes=False, stdin=stdin, stderr=stderr)
    assert stderr.getvalue() == "" and stdin.tell() == 0


def test_yes_arms_without_asking_and_says_so():
    stderr = io.StringIO()
    arm(Motion("rig run", _bench(), ["sine"], ["arc"], [SafetySection()]), yes=True, stdin=Broken(), stderr=stderr)
    lines = stderr.getvalue().splitlines()
    assert all(ln.startswith("rig: ") for ln in lines)
    assert lines[0] == "rig: rig run will drive a real cylinder: a socketcan interface: a real plant"
    assert lines[-1] == "rig: armed by --yes"


@pytest.mark.parametrize("stdin", [io.StringIO("yes\n"), Broken(), object()])
def test_without_a_terminal_and_without_yes_it_is_refused_naming_yes(stdin):
    stderr = io.StringIO()
    with pytest.raises(InputError) as e:
        arm(Motion("rig jog", _bench()), yes=False, stdin=stdin, stderr=stderr)
    assert str(e.value) == (
        "rig jog: socketcan/can0 drives a real cylinder and there is no terminal to ask on: give --yes to arm it "
        "(nothing was opened)"
    )
    assert stderr.getvalue() == ""  # refused before the question is shown


@pytest.mark.parametrize("answer", ["yes\n", "y\n", "  YES \n"])
def test_on_a_terminal_yes_arms(answer):
    stderr = io.StringIO()
    arm(Motion("rig run", _bench(), doing="a run"), yes=False, stdin=Terminal(answer), stderr=stderr)
    shown = stderr.getvalue()
    assert shown.startswith("rig run will drive a real cylinder") and "  doing      a run\n" in shown
    assert shown.endswith("Arm and move it? Type yes to go on: ")


@pytest.mark.parametrize("answer, said", [("no\n", "'no'"), ("\n", "''"), ("", "''"), ("x" * 40, "'" + "x" * 20 + "'")])
def test_on_a_terminal_any_other_answer_stops_it_before_anything_moves(answer, said):
    with pytest.raises(Aborted) as e:
        arm(Motion("rig run", _bench()), yes=False, stdin=Terminal(answer), stderr=io.StringIO())
    assert str(e.value) == f"rig run: not armed (answered {said}); nothing moved"


def test_is_terminal_is_false_for_whatever_cannot_say():
    assert arming._is_terminal(Terminal()) is True
    assert arming._is_terminal(io.StringIO()) is False
    assert arming._is_terminal(Broken()) is False and arming._is_terminal(object()) is False


def test_a_batch_on_the_sim_is_planned_and_armed_without_a_word(capsys):
    reqs = [RunRequest(make_profile(SHORT_PROFILE)), RunRequest(make_profile(SHORT_PROFILE.replace("short", "two")))]
    bench = bench_of_batch("rig suite s", reqs, ["baseline"], yes=False)
    assert not bench.real_plant and not bench.serialised and bench.where == "sim"
    assert capsys.readouterr().err == ""


def test_a_batch_on_a_real_plant_is_armed_once_for_every_run(tmp_path, capsys):
    st = _real_station(tmp_path)
    prof = make_profile(SHORT_PROFILE)
    reqs = [RunRequest(prof, station=st, realtime=True), RunRequest(prof, station=st, realtime=True)]
    bench = bench_of_batch("rig suite s", reqs, ["arc", "drc"], yes=True)
    assert bench.real_plant and bench.where == "virtual/arming-real"
    err = capsys.readouterr().err
    assert err.count("will drive a real cylinder") == 1 and err.count("armed by --yes") == 1
    assert "rig:   profiles   short\n" in err and "rig:   controller arc, drc\n" in err
    assert f"rig:   station    real ({st.path})\n" in err


def test_a_batch_on_a_real_plant_without_realtime_is_refused_before_arming(tmp_path, capsys):
    st = _real_station(tmp_path, "slow")
    with pytest.raises(InputError, match="a real plant runs only in real time: add --realtime"):
        bench_of_batch("rig suite s", [RunRequest(make_profile(SHORT_PROFILE), station=st)], ["arc"], yes=True)
    assert capsys.readouterr().err == ""


def test_serialised_jobs_runs_one_at_a_time_on_one_plant_and_says_so_once(capsys):
    one_plant, many = _bench(real=False, external=True), _bench(real=False, external=False)
    assert serialised_jobs(one_plant, 4, "--jobs") == 1
    assert capsys.readouterr().err == (
        "rig: socketcan/can0: one plant, one run at a time: --jobs 4 ignored, the runs go one after another in this "
        "process\n"
    )
    for asked, got in ((1, 1), (None, 1)):
        assert serialised_jobs(one_plant, asked, "--jobs") == got
    assert serialised_jobs(many, 4, "--workers") == 4 and serialised_jobs(many, None, "--workers") == 1
    assert capsys.readouterr().err == ""
