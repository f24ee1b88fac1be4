"""A campaign's row log (rig/batch/campaign/rows.py): torn rows mended, complete ones kept."""

from __future__ import annotations

import json

from rig.batch.campaign.rows import RowLog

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
