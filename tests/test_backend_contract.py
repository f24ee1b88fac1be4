"""Conformance of every registered backend to the contract of drivers/base.py (Gymnasium's check_env idea)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SHORT_PROFILE, make_profile
from drivers import BACKENDS, backend_class, backend_names
from drivers.base import SAFE_COMMAND_V
from rig.errors import BackendStateError, UnknownNameError


_channels = iter(range(10**6))


def _options(name, tmp_path):
    """What each registered backend needs to run here; a new backend must add itself (the test below fails)."""
    if name == "sim":
        return {}
    if name == "socketcan":
        return {"interface": "virtual", "channel": f"contract-{next(_channels)}", "emulator": True}
    if name == "replay":
        return {"log": str(recorded_log(tmp_path))}
    raise AssertionError(f"no conformance setup for backend {name!r}: add one to _options")


_LOG = {}


def recorded_log(tmp_path):
    """A bus.log of a short CAN run, made once per session."""
    if "log" not in _LOG:
        from rig.supervisor import RunRequest, run

        prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"])
        res = run(RunRequest(prof, backend="socketcan", out_dir=tmp_path / "rec", seed=3,
                             backend_options={"interface": "virtual", "channel": "contract-rec", "emulator": True}))
        assert res.outcome == "PASS", res.reason
        _LOG["log"] = res.out_dir / "bus.log"
    return _LOG["log"]


@pytest.fixture
def make(tmp_path):
    made = []

    def _make(name, n_ticks=200):
        cls = backend_class(name)
        prof = make_profile(SHORT_PROFILE)
        b = cls.create(prof, seed=3, n_ticks=n_ticks, dist_x_m=None, x0_m=-0.05, options=_options(name, tmp_path),
                       run_dir=tmp_path / f"run{len(made)}")
        made.append(b)
        return b

    yield _make
    for b in made:
        b.close()


@pytest.mark.parametrize("name", backend_names())
def test_lifecycle(name, make):
    b = make(name)
    assert b.state == "closed"
    with pytest.raises(BackendStateError):
        b.read(0)
    b.open()
    m = b.read(0)
    assert m.shape == (3,) and np.all(np.isfinite(m)) and 1e4 < m[1] < 7e5
    with pytest.raises(BackendStateError, match="arm"):
        b.write(6.0)
    b.arm()
    b.write(6.0)
    b.read(1)
    assert b.last_command_v == 6.0
    b.disarm()
    assert b.last_command_v == SAFE_COMMAND_V == b.safe_command()
    with pytest.raises(BackendStateError):
        b.write(6.0)
    b.close()
    b.close()  # idempotent
    assert b.state == "closed"


@pytest.mark.parametrize("name", backend_names())
def test_close_from_armed_writes_the_safe_command(name, make):
    b = make(name)
    b.open()
    b.arm()
    b.write(9.0)
    b.close()
    assert b.last_command_v == SAFE_COMMAND_V and b.state == "closed"


@pytest.mark.parametrize("name", backend_names())
def test_determinism(name, make):
    """Roll out twice with the same seed and commands: the same measurements."""
    out = []
    for _ in range(2):
        b = make(name)
        b.open()
        b.arm()
        rows = []
        for k in range(150):
            rows.append(b.read(k).copy())
            b.write(5.0 + 0.3 * np.sin(k / 20))
        b.close()
        out.append(np.array(rows))
    assert np.array_equal(out[0], out[1])


@pytest.mark.parametrize("name", backend_names())
def test_describe_names_itself(name, make):
    assert make(name).describe()["name"] == name


def test_unknown_backend_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="valid backends: " + ", ".join(sorted(BACKENDS))):
        backend_class("nope")
