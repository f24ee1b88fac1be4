"""rig show (rig/cli/show.py): a record as JSON or as text a reader scans, and one line for what is not a run."""

from __future__ import annotations

import json

import pytest
from helpers import rig

from rig.cli import main
from rig.record import files as records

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
