"""The journal of a run (rig/run/journal.py): its rows come back whatever the outcome."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import pytest
from helpers import RT_MARGINS, SHORT_PROFILE, make_profile, one_line, read_signals, rig

from rig.record import files as records
from rig.run.journal import JOURNAL_FILE
from rig.run.plan import RunRequest
from rig.run.supervisor import run

# ---------------------------------------------------------------------------------------------------------------
# 3. a journal's rows come back whatever the outcome

RT_SETS = ["duration_s=1", "metrics.window_s=0.5", *RT_MARGINS]


@pytest.mark.system(serial=True)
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
    line = one_line(rig("plot", d), 2)
    assert f"the record counts {ticks} ticks" in line and f"rig recover {d}" in line, line
    r = rig("recover", d)
    assert r.returncode == 0 and f"{d}: ERROR — " in r.stdout and f"{ticks} rows recovered" in r.stdout, r.stdout
    rec = json.loads((d / "record.json").read_text())
    assert rec["outcome"] == "ERROR" and rec["outcome_reason"] == res.reason  # the run's own verdict stays
    assert rec["recovered"]["journal_rows"] == ticks and records.SIGNALS_FILE in rec["artifacts"]
    assert len(read_signals(d)["tick"]) == ticks and not (d / JOURNAL_FILE).exists()
    assert rig("export", d).returncode == 0
    assert "nothing to recover" in rig("recover", d).stdout
