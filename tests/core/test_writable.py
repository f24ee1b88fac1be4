"""Output paths (rig/core/writable.py): one that cannot exist is bad input and creates nothing."""

from __future__ import annotations

from helpers import (
    one_line,
    rig,
)


def test_an_out_that_cannot_exist_is_bad_input_and_creates_nothing(short_file, tmp_path):
    (tmp_path / "afile").write_text("x")
    assert "is a file" in one_line(rig("run", str(short_file), "--out", str(tmp_path / "afile" / "sub")), 2)
    assert "--out /proc/self/x:" in one_line(rig("run", str(short_file), "--out", "/proc/self/x"), 2)
