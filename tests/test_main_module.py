"""``python -m rig`` (rig/__main__.py) is the ``rig`` command: the same entry, its exit status the process's.

Importing rig/__main__.py runs the command (that is all it does), so it is run as ``python -m`` runs it: by
``runpy`` in this process, the entry's command replaced, and as a process of its own."""

from __future__ import annotations

import runpy
import signal
import subprocess
import sys

import pytest
from helpers import rig_env

import rig.cli
from rig import _entry
from rig.core.provenance import version_line


def _run_as_main(monkeypatch, *argv):
    monkeypatch.setattr(sys, "argv", ["rig", *argv])
    with pytest.raises(SystemExit) as e:
        runpy.run_module("rig", run_name="__main__", alter_sys=True)
    return e.value.code


def test_python_m_rig_exits_with_the_commands_status(monkeypatch, keep_signal_handlers):
    seen = []

    def command():
        seen.append((sys.argv[1:], signal.getsignal(signal.SIGTERM)))
        return 3

    monkeypatch.setattr(rig.cli, "main", command)
    assert _run_as_main(monkeypatch, "run", "x.yaml") == 3
    # the console script's entry ran it: its quiet handler was in place while the command was imported
    assert seen == [(["run", "x.yaml"], _entry._stopped_before_the_command)]


def test_python_m_rig_version_in_process(monkeypatch, capsys, keep_signal_handlers):
    assert _run_as_main(monkeypatch, "--version") == 0
    assert capsys.readouterr().out == version_line() + "\n"


def _python_m_rig(tmp_path, *args):
    # from a directory of no importance: python -m puts the working directory on sys.path
    return subprocess.run(
        [sys.executable, "-m", "rig", *args], cwd=tmp_path, env=rig_env(), capture_output=True, text=True, timeout=300
    )


@pytest.mark.system
def test_python_m_rig_is_the_rig_command_in_a_process_of_its_own(tmp_path):
    r = _python_m_rig(tmp_path, "--version")
    assert (r.returncode, r.stdout, r.stderr) == (0, version_line() + "\n", "")
    r = _python_m_rig(tmp_path, "show", tmp_path / "missing")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == f"rig: error: {tmp_path / 'missing'}: no such run directory\n"
