"""The ``rig`` console script: a stop signal during the command's imports ends it at once, quietly.

The imports of a command take seconds on a loaded machine before :func:`rig.cli.main` installs its handlers; a
SIGINT meanwhile printed a KeyboardInterrupt traceback from deep inside an import (typing, pydantic), and a SIGTERM
ended the process by the signal (-15) instead of its status. Nothing has started yet, so there is nothing to clean
up: the process exits with the signal's status (130, 143) and no output. Only what the standard library has loaded
already is imported here.
"""

from __future__ import annotations

import os
import signal
import threading


def _stopped_before_the_command(signum: int, frame: object) -> None:
    os._exit(128 + signum)


def main() -> int:
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, _stopped_before_the_command)
    from rig.cli import main as command  # its main() installs the command's own handlers first thing

    return command()
