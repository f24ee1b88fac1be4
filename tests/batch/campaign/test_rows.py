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


def test_campaign_parquet_carries_each_columns_unit_and_words_in_its_field_metadata():
    from rig.batch.campaign.rows import ALIASES_KEY, rows_table

    row = {"key": "k1", "point": 0, "profile": "p", "controller": "arc", "seed": 1, "outcome": "PASS"}
    rows = [
        {**row, "s1rms_mm": 0.4, "s1r_pct": 0.5, "wall_s": 2.0, "plant.params.fc_ext_n": 30.0, "true_s1rms_mm": 0.39}
    ]
    t = rows_table(["plant.params.fc_ext_n"], rows)
    meta = {f.name: f.metadata or {} for f in t.schema}
    assert meta["s1rms_mm"][b"unit"] == b"mm" and b"sliding surface" in meta["s1rms_mm"][b"description"]
    assert meta["s1r_pct"][b"unit"] == b"%" and meta["wall_s"][b"unit"] == b"s"
    # the swept column under its SQL name keeps the swept path's unit and says what it is
    assert meta["plant_params_fc_ext_n"] == {b"unit": b"N", b"description": b"swept: plant.params.fc_ext_n"}
    assert meta["true_s1rms_mm"][b"description"] == b"the true position's s1rms_mm"
    assert b"unit" not in meta["controller"] and t.schema.metadata[ALIASES_KEY]
