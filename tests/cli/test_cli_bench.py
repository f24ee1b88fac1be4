"""rig.cli.bench: the options rig bench takes and refuses, which figures each one asks for (the benchmarks stubbed:
their speed is rig bench's subject, not a test's), and the one small real run's text."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import one_line, rig

from rig.cli import bench as cli_bench
from rig.cli import build_parser
from rig.core.errors import InputError
from rig.record.schema import SIGNAL_EXIT_STATUS
from rig.tools.bench import campaign as bench_campaign
from rig.tools.bench import campaign_cpu as bench_campaign_cpu
from rig.tools.bench import identify as bench_identify
from rig.tools.bench import pool as bench_pool
from rig.tools.bench import startup as bench_startup
from rig.tools.bench import tuned as bench_tuned


def _args(*argv: str):
    return build_parser(["bench"]).parse_args(["bench", *argv])


class Calls(list):
    """How each stubbed benchmark was called, in order; ``campaign_result`` is what the campaign bench returns."""

    campaign_result: dict


@pytest.fixture
def benches(monkeypatch):
    """Every benchmark rig bench can start, replaced by one that records how it was called and returns figures."""
    calls = Calls()
    calls.campaign_result = {}

    def stub(name, result):
        def f(*a, **kw):
            calls.append((name, a, kw))
            return dict(calls.campaign_result) if result is None else result

        return f

    monkeypatch.setattr(cli_bench, "main", stub("loop", 0))
    monkeypatch.setattr(bench_startup, "startup_bench", stub("startup", {"median_s": {"rig --version": 0.5}}))
    monkeypatch.setattr(bench_startup, "format_startup", lambda r: f"startup text {r['median_s']}")
    monkeypatch.setattr(bench_pool, "pool_bench", stub("pools", {"pools": 1}))
    monkeypatch.setattr(bench_pool, "format_pools", lambda r: "pools text")
    monkeypatch.setattr(bench_identify, "identify_goals", stub("identify", {"goals": 1}))
    monkeypatch.setattr(bench_identify, "format_goals", lambda r: "identify text")
    monkeypatch.setattr(bench_campaign_cpu, "cpu_ratios", stub("campaign_cpu", {"cpu": 1}))
    monkeypatch.setattr(bench_campaign_cpu, "format_cpu_ratios", lambda r: "campaign cpu text")
    monkeypatch.setattr(bench_campaign, "campaign_bench", stub("campaign", None))
    monkeypatch.setattr(bench_campaign, "format_campaign", lambda r: "campaign text")
    monkeypatch.setattr(bench_tuned, "tuned_comparison", stub("tuned", {"tuned": 1}))
    monkeypatch.setattr(bench_tuned, "format_tuned", lambda r: "tuned text")
    return calls


@pytest.mark.parametrize(
    "args, words",
    [
        (["--repeats", "0"], "--repeats: must be >= 1, got 0"),
        (["--peer-s", "0"], "--peer-s: must be > 0 and at most 600 seconds, got 0.0"),
        (["--peer-s", "601"], "--peer-s: must be > 0 and at most 600 seconds"),
        (["--peer-s", "nan"], "--peer-s: must be > 0"),
        (["--can", "0"], "--can: must be > 0 and at most 86400 seconds"),
        (["--rerun", "-1"], "--rerun: must be > 0"),
        (["--readout", "inf"], "--readout: must be > 0"),
        (["--soak", "86401"], "--soak: must be > 0 and at most 86400 seconds"),
        (["--realtime", "3601"], "--realtime: must be > 0 and at most 3600 seconds"),
        (["--realtime", "1", "--soak", "1"], "--realtime: not with --soak (each is a real-time run on its own)"),
        (["--robustness"], "--robustness: only with --campaign"),
        (["--identify", "-1"], "--identify: must be >= 1, got -1"),
        (["--threads", "0"], "--threads: must be >= 1, got 0"),
        (["--repeats", "two"], "argument --repeats: invalid int value: 'two'"),
        (["--peer-s", "fast"], "argument --peer-s: invalid float value: 'fast'"),
        (["--tuned"], "argument --tuned: expected one argument"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_runs(benches, args, words):
    assert words in one_line(rig("bench", *args), 2)
    assert benches == []


def test_bare_optional_values_take_their_documented_defaults():
    a = _args("--can", "--rerun", "--readout", "--identify")
    assert (a.can_s, a.rerun_s, a.readout_s, a.identify_seeds) == (20.0, 20.0, 10.0, 1)
    assert (_args("--realtime").realtime_s, _args("--soak").soak_s) == (5.0, 3600.0)
    a = _args()
    assert (a.repeats, a.peer_s, a.can_s, a.rerun_s, a.readout_s, a.realtime_s, a.soak_s) == (
        None, 2.0, None, None, None, None, None)  # fmt: skip
    assert (a.identify_seeds, a.threads, a.tuned, a.campaign, a.pools, a.startup, a.json) == (
        0, None, None, False, False, False, False)  # fmt: skip
    assert _args("--tuned", "best.yaml").tuned == Path("best.yaml")


def test_check_args_accepts_the_largest_values_and_refuses_beyond():
    cli_bench._check_args(_args("--peer-s", "600", "--can", "86400", "--realtime", "3600", "--identify", "3"))
    with pytest.raises(InputError, match="--can: must be > 0 and at most 86400 seconds, got 86400.5"):
        cli_bench._check_args(_args("--can", "86400.5"))


def test_the_loop_figures_get_every_option_in_order(benches):
    assert rig("bench", "--json", "--peer-s", "0.5", "--can", "--rerun", "3", "--readout", "2").returncode == 0
    assert benches == [("loop", (True, 3, 0.5, 20.0, 3.0, None, 2.0, None), {})]
    benches.clear()
    assert rig("bench", "--repeats", "2", "--realtime").returncode == 0
    assert benches == [("loop", (False, 2, 2.0, None, None, None, None, 5.0), {})]


def test_startup_takes_five_repeats_unless_told_and_prints_text_or_json(benches):
    r = rig("bench", "--startup")
    assert r.returncode == 0 and r.stdout == "startup text {'rig --version': 0.5}\n"
    assert benches == [("startup", (), {"repeats": 5})]
    benches.clear()
    r = rig("bench", "--startup", "--json", "--repeats", "1")
    assert json.loads(r.stdout) == {"median_s": {"rig --version": 0.5}}
    assert benches == [("startup", (), {"repeats": 1})]


def test_pools_and_identify_are_instead_of_the_loop(benches):
    r = rig("bench", "--pools")
    assert r.returncode == 0 and r.stdout == "pools text\n" and benches == [("pools", (), {"repeats": 3})]
    benches.clear()
    r = rig("bench", "--identify", "2", "--threads", "1", "--json")
    assert r.returncode == 0 and json.loads(r.stdout) == {"goals": 1}
    assert benches == [("identify", (), {"threads": 1, "seeds": 2})]


def test_campaign_and_tuned_print_both_and_a_bad_gains_file_stops_it_first(benches, tmp_path):
    best = tmp_path / "best.yaml"
    best.write_text("overrides: [controller.params.arc.k2=5]\n")
    r = rig("bench", "--campaign", "--robustness", "--tuned", best)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "campaign cpu text\ncampaign text\ntuned text\n"
    assert benches == [
        ("campaign_cpu", (), {"repeats": 3}),
        ("campaign", (), {"robustness": True, "repeats": 3}),
        ("tuned", (best,), {}),
    ]
    benches.clear()
    r = rig("bench", "--campaign-cpu", "--repeats", "2")
    assert r.returncode == 0 and r.stdout == "campaign cpu text\n" and benches == [("campaign_cpu", (), {"repeats": 2})]
    benches.clear()
    (tmp_path / "bad.yaml").write_text("overrides: not a list\n")
    assert "bad.yaml" in one_line(rig("bench", "--campaign", "--tuned", tmp_path / "bad.yaml"), 2)
    assert benches == []


def test_a_campaign_bench_stopped_by_a_signal_exits_with_it_and_skips_the_tuned_figures(benches, tmp_path):
    best = tmp_path / "best.yaml"
    best.write_text("overrides: [controller.params.arc.k2=5]\n")
    benches.campaign_result["interrupted_by"] = "SIGTERM"
    r = rig("bench", "--campaign", "--tuned", best, "--json")
    assert r.returncode == SIGNAL_EXIT_STATUS["SIGTERM"]
    assert json.loads(r.stdout) == {"campaign_cpu": {"cpu": 1}, "campaign": {"interrupted_by": "SIGTERM"}}
    assert [c[0] for c in benches] == ["campaign_cpu", "campaign"]


def test_the_smallest_real_bench_prints_its_figures():
    r = rig("bench", "--repeats", "1", "--peer-s", "0.05")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("rig bench — ")
    assert "controller baseline, sim backend, lockstep, median of 1 " in lines[0]
    ratio = next(ln for ln in lines if ln.startswith("  ratio rig / peer"))
    assert math.isfinite(float(ratio.split()[-1]))  # figures printed, never judged here
    head = next(i for i, ln in enumerate(lines) if ln.startswith("controller step() per tick"))
    assert [ln.split()[0] for ln in lines[head + 1 :]] == ["baseline", "drc", "arc", "arnnc", "arnnc_plus"]
    assert "bench: repeat 1/1: solve_ivp peer, 0.05 s simulated" in r.stderr
