"""Conformance of every registered backend to the contract of drivers/base.py (Gymnasium's check_env idea)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SHORT_PROFILE, make_profile
from drivers import BACKENDS, backend_class, backend_names
from drivers.base import SAFE_COMMAND_V
from rig.errors import BackendStateError, UnknownNameError


def _make(name):
    cls = backend_class(name)
    prof = make_profile(SHORT_PROFILE)
    return cls.create(prof, seed=3, n_ticks=200, dist_x_m=None, x0_m=-0.05, options={})


@pytest.mark.parametrize("name", backend_names())
def test_lifecycle(name):
    b = _make(name)
    assert b.state == "closed"
    with pytest.raises(BackendStateError):
        b.read(0)
    b.open()
    m = b.read(0)
    assert m.shape == (3,) and np.all(np.isfinite(m))
    with pytest.raises(BackendStateError, match="arm"):
        b.write(6.0)
    b.arm()
    b.write(6.0)
    assert b.last_command_v == 6.0
    b.disarm()
    assert b.last_command_v == SAFE_COMMAND_V == b.safe_command()
    with pytest.raises(BackendStateError):
        b.write(6.0)
    b.close()
    b.close()  # idempotent
    assert b.state == "closed"


@pytest.mark.parametrize("name", backend_names())
def test_close_from_armed_writes_the_safe_command(name):
    b = _make(name)
    b.open()
    b.arm()
    b.write(9.0)
    b.close()
    assert b.last_command_v == SAFE_COMMAND_V and b.state == "closed"


@pytest.mark.parametrize("name", backend_names())
def test_determinism(name):
    """Roll out twice with the same seed and commands: the same measurements."""
    out = []
    for _ in range(2):
        b = _make(name)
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
def test_describe_names_itself(name):
    assert _make(name).describe()["name"] == name


def test_unknown_backend_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="valid backends: " + ", ".join(sorted(BACKENDS))):
        backend_class("nope")
