"""Output paths (rig/core/writable.py): one that cannot exist is bad input and creates nothing; the module's answers
name what is in the way, and trying leaves nothing behind."""

from __future__ import annotations

import os
import re

import pytest
from helpers import (
    one_line,
    rig,
)

from rig.core import writable
from rig.core.errors import InputError


def test_an_out_that_cannot_exist_is_bad_input_and_creates_nothing(short_file, tmp_path):
    (tmp_path / "afile").write_text("x")
    assert "is a file" in one_line(rig("run", str(short_file), "--out", str(tmp_path / "afile" / "sub")), 2)
    assert "--out /proc/self/x:" in one_line(rig("run", str(short_file), "--out", "/proc/self/x"), 2)


# -- the module's functions: what they answer, and that trying leaves nothing behind ---------------------------------


def test_a_new_file_in_missing_directories_can_be_written_and_trying_creates_nothing(tmp_path):
    assert writable.cannot_write(tmp_path / "a" / "b" / "j.xml") is None
    assert writable.cannot_write(tmp_path / "j.xml") is None
    assert list(tmp_path.iterdir()) == []  # the probe file is gone, no directory was made


def test_an_existing_file_is_tried_without_changing_it(tmp_path):
    f = tmp_path / "old.xml"
    f.write_text("<testsuites/>")
    os.utime(f, ns=(1_000_000_000, 1_000_000_000))
    assert writable.cannot_write(f) is None and writable.cannot_write(f, replace=True) is None
    assert f.read_text() == "<testsuites/>" and f.stat().st_mtime_ns == 1_000_000_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.xml"]


def test_replacing_a_file_needs_its_directory_to_take_a_new_one(tmp_path, monkeypatch):
    f = tmp_path / "station.yaml"
    f.write_text("x")

    def refused(*a, **k):  # a directory that takes no new file (root cannot be refused by permission bits)
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(writable.tempfile, "mkstemp", refused)
    assert writable.cannot_write(f) is None  # appending to it works
    assert writable.cannot_write(f, replace=True) == "Permission denied"  # an atomic rename over it would not
    assert writable.cannot_write(tmp_path / "new.yaml") == "Permission denied"


def test_what_is_in_the_way_is_named(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    assert writable.cannot_write(tmp_path / "adir") == "not a regular file"
    assert writable.cannot_write(tmp_path / "afile" / "sub" / "j.xml") == f"{tmp_path / 'afile'} is not a directory"
    assert writable.cannot_write_in(tmp_path / "afile") == "not a directory"
    assert (
        writable.cannot_write_in(tmp_path / "afile" / "sub")
        == f"cannot create it ({tmp_path / 'afile'} is not a directory)"
    )
    assert writable.cannot_write_in(tmp_path / "adir") is None
    assert writable.cannot_write_in(tmp_path / "new" / "sub") is None and not (tmp_path / "new").exists()


def test_a_directory_that_takes_no_file_is_told_apart_from_one_that_cannot_be_made():
    # /proc takes no new file, for root too: as the OS says it, after what could not be done
    assert writable.cannot_write_in("/proc").startswith("cannot write in it (")
    assert writable.cannot_write_in("/proc/rig-test/sub").startswith("cannot create it (")
    assert writable.cannot_write("/proc/rig-test.xml") not in (None, "")


def test_make_out_dir_creates_the_directory_or_refuses_naming_the_option(tmp_path):
    out = writable.make_out_dir(tmp_path / "a" / "b")
    assert out == tmp_path / "a" / "b" and out.is_dir() and list(out.iterdir()) == []
    assert writable.make_out_dir(out) == out  # an existing one is fine
    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError, match=rf"^--resume {re.escape(str(tmp_path / 'afile'))}: not a directory$"):
        writable.make_out_dir(tmp_path / "afile", "--resume")
    with pytest.raises(InputError, match=r"^--out /proc/rig-test: cannot create it \("):
        writable.make_out_dir("/proc/rig-test")


def test_a_path_with_a_nul_byte_cannot_be_written(tmp_path):
    # not from a command line (argv holds no NUL), but from a caller of the module: "never raises" and InputError
    assert writable.cannot_write(tmp_path / "a\0b") == "a NUL byte in the path"
    with pytest.raises(InputError, match="a NUL byte in the path"):
        writable.make_out_dir(tmp_path / "a\0b")


def test_the_batch_commands_one_guard_of_their_directory(tmp_path):
    from rig.core.writable import check_batch_dir

    new = tmp_path / "new"
    check_batch_dir(new, "campaign", ("plan.json", "rows.jsonl"))  # a new directory: fine, and nothing made
    assert not new.exists()
    with pytest.raises(InputError, match=r"--resume .*new: no such directory"):
        check_batch_dir(new, "campaign", ("plan.json",), resume=True)
    new.mkdir()
    check_batch_dir(new, "campaign", ("plan.json",))  # empty: fine
    with pytest.raises(InputError, match=r"holds no campaign \(plan.json or rows.jsonl\)"):
        check_batch_dir(new, "campaign", ("plan.json", "rows.jsonl"), resume=True)
    (new / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"--out .*new: exists and is not empty; choose a new directory"):
        check_batch_dir(new, "campaign", ("plan.json",))
    (new / "rows.jsonl").write_text("")
    with pytest.raises(InputError, match=r"holds a campaign already \(rows.jsonl\); continue it with --resume "):
        check_batch_dir(new, "campaign", ("plan.json", "rows.jsonl"))
    check_batch_dir(new, "campaign", ("plan.json", "rows.jsonl"), resume=True)  # what --resume wants
    check_batch_dir(new, "identify", ("rows.jsonl",), replace=True)  # an earlier one's files to be written over
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="exists and is not a directory"):
        check_batch_dir(tmp_path / "file", "tune", ("study.db",))
