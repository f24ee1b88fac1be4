"""The command line's errors: a bug is exit 3 and one line, never a traceback or exit 1."""

from __future__ import annotations

import pytest
from helpers import (
    one_line,
    rig,
)

from rig.cli import main

# ---------------------------------------------------------------------------------------------------------------
# 1. no traceback, no exit 1 for a bug


def test_a_bug_is_exit_3_and_one_line_never_exit_1(monkeypatch, capsys):
    def broken(a):
        raise TypeError("something the rig did not expect")

    import rig.cli.catalog as catalog

    monkeypatch.setattr(catalog, "cmd_list", broken)
    assert main(["list"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "rig: internal error: TypeError: something the rig did not expect (a bug in the rig; please "
        "report it with the command line)"
    ]


def test_bench_refuses_an_infinite_peer():
    assert "--peer-s" in one_line(rig("bench", "--peer-s", "inf"), 2)


@pytest.mark.parametrize(
    "content, words",
    [
        ("{not json", "not valid JSON"),
        ("{}", "no profile.loaded"),
        ("[1, 2]", "expected a JSON object, got list"),
    ],
)
def test_replay_of_a_damaged_record_is_one_line(tmp_path, content, words):
    d = tmp_path / "run"
    d.mkdir()
    (d / "record.json").write_text(content)
    (d / "bus.log").write_text("")
    assert words in one_line(rig("replay", str(d)), 2)
