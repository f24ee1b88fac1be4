"""rig show (rig/cli/show.py): a record as JSON or as text a reader scans, and one line for what is not a run."""

from __future__ import annotations

import json

import pytest
from helpers import rig

from rig.cli import build_parser, main, show
from rig.record import files as records
from rig.record.read import open_run
from rig.record.schema import Event, Measurement

# -- rig show -------------------------------------------------------------------------------------------------------


def test_show_json_is_the_record_with_file_sizes(sim_run, capsys):
    assert main(["show", str(sim_run.out_dir), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    rec = records.read_record(sim_run.out_dir)
    assert {k: shown[k] for k in rec} == rec
    assert shown["run_dir"] == str(sim_run.out_dir)
    for name in rec["artifacts"]:
        assert shown["artifact_bytes"][name] == (sim_run.out_dir / name).stat().st_size


def test_show_text_has_what_a_reader_looks_for(socketcan_run, capsys):
    assert main(["show", str(socketcan_run.out_dir)]) == 0
    out = capsys.readouterr().out
    rec = socketcan_run.record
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
        ({"loop": {"engine": 5}}, "loop.engine"),  # the loop's words are text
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


# -- the module's own: rig.cli.show's sections, called directly ----------------------------------------------------


@pytest.mark.parametrize(
    "value, nd, text",
    [(None, 4, "–"), (True, 4, "True"), (3, 4, "3"), (0.123456, 4, "0.1235"), (0.123456, 2, "0.12"), ("x", 4, "x")],
)
def test_a_number_as_shown(value, nd, text):
    assert show._num(value, nd) == text


def test_microseconds_and_sizes_as_shown():
    assert (show._us(None), show._us("x"), show._us(12.345), show._us(7)) == ("–", "–", "12.3", "7.0")
    assert [show._size(n) for n in (None, 0, 999, 1000, 25_300, 7_200_000, 3_100_000_000)] == [
        "missing", "0 B", "999 B", "1.0 kB", "25.3 kB", "7.2 MB", "3.1 GB"]  # fmt: skip


def test_an_empty_section_is_no_block():
    assert show._criteria([]) == [] and show._metrics({}) == [] and show._loop({}, True) == []
    assert show._timing(None) == [] and show._backend({}) == [] and show._replay(None) == []
    assert show._telemetry(None) == [] and show._events([], 20) == [] and show._error(None) == []
    assert show._files([]) == [] and show._versions({}) == []


def test_criteria_and_metrics_in_the_order_a_reader_looks():
    rows = show._criteria([Measurement(name="s1rms_mm", value=0.0603, max=50.0, outcome="PASS"),
                           Measurement(name="x", value=None, min=1.0, max=2.0, outcome="FAIL")])  # fmt: skip
    assert rows[0] == "criteria" and len(rows) == 2  # a head, then one table
    first, second = rows[1].splitlines()
    assert first.startswith("  ") and first.split() == ["PASS", "s1rms_mm", "0.0603", "max", "50"]
    assert second.split() == ["FAIL", "x", "–", "min", "1,", "max", "2"]
    block = show._metrics({"zzz": 1.0, "du_rms_v": 0.5, "s1rms_mm": 0.06})
    assert block[0] == "metrics"
    names = [ln.split()[0] for ln in block[1].splitlines()]
    assert names == ["s1rms_mm", "du_rms_v", "zzz"]  # the known ones first, in METRIC_ORDER; the rest sorted
    assert names[0] in show.METRIC_ORDER and block[1].splitlines()[0].split()[-1] == "mm"


def test_the_loop_of_a_realtime_run_has_its_lateness():
    lp = {"ticks": 10, "ticks_planned": 12, "missed": 1, "wall_s": 0.01, "speed_factor": 1.0, "cpu_s": 0.005,
          "late_max_us": 80.0, "late_over_50us": 2, "late_over_200us": 0, "late_over_period": 0,
          "late_plus_work_p999_us": 90.0, "late_plus_work_max_us": 95.0, "late_p50_us": 5.0, "late_p99_us": 60.0,
          "late_p999_us": 79.0, "work_p50_us": 3.0, "work_p99_us": 6.0, "work_max_us": 9.0}  # fmt: skip
    lines = show._loop(lp, realtime=True)
    assert lines[:3] == ["loop", "  10 of 12 ticks, 1 missed, 0.01 s wall (1× real time), 0.01 s CPU",
                         "  worst tick 80.0 µs late"]  # fmt: skip
    assert lines[3].startswith("  ticks later than 50 µs / 200 µs / a period: 2 / 0 / 0; late + work")
    assert lines[4] == "  lateness p50 / p99 / p99.9 / max 5.0 / 60.0 / 79.0 / 80.0 µs"
    assert lines[5] == "  work per tick p50 / p99 / max 3.0 / 6.0 / 9.0 µs"
    # lockstep has no deadlines: no lateness lines, even where the figures are there
    assert [ln for ln in show._loop(lp, realtime=False) if "late" in ln] == []


def test_timing_has_its_verdict_and_the_histograms_bins_that_hold_ticks():
    timing = {"within_budget": True, "budget": {"late_max_us": 500, "missed_ticks": 0},
              "late_histogram": {"edges_us": [0, 50, 200], "counts": [990, 0, 3]}}  # fmt: skip
    assert show._timing(timing) == [
        "timing", "  within budget (no tick later than 500 µs, at most 0 missed)",
        "  ticks by lateness (µs)  0–50: 990, ≥ 200: 3"]  # fmt: skip
    assert show._timing({"within_budget": False, "over_budget": ["late"]})[1] == "  OVER BUDGET: late"


def test_backend_replay_telemetry_and_error_lines():
    be = {"name": "can", "interface": "virtual", "channel": "c", "bitrate": 500000, "bus_load": 0.25,
          "counts": {"frames_tx": 3, "stale_ticks": 0}, "bus_log": "bus.log", "bus_log_format": "candump -L",
          "bus_log_time_base": "wall"}  # fmt: skip
    assert show._backend(be) == ["backend  can virtual/c", "  500 kbit/s, bus load 25%", "  frames tx 3, stale ticks 0",
                                 "  bus log bus.log (candump -L), wall"]  # fmt: skip
    rp = {"ticks_compared": 5, "log": "bus.log", "mismatches": 1, "tolerance_v": 0.001, "max_abs_du_v": 0.5,
          "first_mismatch_tick": 3}  # fmt: skip
    assert (
        show._replay(rp)[1]
        == "  5 ticks compared with bus.log: 1 mismatches beyond 0.001 V, max |du| 0.5 V, first at tick 3"
    )
    assert show._telemetry({"mode": "off", "notes": ["n1"]}) == ["telemetry  off: no recording", "  n1"]
    assert show._error({"type": "SafetyTrip", "message": "x"}) == ["error    SafetyTrip: x (traceback in record.json)"]


def test_events_are_the_last_n_or_all_with_zero():
    events = [Event(t_s=i / 10, state="running", message=f"e{i}") for i in range(5)] + [Event(state="done")]
    head, table = show._events(events, 2)
    assert head == "events (last 2 of 6)" and table.split() == ["0.400", "s", "running", "e4", "done"]
    assert show._events(events, 0)[0] == "events" and len(show._events(events, 0)[1].splitlines()) == 6
    assert show._events(events, 6)[0] == "events"


def test_files_and_versions():
    assert show._files([("record.json", 2048), ("run.rrd", None)])[1].split() == ["record.json", "2.0", "kB",
                                                                                    "run.rrd", "missing"]  # fmt: skip
    v = {"rig": "0.2.0", "rig_commit": "0123456789abcdef", "rig_dirty": True, "python": "3.11", "numpy": "2.0"}
    assert show._versions(v) == ["versions rig 0.2.0 (git 0123456789ab, dirty); python 3.11, numpy 2.0"]


def test_show_text_and_json_of_the_same_run(sim_run):
    run_dir = open_run(sim_run.out_dir)
    text = show.show_text(run_dir, max_events=1)
    assert text.splitlines()[0] == f"run      {sim_run.out_dir}"
    assert "         " + f"{run_dir.label} on sim, lockstep" in text
    assert "\n\nevents (last 1 of " in text and "\n\nfiles\n" in text
    assert show.show_json(run_dir)["run_dir"] == str(sim_run.out_dir)


def test_a_running_run_says_how_to_recover_it(sim_run, tmp_path):
    d = tmp_path / "r"
    d.mkdir()
    (d / "record.json").write_text(json.dumps({**sim_run.record, "outcome": "RUNNING"}))
    head = show._head(open_run(d))
    assert head[3].startswith("outcome  RUNNING: ") and "`rig recover DIR` completes the record" in head[4]


def test_the_options_and_their_defaults():
    a = build_parser(["show"]).parse_args(["show", "R"])
    assert (a.run, a.json, a.events) == ("R", False, 20) and a.handler is show.cmd_show


def test_the_head_names_the_unit_under_test_after_the_outcome(sim_run, tmp_path):
    d = tmp_path / "r"
    d.mkdir()
    rec = dict(sim_run.record, uut={"dut": "SN-1", "operator": "alice", "station": None})
    (d / "record.json").write_text(json.dumps(rec))
    head = show._head(open_run(d))
    assert (
        head[3].startswith("outcome  PASS")
        and head[4] == "unit     DUT SN-1 · operator alice · station none (no station file)"
    )
    del rec["uut"]  # a record written before the rig kept it
    (d / "record.json").write_text(json.dumps(rec))
    assert show._head(open_run(d))[4] == "unit     not recorded (written before the rig recorded it)"
