"""The console script (rig/_entry.py): a stop signal during the command's imports ends it quietly with its status."""

from __future__ import annotations

import subprocess
import sys

import pytest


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
