"""The physics' standard constants (rig/core/constants.py): their values, the same objects through rig.core.physics,
and a plant's parameters importable without numba."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from rig.core import constants, physics


def test_the_choked_flow_constant_is_the_ideal_gas_formula_for_air():
    # C1 = sqrt(γ/R · (2/(γ+1))^((γ+1)/(γ−1))), γ = 1.4, R = 287 J/(kg·K): 0.0404 sqrt(K)·s/m (ISO 6358)
    assert constants.GAMMA == 1.4 and constants.R_J_KGK == 287.0
    assert constants.C1_SQRTK_S_M == pytest.approx(0.040418, abs=1e-6)
    assert constants.C1_SQRTK_S_M == pytest.approx(math.sqrt(1.4 / 287.0 * (2.0 / 2.4) ** (2.4 / 0.4)), rel=1e-15)


def test_physics_gives_the_same_constants():
    for name in ("C1_SQRTK_S_M", "G_MPS2", "GAMMA", "P_ATM_PA", "PA_PER_BAR", "R_J_KGK"):
        assert getattr(physics, name) == getattr(constants, name), name


@pytest.mark.system
def test_a_plants_parameters_import_no_numba():
    code = "import sys, rig.plant.params; print('numba' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stdout + r.stderr
