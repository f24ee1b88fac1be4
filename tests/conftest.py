"""Fixtures, and the one process-wide setting the tests need; what tests share otherwise is in helpers.py."""

from __future__ import annotations

import signal

import pytest
from helpers import SHORT_PROFILE, RecordingSim

from rig.profile.load import load_profile_text

# `make test &` from a script (a non-interactive shell) starts pytest with SIGINT ignored, and every rig process a
# test starts would inherit that: Python installs no KeyboardInterrupt handler then, and the Ctrl-C tests wait
# forever (seen under the adversarial load check). A caught signal is reset to its default in exec'ed children.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def short_profile():
    return load_profile_text(SHORT_PROFILE, "short.yaml")


@pytest.fixture
def recording_backend():
    """RecordingSim, reset (set ``fail_on_tick`` on it); runs name it as ``RECORDING``. Checks nothing is left open."""
    RecordingSim.instances = []
    RecordingSim.fail_on_tick = None
    yield RecordingSim
    for b in RecordingSim.instances:
        assert b.state == "closed", "a backend was left open"
