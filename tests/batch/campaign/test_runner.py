"""The campaign runner (rig/batch/campaign/runner.py): what a command wrote before bad input is removed."""

from __future__ import annotations

import pytest

from rig.batch.campaign.runner import removed_on_bad_input
from rig.core.errors import InputError


def test_what_a_command_wrote_before_bad_input_is_removed_and_nothing_else(tmp_path):
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "mine.txt").write_text("x")
    for d, resume in ((tmp_path / "new", False), (tmp_path / "kept", False), (tmp_path / "resumed", True)):
        d.mkdir(exist_ok=True)
        if resume:
            (d / "rows.jsonl").write_text("")
        with pytest.raises(InputError), removed_on_bad_input(d if d.name != "new" else d / "sub", resume):
            (d / "sub").mkdir()
            (d / "sub" / "campaign.json").write_text("{}")
            raise InputError("the scheduler has no worker")
    assert not (tmp_path / "new" / "sub").exists()
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["mine.txt"]
    assert (tmp_path / "resumed" / "rows.jsonl").exists()
