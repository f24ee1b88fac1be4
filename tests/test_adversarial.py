"""Nothing lost under load and faults, round two (issue 19): each defect the second adversarial run and a loaded CI
found on main, as a test that failed there. The numbers in the section titles are the issue's.
"""

from __future__ import annotations

import errno
import json
import resource
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import REPO, SHORT_PROFILE, make_profile, read_signals, rig

from rig.batch.campaign.rows import RowLog
from rig.batch.campaign.spec import METRIC_COLUMNS, SweepSpec
from rig.batch.campaign.sweep import count_points, expand_sweep
from rig.core import metrics
from rig.record import files as records
from rig.run.journal import JOURNAL_FILE
from rig.run.plan import RunRequest
from rig.run.supervisor import run


def _one_line(r, status: int) -> str:
    """The one stderr line of a command that exited ``status`` (no traceback)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == status, r.stdout + r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


# ---------------------------------------------------------------------------------------------------------------
# 10. every metric once, its prefix once


def test_a_record_names_each_metric_once_and_the_true_prefix_once(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    names = set(json.loads((tmp_path / "r" / "record.json").read_text())["metrics"])
    assert names == {*metrics.TRACKING_METRICS, "du_rms_v", "convergence_window_s"}
    assert not [n for n in names if n.startswith("true_true_")]
    assert all(res.record["metrics"][n] is not None for n in metrics.TRACKING_METRICS)  # a sim run has every one
    assert len(METRIC_COLUMNS) == len(set(METRIC_COLUMNS)) and set(METRIC_COLUMNS) == names


def test_tracking_metrics_of_one_signal_are_its_four_names_with_the_prefix():
    t = np.arange(3001) * 1e-3
    out = metrics.tracking_metrics(t, np.full_like(t, 1e-3), 1.0, 0.05, 3.0, prefix="true_")
    assert set(out) == {f"true_{m}" for m in metrics.ERROR_METRICS}


# ---------------------------------------------------------------------------------------------------------------
# 11. minor: a metric is a number or null, never a string


def test_a_relative_error_that_overflows_is_null_not_the_string_inf(tmp_path):
    prof = make_profile(SHORT_PROFILE, ["reference.amplitude_m=1e-320"])
    run(RunRequest(prof, out_dir=tmp_path / "r", rerun="off"))
    m = json.loads((tmp_path / "r" / "record.json").read_text())["metrics"]
    assert m["s1r_pct"] is None and m["true_s1r_pct"] is None
    assert m["s1rms_mm"] is not None
    assert not [k for k, v in m.items() if isinstance(v, str)]


# ---------------------------------------------------------------------------------------------------------------
# 1. a campaign's size is counted before it is built


def _limited_memory(limit_bytes: int):
    """A subprocess's address space capped: the unbounded grid of main fails with a MemoryError there instead of
    taking the machine's memory (23.6 GB and the OOM killer)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return limit


HUGE_GRID = """
schema_version: 1
name: huge
profiles: [{profile}]
sweep:
  grid:
    plant.payload_kg: {{start: 0, stop: 1, num: 100000}}
    plant.params.ps_pa: {{start: 5.0e+5, stop: 7.0e+5, num: 100000}}
"""


@pytest.mark.parametrize("extra", [["--dry-run"], []], ids=["dry-run", "run"])
def test_a_campaign_too_large_to_plan_is_refused_with_its_count_before_anything_is_built(tmp_path, extra):
    f = tmp_path / "huge.yaml"
    f.write_text(HUGE_GRID.format(profile=REPO / "profiles" / "paper" / "sine_025hz.yaml"))
    t0 = time.monotonic()
    r = rig("campaign", f, "--out", tmp_path / "out", *extra, timeout=120, preexec_fn=_limited_memory(2 << 30))
    line = _one_line(r, 2)
    assert line.startswith(f"rig: error: {f}: sweep: 10000000000 points × 1 profiles × 1 controllers × 1 seeds")
    assert "= 10000000000 runs" in line and "is available" in line
    assert time.monotonic() - t0 < 60 and not (tmp_path / "out").exists()


def test_the_count_of_a_sweep_is_the_product_of_its_blocks():
    spec = SweepSpec.model_validate(
        {
            "grid": {"a": [1, 2, 3], "b": {"start": 0, "stop": 1, "num": 5}},
            "zip": {"c": [1, 2], "d": [3, 4]},
            "lhs": {"n": 7, "params": {"e": {"uniform": [0, 1]}}},
        }
    )
    assert count_points(spec) == 3 * 5 * 2 * 7 == len(expand_sweep(spec)[1])
    assert count_points(None) == 1


# ---------------------------------------------------------------------------------------------------------------
# 2. a run that ends at tick 0 costs no report


def _case_file(tmp_path, name: str, sets: dict) -> Path:
    data = yaml.safe_load((REPO / "profiles" / "paper" / f"{name}.yaml").read_text())
    data.update(duration_s=1, metrics={"window_s": 0.5})
    for key, value in sets.items():
        data.setdefault(key, {}).update(value)
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_a_suite_whose_run_ends_at_tick_0_still_writes_its_summaries_junit_and_the_other_figures(tmp_path):
    step = _case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})  # -90 mm at t = 0: trips before a command
    sine = _case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(
        f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{step.name}, {sine.name}]\n"
    )
    out = tmp_path / "out"
    r = rig("suite", tmp_path / "s.yaml", "--out", out, "--junit", tmp_path / "j.xml", "--quiet")
    assert r.returncode == 3, r.stdout + r.stderr  # the tick-0 trip is the bench's (see the exit-status tests)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [x["outcome"] for x in summary["runs"]] == ["ERROR", "PASS"]
    assert (out / "summary.md").is_file() and (tmp_path / "j.xml").is_file()
    assert {"table3.md", "fig_sine_025hz_error.png", "fig_sine_025hz_command.png"} <= set(summary["report"])
    assert "fig_step_error.png" not in summary["report"] and not summary.get("report_errors")


def test_a_figure_that_fails_is_a_stage_error_and_the_summaries_are_written_first(tmp_path, monkeypatch):
    from rig.analysis import plots
    from rig.batch import suite as suites

    def broken(*a, **kw):
        assert (tmp_path / "out" / "summary.json").is_file() and (tmp_path / "j.xml").is_file()
        raise RuntimeError("a figure that cannot be drawn")

    monkeypatch.setattr(plots, "case_error_figure", broken)
    sine = _case_file(tmp_path, "sine_025hz", {})
    (tmp_path / "s.yaml").write_text(f"schema_version: 1\nname: s\ncontrollers: [arc]\nprofiles: [{sine.name}]\n")
    summary = suites.run_suite(
        suites.load_suite(tmp_path / "s.yaml"), ["arc"], tmp_path / "out", progress=False, rerun="off",
        junit=tmp_path / "j.xml",
    )  # fmt: skip
    assert summary["report_errors"] == [
        {"stage": "fig_sine_025hz_error.png", "error": "RuntimeError: a figure that cannot be drawn"}
    ]
    assert "table3.md" in summary["report"] and "fig_sine_025hz_command.png" in summary["report"]
    on_disk = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert on_disk["report_errors"] == summary["report_errors"]
    assert "fig_sine_025hz_error.png: RuntimeError" in (tmp_path / "out" / "summary.md").read_text()
    assert suites.suite_exit_status(summary) == 3  # the runs passed; the tool did not finish its report


def test_plot_of_a_run_without_ticks_is_one_line(tmp_path):
    p = _case_file(tmp_path, "step", {"safety": {"x_limit_m": 0.05}})
    assert rig("run", p, "--rerun", "off", "--out", tmp_path / "r").returncode == 3
    line = _one_line(rig("plot", tmp_path / "r"), 2)
    assert line.startswith(f"rig: error: {tmp_path / 'r'}: the run has no ticks to plot (it ended ERROR at tick 0")


# ---------------------------------------------------------------------------------------------------------------
# 3. a journal's rows come back whatever the outcome

RT_SETS = ["duration_s=1", "metrics.window_s=0.5", "safety.max_late_s=0.5", "safety.max_missed_ticks=400"]


def test_after_a_disk_filled_the_journals_rows_are_recovered_and_the_outcome_kept(tmp_path, monkeypatch):
    real = records.write_parquet

    def full_for_signals(path, columns, metadata=None):
        if Path(path).name == records.SIGNALS_FILE:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, columns, metadata)

    monkeypatch.setattr(records, "write_parquet", full_for_signals)
    d = tmp_path / "r"
    res = run(RunRequest(make_profile(SHORT_PROFILE, RT_SETS), realtime=True, out_dir=d, rerun="off",
                         announce=lambda m: None))  # fmt: skip
    monkeypatch.setattr(records, "write_parquet", real)  # the disk has room again
    assert res.outcome == "ERROR" and "No space left on device" in res.reason
    assert (d / JOURNAL_FILE).is_file() and not (d / records.SIGNALS_FILE).exists()
    ticks = res.record["loop"]["ticks"]
    line = _one_line(rig("plot", d), 2)
    assert f"the record counts {ticks} ticks" in line and f"rig recover {d}" in line, line
    r = rig("recover", d)
    assert r.returncode == 0 and f"{d}: ERROR — " in r.stdout and f"{ticks} rows recovered" in r.stdout, r.stdout
    rec = json.loads((d / "record.json").read_text())
    assert rec["outcome"] == "ERROR" and rec["outcome_reason"] == res.reason  # the run's own verdict stays
    assert rec["recovered"]["journal_rows"] == ticks and records.SIGNALS_FILE in rec["artifacts"]
    assert len(read_signals(d)["tick"]) == ticks and not (d / JOURNAL_FILE).exists()
    assert rig("export", d).returncode == 0
    assert "nothing to recover" in rig("recover", d).stdout


# ---------------------------------------------------------------------------------------------------------------
# 9. a torn last row is mended before the next one is appended


def test_a_row_log_torn_by_a_kill_is_valid_jsonl_again_after_the_next_append(tmp_path):
    log = tmp_path / "rows.jsonl"
    log.write_text('{"key": "a", "outcome": "PASS"}\n{"key": "b", "outcome": "PASS"}\n{"key": "c", "outc')
    rows = RowLog(log)
    rows.add({"key": "d", "outcome": "FAIL"})
    rows.close()
    assert [json.loads(line)["key"] for line in log.read_text().splitlines()] == ["a", "b", "d"]


def test_a_complete_last_row_without_its_newline_is_kept(tmp_path):
    log = tmp_path / "rows.jsonl"
    log.write_text('{"key": "a", "outcome": "PASS"}\n{"key": "b", "outcome": "PASS"}')
    rows = RowLog(log)
    rows.add({"key": "c", "outcome": "FAIL"})
    rows.close()
    assert [json.loads(line)["key"] for line in log.read_text().splitlines()] == ["a", "b", "c"]
