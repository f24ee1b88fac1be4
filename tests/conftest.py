"""Fixtures, and the one process-wide setting the tests need; what tests share otherwise is in helpers.py."""

from __future__ import annotations

import signal

import pytest
from helpers import QUICK, SHORT_PROFILE, RecordingSim, make_profile

from rig.profile.load import load_profile_text
from rig.run.plan import RunRequest
from rig.run.supervisor import run

# `make test &` from a script (a non-interactive shell) starts pytest with SIGINT ignored, and every rig process a
# test starts would inherit that: Python installs no KeyboardInterrupt handler then, and the Ctrl-C tests wait
# forever (seen under the adversarial load check). A caught signal is reset to its default in exec'ed children.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(config, items):
    """``@pytest.mark.system(serial=True)`` (a real-time run, signals at chosen moments): such tests run one at a
    time on one xdist worker (``--dist loadgroup``), beside the other worker's tests but never beside each other —
    two real-time loops would take the same CPU, and a signal's moment is chosen against one process's load."""
    for item in items:
        mark = item.get_closest_marker("system")
        if mark is not None and mark.kwargs.get("serial"):
            item.add_marker(pytest.mark.xdist_group("serial"))


@pytest.fixture
def keep_signal_handlers():
    """SIGINT's and SIGTERM's handlers put back after a test that runs code installing its own (the console script's
    entry, ``python -m rig``), as a process of its own would have kept them to itself."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


@pytest.fixture
def short_profile():
    return load_profile_text(SHORT_PROFILE, "short.yaml")


@pytest.fixture
def short_file(tmp_path):
    """SHORT_PROFILE as a file."""
    p = tmp_path / "short.yaml"
    p.write_text(SHORT_PROFILE)
    return p


@pytest.fixture
def recording_backend():
    """RecordingSim, reset (set ``fail_on_tick`` on it); runs name it as ``RECORDING``. Checks nothing is left open."""
    RecordingSim.instances = []
    RecordingSim.fail_on_tick = None
    yield RecordingSim
    for b in RecordingSim.instances:
        assert b.state == "closed", "a backend was left open"


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    """A 2 s ARNNC run on the sim, once per module."""
    d = tmp_path_factory.mktemp("sim") / "r"
    return run(RunRequest(make_profile(SHORT_PROFILE, QUICK), controller="arnnc", seed=4, out_dir=d, rerun="off"))


@pytest.fixture(scope="module")
def socketcan_run(tmp_path_factory):
    """A 2 s ARC run over the CAN path (virtual bus, in-process emulator), once per module."""
    d = tmp_path_factory.mktemp("can") / "r"
    opts = {"interface": "virtual", "channel": "everyday-can", "emulator": True}
    return run(
        RunRequest(
            make_profile(SHORT_PROFILE, QUICK), controller="arc", backend="socketcan", out_dir=d, backend_options=opts,
            rerun="off",
        )
    )  # fmt: skip
