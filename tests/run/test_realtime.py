"""--realtime: the loop keeps to the wall clock, counts missed ticks, and trips on an overrun budget.

Timing figures belong to `rig bench`; these tests only check behaviour with relaxed bounds.
"""

from __future__ import annotations

import time

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import SHORT_PROFILE, make_profile, rig

from rig.controllers.baseline import BaselineController
from rig.run.plan import RunRequest
from rig.run.supervisor import run

# A busy or throttled machine can stall a process for tens of milliseconds: real-time tests check behaviour with
# margins such a machine still meets, and declare the timing budget they need (the bench's own limits stay the
# defaults: 10 ms late, 100 missed ticks; the budget's one period, no missed tick)
RT_SAFETY = (
    "safety: {max_late_s: 0.5, max_missed_ticks: 400}\ntiming_budget: {late_max_us: 500000, missed_ticks: 400}\n"
)
RT_PROFILE = (
    SHORT_PROFILE.replace("duration_s: 3", "duration_s: 0.5").replace("window_s: 1", "window_s: 0.2") + RT_SAFETY
)


@pytest.mark.system(serial=True)
def test_realtime_run_takes_wall_time(tmp_path):
    notes = []
    t0 = time.perf_counter()
    res = run(RunRequest(make_profile(RT_PROFILE), realtime=True, out_dir=tmp_path / "r", announce=notes.append))
    wall = time.perf_counter() - t0
    assert res.outcome == "PASS", res.reason
    loop = res.record["loop"]
    assert loop["ticks"] + loop["missed"] == 501
    # paced to the wall clock: 500 periods cannot pass in less than 0.5 s, however fast the machine (an upper bound
    # would measure the machine's load, not the rig)
    assert loop["wall_s"] >= 0.5 - 1e-3 and wall >= 0.5
    assert loop["late_p50_us"] is not None and loop["late_p50_us"] < 1000
    # the pace, whatever the machine's load: no tick starts before its deadline (never faster than the clock), and
    # every tick that did not run is a counted skip in the sequence of those that did
    timing = pq.read_table(tmp_path / "r" / "timing.parquet")
    ticks, late_us = timing.column("tick").to_numpy(), timing.column("late_us").to_numpy()
    assert late_us.min() >= 0, late_us.min()
    assert ticks[0] == 0 and (np.diff(ticks) >= 1).all() and int((np.diff(ticks) - 1).sum()) == loop["missed"]
    assert (ticks[-1] + 1) * 1e-3 <= loop["wall_s"] + 1e-3  # the last tick's deadline was reached: 1 kHz at most
    assert "realtime_settings" in res.record


class _Slow(BaselineController):
    name = "slow"

    def step(self, t_s, meas, ref):
        if round(t_s / self.period_s) in (100, 200, 300):
            time.sleep(0.0035)  # each of these ticks overruns by ~2.5 periods: 2 or 3 ticks are skipped
        return super().step(t_s, meas, ref)


@pytest.mark.system(serial=True)
def test_missed_ticks_are_skipped_and_counted(tmp_path):
    res = run(
        RunRequest(
            make_profile(RT_PROFILE),
            controller="test_realtime:_Slow",
            realtime=True,
            out_dir=tmp_path / "r",
            announce=lambda m: None,
        )
    )
    loop = res.record["loop"]
    assert loop["missed"] >= 5
    assert loop["ticks"] + loop["missed"] == 501
    assert res.outcome == "PASS"


@pytest.mark.system(serial=True)
def test_overrun_budget_trips(tmp_path):
    prof = make_profile(RT_PROFILE.replace(RT_SAFETY, "safety: {max_late_s: 0.5, max_missed_ticks: 2}\n"))
    res = run(
        RunRequest(
            prof, controller="test_realtime:_Slow", realtime=True, out_dir=tmp_path / "r", announce=lambda m: None
        )
    )
    assert res.outcome == "ERROR" and "loop overrun" in res.reason


@pytest.mark.system(serial=True)
def test_lockstep_and_realtime_agree_when_nothing_is_missed(tmp_path):
    """Same seed, no missed ticks: the same signals whichever pacing (the plant does not see the wall clock)."""
    prof = make_profile(RT_PROFILE)
    a = run(RunRequest(prof, out_dir=tmp_path / "lock"))
    b = run(RunRequest(prof, realtime=True, out_dir=tmp_path / "rt", announce=lambda m: None))
    assert b.record["realtime"] and "realtime_settings" in b.record
    if b.record["loop"]["missed"]:
        pytest.skip("the machine missed ticks; agreement holds only without them")
    assert (a.out_dir / "signals.parquet").read_bytes() == (b.out_dir / "signals.parquet").read_bytes()


@pytest.mark.system(serial=True)
def test_a_short_soak_reports_and_keeps_its_record(tmp_path):
    """`rig bench --soak`'s own path, 2 s of it: the report is printed whatever the outcome, the record kept."""
    from rig.tools.bench.soak import format_soak, soak

    r = soak(2.0, quiet=True, out_dir=tmp_path / "soak")
    text = format_soak(r)
    assert text.startswith("soak: 2 s --realtime, sim, arnnc") and f"outcome {r['outcome']}" in text
    assert r["ticks"] and r["ticks"] > 0 and "RSS not sampled" in text  # one sample every 10 s: none in 2 s
    assert f"record: {tmp_path / 'soak'}" in text and (tmp_path / "soak" / "record.json").exists()
    # a run that ended before its first tick still gives a report, not a KeyError
    assert "p99 -" in format_soak({**r, "late_p99_us": None, "rss_start_mb": None})


@pytest.mark.system(serial=True)
def test_a_realtime_run_records_each_ticks_io_instants_and_a_lockstep_run_none(tmp_path):
    res = run(RunRequest(make_profile(RT_PROFILE), realtime=True, out_dir=tmp_path / "rt", announce=lambda m: None))
    t = pq.read_table(tmp_path / "rt" / "timing.parquet").to_pydict()
    start, sync, rx, tx = (np.array(t[n]) for n in ("start_us", "sync_tx_us", "sensor_rx_us", "cmd_tx_us"))
    # the sim has no SYNC; its sample is taken in read() and its command applied in write(), in that order
    assert np.isnan(sync).all() and (0 <= rx).all() and (rx < tx).all()
    assert start[0] == 0 and (np.diff(start) > 0).all()
    io = res.record["timing"]["io"]
    assert io["sync_period_us"] is None and io["sync_to_sensor_us"] is None
    assert io["sample_to_actuation_us"]["n"] == res.record["loop"]["ticks"]
    assert io["sample_to_actuation_us"]["max"] == pytest.approx(float(np.max(tx - rx)))
    shown = rig("show", tmp_path / "rt").stdout
    assert f"sample→command out (µs)  p50 {io['sample_to_actuation_us']['p50']:.1f}" in shown, shown
    assert "SYNC→SYNC" not in shown  # the sim sends none
    lock = run(RunRequest(make_profile(RT_PROFILE), out_dir=tmp_path / "ls", rerun="off"))
    assert set(pq.read_schema(tmp_path / "ls" / "timing.parquet").names) == {"tick", "late_us", "work_us"}
    assert "timing" not in lock.record or lock.record["timing"] is None


def test_io_figures_take_the_sync_period_between_consecutive_ticks_only():
    from rig.run.outcome import io_figures

    timing = {
        "tick": np.array([0, 1, 2, 5, 6]),  # ticks 3 and 4 were skipped: no SYNC, no period across the gap
        "start_us": np.array([0.0, 1000.0, 2004.0, 5000.0, 6000.0]),
        "sync_tx_us": np.array([10.0, 12.0, 10.0, 30.0, 10.0]),
        "sensor_rx_us": np.array([50.0, np.nan, 60.0, 70.0, 55.0]),  # tick 1 had no fresh sample
        "cmd_tx_us": np.array([80.0, 90.0, 100.0, 120.0, 85.0]),
    }
    io = io_figures(timing, 1e-3)
    assert io["sync_period_us"]["n"] == 3 and io["sync_period_us"]["min"] == 980.0
    assert io["sync_period_us"]["max"] == 1002.0
    s2s = io["sync_to_sensor_us"]  # 40, 50, 40, 45: the tick without a sample is left out
    assert (s2s["n"], s2s["min"], s2s["p50"], s2s["max"]) == (4, 40.0, 42.5, 50.0)
    s2a = io["sample_to_actuation_us"]  # 30, 40, 50, 30
    assert (s2a["n"], s2a["min"], s2a["max"]) == (4, 30.0, 50.0)
    assert io_figures({"tick": np.array([0]), "late_us": np.array([0.0])}, 1e-3)["sample_to_actuation_us"] is None
