"""The console script (rig/_entry.py): a stop signal during the command's imports ends it quietly with its status.
Its main() in this process: the quiet handlers in place before the command is imported (in the main thread only),
the command's status returned, and the handler's exit status per signal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

import pytest

import rig.cli
from rig import _entry


@pytest.mark.system(serial=True)
def test_a_stop_signal_while_the_command_imports_ends_it_at_once_with_its_status_and_no_traceback():
    """SIGINT 0.2 s into a campaign under load printed a KeyboardInterrupt traceback from inside typing.py, and
    SIGTERM ended it by the signal (-15): the imports take seconds before rig.cli.main installs its handlers
    (signal_harness.py, seed 28). The console script's entry point, as pyproject.toml declares it, is run with the
    signal arriving as rig.cli is imported."""
    import tomllib

    from helpers import REPO

    entry = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]["rig"]
    module, func = entry.split(":")
    code = (
        "import builtins, os, signal, sys\n"
        "SIG = getattr(signal, sys.argv[1])\n"
        "real = builtins.__import__\n"
        "def imp(name, *a, **k):\n"
        "    if name == 'rig.cli':\n"
        "        builtins.__import__ = real\n"
        "        os.kill(os.getpid(), SIG)\n"
        "        for _ in range(1000): pass\n"
        "    return real(name, *a, **k)\n"
        "import rig\n"  # the package comes first either way (rig/__init__.py)
        "builtins.__import__ = imp\n"
        f"entry = getattr(__import__({module!r}, fromlist=[{func!r}]), {func!r})\n"
        "sys.argv = ['rig', '--version']\n"
        "sys.exit(entry())\n"
    )
    for name, status in (("SIGINT", 130), ("SIGTERM", 143)):
        r = subprocess.run([sys.executable, "-c", code, name], capture_output=True, text=True, timeout=300)
        assert r.returncode == status and "Traceback" not in r.stderr and r.stdout == "", (name, r)


def test_main_puts_the_quiet_handlers_in_place_before_the_command_and_returns_its_status(
    monkeypatch, keep_signal_handlers
):
    seen = {}

    def command():
        seen.update({s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)})
        return 7

    monkeypatch.setattr(rig.cli, "main", command)  # the entry imports it when it runs, after its handlers
    assert _entry.main() == 7
    quiet = _entry._stopped_before_the_command
    assert seen == {signal.SIGINT: quiet, signal.SIGTERM: quiet}


def test_main_outside_the_main_thread_runs_the_command_without_touching_the_handlers(monkeypatch, keep_signal_handlers):
    # signal.signal() raises ValueError outside the main thread: a command started from a thread must still run
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(rig.cli, "main", lambda: 5)
    out = []
    t = threading.Thread(target=lambda: out.append(_entry.main()))
    t.start()
    t.join(timeout=60)
    assert out == [5]
    assert {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} == before


class _Exited(Exception):
    pass


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_signal_before_the_command_exits_at_once_with_its_status(monkeypatch, signum, status):
    def exit_now(code):  # os._exit: no exit handlers, no traceback, nothing printed
        raise _Exited(code)

    monkeypatch.setattr(os, "_exit", exit_now)
    with pytest.raises(_Exited) as e:
        _entry._stopped_before_the_command(signum, None)
    assert e.value.args == (status,)
