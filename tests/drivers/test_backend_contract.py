"""Every registered backend against the contract of drivers/base.py, through the shipped checker."""

from __future__ import annotations

import numpy as np
import pytest

from rig.core.errors import UnknownNameError
from rig.drivers import backend_class, backend_names
from rig.drivers.base import RunSetup
from rig.plant.params import PlantParams
from rig.tools.check.backend import check_backend
from rig.tools.check.report import FAIL, SKIP


@pytest.mark.parametrize("name", backend_names())
def test_every_registered_backend_conforms(name):
    rep = check_backend(name)
    assert rep.ok, rep.format()
    # every shipped backend lets the checker see the safe command arrive at its device
    assert not [c.name for c in rep.checks if c.status == SKIP], rep.format()


def _rollout(name: str, tmp_path, k: int) -> np.ndarray:
    cls = backend_class(name)
    options = cls.conformance_options(tmp_path / f"opts{k}")
    setup = RunSetup(
        plant=PlantParams(),
        period_s=1e-3,
        n_ticks=200,
        seed=3,
        x0_m=-0.05,
        dist_x_m=np.zeros(200),
        options=options,
        run_dir=tmp_path / f"run{k}",
    )
    cls.warm_up()
    rows = []
    with cls.create(setup) as b:
        b.open()
        b.arm()
        for t in range(150):
            rows.append(b.read(t).copy())
            b.write(5.0 + 0.3 * np.sin(t / 20))
    return np.array(rows)


@pytest.mark.parametrize("name", backend_names())
def test_determinism(name, tmp_path):
    """Roll out twice with the same seed and commands: the same measurements (sim, emulator, replay)."""
    assert np.array_equal(_rollout(name, tmp_path, 0), _rollout(name, tmp_path, 1))


@pytest.mark.parametrize("name", backend_names())
def test_describe_names_itself(name, tmp_path):
    cls = backend_class(name)
    setup = RunSetup(
        plant=PlantParams(),
        period_s=1e-3,
        n_ticks=10,
        seed=0,
        x0_m=0.0,
        dist_x_m=np.zeros(10),
        options=cls.conformance_options(tmp_path),
        run_dir=tmp_path / "run",
    )
    with cls.create(setup) as b:
        assert b.describe()["name"] == name


def test_unknown_backend_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="valid backends: " + ", ".join(backend_names())):
        backend_class("nope")


@pytest.mark.parametrize(
    "target, failing",
    [
        ("broken_plugins:NoSafeCommand", "disarm() sends the safe command"),
        ("broken_plugins:BadShape", "read(): float64 measurement of shape (3,)"),
        ("broken_plugins:BadMeasurements", "measurements() after the run gives a list"),
    ],
)
def test_the_checker_catches_a_broken_backend(target, failing):
    rep = check_backend(target)
    assert not rep.ok
    failed = [c for c in rep.checks if c.status == FAIL]
    assert any(c.name.startswith(failing) for c in failed), rep.format()


@pytest.mark.parametrize("name", ["can", "socketcan", "canopen", "dbc"])
@pytest.mark.parametrize(
    "options",
    [
        {"interface": "virtual", "channel": "x", "emulator": True},
        {"interface": "socketcan", "channel": "can0"},
        {"interface": "rig_ipc", "channel": "x"},
        {"interface": "pcan", "channel": "PCAN_USBBUS1", "emulator": True},
    ],
)
def test_the_light_plant_judge_agrees_with_the_backend_classes(name, options):
    from rig.drivers import plant_judge
    from rig.drivers.canopen.emulator import demo_channels

    full = {**options, "node_id": 5, "channels": demo_channels()} if name == "canopen" else dict(options)
    if name == "dbc":
        from rig.drivers.can.device_emulator import demo_options

        full = {**options, **demo_options()}
    judge, cls = plant_judge(name, full), backend_class(name)
    assert judge is not cls  # the light one: no import of python-can needed
    assert judge.real_plant(full) == cls.real_plant(full) and judge.external_plant(full) == cls.external_plant(full)
    # a python-can config file may name the interface: then only the class can judge
    assert plant_judge(name, {**full, "config": "can.ini"}) is cls


@pytest.mark.system  # a fresh interpreter: what rig list imports
def test_rig_list_describes_the_stations_without_importing_python_can():
    import subprocess
    import sys

    code = "\n".join([
        "import io, sys, contextlib",
        "from rig.cli import main",
        "with contextlib.redirect_stdout(io.StringIO()):",
        "    main(['list'])",
        "print('can' in sys.modules, 'canopen' in sys.modules, 'numba' in sys.modules)",
    ])  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.split() == ["False", "False", "False"], r.stdout + r.stderr
