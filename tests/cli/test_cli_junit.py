"""rig.cli.junit: --junit FILE checked as the arguments are parsed — a directory, a path whose directory cannot be
made, a file the rig cannot write — so a bad path is one line and exit 2 before anything runs or is written."""

from __future__ import annotations

import argparse

import pytest
from helpers import one_line, rig

from rig.cli import junit as cli_junit
from rig.cli.junit import add_junit_arg, junit_path
from rig.cli.parser import Parser


def test_a_file_to_be_made_is_taken_as_given(tmp_path):
    assert junit_path(str(tmp_path / "j.xml")) == tmp_path / "j.xml"
    assert junit_path(str(tmp_path / "new" / "dirs" / "j.xml")) == tmp_path / "new" / "dirs" / "j.xml"
    assert not (tmp_path / "new").exists()  # checked, not made
    (tmp_path / "old.xml").write_text("<old/>")
    assert junit_path(str(tmp_path / "old.xml")) == tmp_path / "old.xml"
    assert (tmp_path / "old.xml").read_text() == "<old/>"  # tried, left as it was


def test_a_directory_is_refused_with_a_file_name_to_give(tmp_path):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        junit_path(str(tmp_path))
    assert str(e.value) == f"{tmp_path}: is a directory; give a file name such as {tmp_path / 'junit.xml'}"


def test_a_path_under_a_file_is_refused(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(argparse.ArgumentTypeError) as e:
        junit_path(str(tmp_path / "f" / "sub" / "j.xml"))
    assert (
        str(e.value)
        == f"{tmp_path / 'f' / 'sub' / 'j.xml'}: its directory cannot be created ({tmp_path / 'f'} is not a directory)"
    )


def test_a_file_the_rig_cannot_write_is_refused_saying_why(tmp_path, monkeypatch):
    # root writes through permission bits: the OS's answer is stubbed (a read-only file system is test_cli.py's)
    monkeypatch.setattr(cli_junit, "cannot_write", lambda path: "Permission denied")
    with pytest.raises(argparse.ArgumentTypeError) as e:
        junit_path(str(tmp_path / "j.xml"))
    assert str(e.value) == f"{tmp_path / 'j.xml'}: cannot write it (Permission denied)"


def test_the_option_says_what_it_writes_and_refuses_in_one_line(tmp_path, capsys):
    p = Parser(prog="cmd")
    add_junit_arg(p, "one case per thing")
    assert p.parse_args([]).junit is None
    assert p.parse_args(["--junit", str(tmp_path / "j.xml")]).junit == tmp_path / "j.xml"
    assert "also write a JUnit XML report (one case per thing)" in p.format_help()
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--junit", str(tmp_path)])
    assert e.value.code == 2
    assert capsys.readouterr().err == (
        f"cmd: error: argument --junit: {tmp_path}: is a directory; give a file name such as "
        f"{tmp_path / 'junit.xml'} (see cmd --help)\n"
    )


@pytest.mark.parametrize(
    "command",
    [
        ["check", "controller", "baseline"],
        ["suite", "paper/suite", "--dry-run"],
        ["compare", "a", "b"],
    ],
)
def test_every_command_that_takes_it_refuses_a_bad_one_before_running(tmp_path, command):
    (tmp_path / "f").write_text("")
    r = rig(*command, "--junit", tmp_path / "f" / "j.xml", cwd=tmp_path)
    assert "argument --junit: " in one_line(r, 2) and "is not a directory" in r.stderr
    assert r.stdout == "" and sorted(p.name for p in tmp_path.iterdir()) == ["f"]
