"""``rig bench``'s loop section (rig/tools/bench/loop.py): the medians of interleaved repeats and their ratio, the
figures of one run of ours and of the solve_ivp peer, the controllers' per-tick cost, and the report printed for
given figures. The real runs here are a fraction of a second each, and their speed is never judged."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from rig.profile.load import load_profile
from rig.record.schema import EndedBy
from rig.tools.bench import loop
from rig.tools.bench.common import BENCH_PROFILE


@pytest.fixture(scope="module")
def half_second():
    """The bench profile cut to 0.5 s."""
    return load_profile(BENCH_PROFILE, ["duration_s=0.5", "metrics.window_s=0.25"])


def test_run_ours_reports_the_loop_and_end_to_end_factors_of_one_lockstep_run(half_second):
    r = loop.run_ours(half_second)
    assert set(r) == {"speed_factor", "end_to_end_factor", "work_p50_us", "sim_s"}
    assert r["sim_s"] == pytest.approx(0.5, abs=2e-3)  # ticks × period: the simulated time, whatever the machine
    # the end-to-end wall time holds the loop's, and set-up and records besides
    assert 0 < r["end_to_end_factor"] < r["speed_factor"]
    assert r["work_p50_us"] > 0


def test_run_ours_refuses_a_run_that_did_not_reach_its_end(monkeypatch, half_second):
    def run(req):
        return SimpleNamespace(
            record={"loop": {}},
            outcome="ERROR",
            reason="sim: read failed",
            run_record=SimpleNamespace(ended_by=EndedBy.BENCH),
        )

    monkeypatch.setattr(loop, "run", run)
    with pytest.raises(RuntimeError, match="bench run ended ERROR: sim: read failed"):
        loop.run_ours(half_second)


def test_the_peer_integrates_the_same_plant_from_the_references_start(half_second):
    r = loop.run_peer(half_second, sim_s=0.002)  # two ticks: RK45 at the plant's step is slow by design
    assert r["sim_s"] == pytest.approx(0.002)
    # two ticks from rest at the reference's start (x = -A): the piston has not gone anywhere yet
    x0_m = -half_second.spec.reference.amplitude_m
    assert math.isfinite(r["final_x_m"]) and r["final_x_m"] == pytest.approx(x0_m, abs=1e-3)
    assert r["speed_factor"] > 0


def test_controller_cost_times_each_controller_on_the_same_recorded_ticks(half_second):
    cost = loop.controller_cost(half_second, names=("baseline", "drc"), ticks=300)
    assert list(cost) == ["baseline", "drc"]
    for c in cost.values():
        assert c["ticks"] == 300 and 0 < c["p50_us"] <= c["p99_us"] <= c["max_us"]
    # no more ticks than the recorded run has
    assert loop.controller_cost(half_second, names=("baseline",), ticks=10**6)["baseline"]["ticks"] == 501


def test_bench_interleaves_both_loops_and_the_peer_and_reports_medians_and_their_ratios(monkeypatch, capsys):
    calls = []
    ours = iter(
        [
            {"speed_factor": 300.0, "end_to_end_factor": 50.0, "work_p50_us": 9.0},  # compiled, python, ...
            {"speed_factor": 30.0, "end_to_end_factor": 5.0, "work_p50_us": 90.0},
            {"speed_factor": 100.0, "end_to_end_factor": 70.0, "work_p50_us": 3.0},
            {"speed_factor": 10.0, "end_to_end_factor": 7.0, "work_p50_us": 30.0},
            {"speed_factor": 200.0, "end_to_end_factor": 60.0, "work_p50_us": 5.0},
            {"speed_factor": 20.0, "end_to_end_factor": 6.0, "work_p50_us": 50.0},
        ]
    )
    peers = iter([{"speed_factor": 4.0}, {"speed_factor": 1.0}, {"speed_factor": 2.0}])
    monkeypatch.setattr(loop, "run_ours", lambda profile, engine: calls.append(engine) or next(ours))
    monkeypatch.setattr(loop, "run_peer", lambda profile, sim_s: calls.append(f"peer {sim_s:g}") or next(peers))
    monkeypatch.setattr(loop, "controller_cost", lambda profile: {"baseline": {"p50_us": 1.0}})
    r = loop.bench(repeats=3, peer_s=0.5, quiet=True)
    # one of each per repeat: a busy spell falls on all three alike
    assert calls == ["compiled", "python", "peer 0.5"] * 3
    assert (r["speed_factor"], r["end_to_end_factor"], r["work_p50_us"], r["peer_speed_factor"]) == (200, 60, 5, 2)
    assert r["peer_ratio"] == 100.0  # the medians' ratio, not the median of ratios (300/4, 100/1, 200/2)
    assert r["loops"]["python"] == {"speed_factor": 20, "peer_ratio": 10.0, "end_to_end_factor": 6, "work_p50_us": 50}
    assert r["compiled_over_python"] == 10.0
    assert r["repeats"] == 3 and r["profile"] == "paper/sine_025hz" and r["controller"] == "baseline"
    assert r["peer"].startswith("scipy solve_ivp RK45 per tick, max_step ") and r["peer"].endswith("0.5 s simulated")
    assert r["controller_cost_us"] == {"baseline": {"p50_us": 1.0}}
    assert capsys.readouterr().err == ""  # quiet


def test_bench_says_what_it_is_doing_unless_quiet(monkeypatch, capsys):
    monkeypatch.setattr(loop, "run_ours", lambda p, engine: {"speed_factor": 1.0, "end_to_end_factor": 1.0,
                                                             "work_p50_us": 1})  # fmt: skip
    monkeypatch.setattr(loop, "run_peer", lambda p, s: {"speed_factor": 1.0})
    monkeypatch.setattr(loop, "controller_cost", lambda p: {})
    loop.bench(repeats=1, peer_s=2.0)
    assert capsys.readouterr().err.splitlines() == [
        "bench: compiling / loading kernels",
        "bench: repeat 1/1: rig loop (compiled), 40 s simulated",
        "bench: repeat 1/1: rig loop (python), 40 s simulated",
        "bench: repeat 1/1: solve_ivp peer, 2 s simulated",
        "bench: controller cost per tick",
    ]


def test_bench_without_its_profile_says_which_file_is_missing(monkeypatch, tmp_path):
    monkeypatch.setattr(loop, "BENCH_PROFILE", tmp_path / "gone.yaml")
    with pytest.raises(FileNotFoundError, match=r"bench profile .*gone\.yaml is missing"):
        loop.bench(repeats=1)


def test_format_report_prints_both_loops_the_peer_and_each_controllers_cost():
    r = {
        "loops": {
            "compiled": {
                "speed_factor": 812.34,
                "peer_ratio": 1234.56,
                "end_to_end_factor": 95.05,
                "work_p50_us": 1.234,
            },
            "python": {"speed_factor": 300.0, "peer_ratio": 455.9, "end_to_end_factor": 60.0, "work_p50_us": 3.2},
        },
        "compiled_over_python": 2.7078,
        "peer_speed_factor": 0.658,
        "repeats": 3,
        "profile": "paper/sine_025hz",
        "controller": "baseline",
        "peer": "scipy solve_ivp RK45 per tick, max_step 1e-05 s, 2 s simulated",
        "controller_cost_us": {"arnnc": {"p50_us": 3.456, "p99_us": 7.891, "max_us": 120.04, "ticks": 20000}},
    }
    assert loop.format_report(r).splitlines() == [
        "rig bench — paper/sine_025hz, controller baseline, sim backend, lockstep, median of 3 interleaved repeats",
        "  rig loop, compiled     812.3 × real time   (one numba call per 5000 ticks; work per tick p50 1.23 µs)",
        "  end to end, compiled   95.0 × real time   (setup, loop, metrics, records; --rerun off)",
        "  rig loop, python       300.0 × real time   (the reference loop; work per tick p50 3.20 µs)",
        "  end to end, python     60.0 × real time   (setup, loop, metrics, records; --rerun off)",
        "  peer                      0.7 × real time   "
        "(scipy solve_ivp RK45 per tick, max_step 1e-05 s, 2 s simulated)",
        "  ratio rig / peer       1234.6 compiled, 455.9 python; compiled / python 2.71",
        "controller step() per tick, same recorded inputs, µs (includes the Python call):",
        "  arnnc      p50   3.46   p99   7.89   max   120.0   (20000 ticks)",
    ]
