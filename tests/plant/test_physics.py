"""Physics of the simulated plant against oracles that do not share its code paths (docs/plant.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig.core.physics import GAMMA, R_J_KGK
from rig.drivers.sim import SimBackend
from rig.plant import kernels as plant
from rig.plant.params import I_G, I_M, PlantParams, pack


def _advance(X, P, u, seconds, h=1e-4):
    work = np.zeros((5, plant.N_STATE))
    plant.rk4_advance(X, P, u, 0.0, 0.0, int(round(seconds / h)), h, work)
    return X


def test_flow_function_regions():
    b, rl = 0.528, 0.999
    assert plant.flow_function(0.3, b, rl) == 1.0
    assert plant.flow_function(b, b, rl) == 1.0
    assert plant.flow_function(1.0, b, rl) == 0.0
    # continuous where the laminar regularisation takes over
    lo = plant.flow_function(rl - 1e-12, b, rl)
    hi = plant.flow_function(rl + 1e-12, b, rl)
    assert abs(lo - hi) < 1e-6
    # monotonic decreasing on (b, 1]
    r = np.linspace(b, 1.0, 2001)
    phi = np.array([plant.flow_function(x, b, rl) for x in r])
    assert np.all(np.diff(phi) <= 1e-15)


def test_edge_flow_reverses_with_the_pressure_drop():
    c1 = 0.040418
    fwd = plant.edge_mass_flow(1e-6, 5e5, 293.0, 2e5, 293.0, c1, 0.528, 0.999)
    rev = plant.edge_mass_flow(1e-6, 2e5, 293.0, 5e5, 293.0, c1, 0.528, 0.999)
    assert fwd > 0 and rev == pytest.approx(-fwd)


def test_closed_centre_equilibrium_is_0807_ps():
    """Equal leakage on all four edges: each chamber settles at 0.8069·ps (docs/plant.md#valve; paper 0.8077)."""
    p = PlantParams(u_null_v=5.0)
    P = pack(p)
    P[I_M] = 1e12  # hold the piston still: only the chambers and the valve matter here
    P[I_G] = 0.0
    X = plant.initial_state(P, 0.0, 0.5)
    X[plant.X_PA] = 0.70 * p.ps_pa  # approach from both sides; the leakage time constant is ~10 s
    X[plant.X_PB] = 0.90 * p.ps_pa
    _advance(X, P, 5.0, 45.0)
    for idx in (plant.X_PA, plant.X_PB):
        assert X[idx] / p.ps_pa == pytest.approx(0.807, rel=5e-3)
    # and the analytic value of the flow balance ps·φ(p/ps) = p·φ(p0/p)
    pe = X[plant.X_PA]
    lhs = p.ps_pa * plant.flow_function(pe / p.ps_pa, p.b_crit, p.r_lam)
    rhs = pe * plant.flow_function(p.p0_pa / pe, p.b_crit, p.r_lam)
    assert lhs == pytest.approx(rhs, rel=1e-3)


def test_closed_chambers_follow_the_adiabatic_law():
    """No leakage, no heat transfer: p·V^γ and T·V^(γ−1) stay constant while the piston oscillates."""
    p = PlantParams(alk_m2=0.0, heat_transfer_w_m2k=0.0, u_null_v=5.0)
    P = pack(p)
    X = plant.initial_state(P, 0.0, 0.8)
    X[plant.X_PA] += 0.5e5  # off balance: the piston bounces on the two gas springs
    sa, sb = p.sa_m2, p.sb_m2

    def invariants(X):
        va = p.v0a_m3 + sa * (p.stroke_m / 2 + X[plant.X_X])
        vb = p.v0b_m3 + sb * (p.stroke_m / 2 - X[plant.X_X])
        return np.array(
            [
                X[plant.X_PA] * va**GAMMA,
                X[plant.X_PB] * vb**GAMMA,
                X[plant.X_TA] * va ** (GAMMA - 1),
                X[plant.X_TB] * vb ** (GAMMA - 1),
            ]
        )

    before = invariants(X)
    x_seen = []
    for _ in range(50):
        _advance(X, P, 5.0, 0.01)
        x_seen.append(X[plant.X_X])
        np.testing.assert_allclose(invariants(X), before, rtol=1e-6)
    assert max(x_seen) - min(x_seen) > 1e-3, "the piston should have moved"


def _chamber_mass(X, p, chamber):
    if chamber == "a":
        v = p.v0a_m3 + p.sa_m2 * (p.stroke_m / 2 + X[plant.X_X])
        return X[plant.X_PA] * v / (R_J_KGK * X[plant.X_TA])
    v = p.v0b_m3 + p.sb_m2 * (p.stroke_m / 2 - X[plant.X_X])
    return X[plant.X_PB] * v / (R_J_KGK * X[plant.X_TB])


@pytest.mark.parametrize("u_v", [2.0, 4.9, 5.0, 5.6, 8.5])
def test_mass_balance_of_the_four_edges(u_v):
    """d(mass in each chamber)/dt from the pressure and temperature equations equals the edge flows."""
    p = PlantParams()
    P = pack(p)
    rng = np.random.default_rng(3)
    for _ in range(20):
        X = plant.initial_state(P, rng.uniform(-0.09, 0.09), 0.8)
        X[plant.X_V] = rng.uniform(-0.3, 0.3)
        X[plant.X_PA] = rng.uniform(1.2e5, 5.9e5)
        X[plant.X_PB] = rng.uniform(1.2e5, 5.9e5)
        X[plant.X_TA] = rng.uniform(270, 320)
        X[plant.X_TB] = rng.uniform(270, 320)
        X[plant.X_XI] = rng.uniform(-1, 1)
        dX = np.zeros(plant.N_STATE)
        plant.rhs(X, P, u_v, 0.0, 0.0, dX)
        h = 1e-7
        X2 = X + h * dX
        dma = (_chamber_mass(X2, p, "a") - _chamber_mass(X, p, "a")) / h
        dmb = (_chamber_mass(X2, p, "b") - _chamber_mass(X, p, "b")) / h
        xi = X[plant.X_XI]
        a_pos = plant.edge_area(xi, p.amax_m2, p.alk_m2, p.overlap, p.shape_exp)
        a_neg = plant.edge_area(-xi, p.amax_m2, p.alk_m2, p.overlap, p.shape_exp)
        c1 = math.sqrt(GAMMA / R_J_KGK * (2 / (GAMMA + 1)) ** ((GAMMA + 1) / (GAMMA - 1)))
        args = (c1, p.b_crit, p.r_lam)
        ts = p.t_supply_k
        m1 = plant.edge_mass_flow(a_pos, p.ps_pa, ts, X[plant.X_PA], X[plant.X_TA], *args)
        m2 = plant.edge_mass_flow(a_neg, X[plant.X_PA], X[plant.X_TA], p.p0_pa, ts, *args)
        m3 = plant.edge_mass_flow(a_neg, p.ps_pa, ts, X[plant.X_PB], X[plant.X_TB], *args)
        m4 = plant.edge_mass_flow(a_pos, X[plant.X_PB], X[plant.X_TB], p.p0_pa, ts, *args)
        assert dma == pytest.approx(m1 - m2, rel=1e-4, abs=1e-9)
        assert dmb == pytest.approx(m3 - m4, rel=1e-4, abs=1e-9)


def test_rk4_step_halving_changes_position_by_less_than_005_mm():
    p = PlantParams()
    out = []
    for h in (1e-4, 5e-5):
        P = pack(p)
        X = plant.initial_state(P, -0.05, p.pb0_over_ps)
        work = np.zeros((5, plant.N_STATE))
        xs = []
        n = int(round(1e-3 / h))
        for k in range(2000):
            u = 5.0 + 1.2 * math.sin(2 * math.pi * 1.0 * k * 1e-3)
            plant.rk4_advance(X, P, u, 0.0, 0.0, n, h, work)
            xs.append(X[plant.X_X])
        out.append(np.array(xs))
    assert np.ptp(out[0]) > 0.02, "the test should move the piston"
    assert np.max(np.abs(out[0] - out[1])) < 0.05e-3


def _measure(seed, n=500):
    b = SimBackend(PlantParams(), 1e-3, n, seed, -0.05)
    b.open()
    b.arm()
    rows = []
    for k in range(n):
        rows.append(b.read(k).copy())
        b.write(5.0 + 0.5 * math.sin(k * 0.01))
    b.close()
    return np.array(rows)


def test_seeds_give_identical_or_different_noise():
    a, b, c = _measure(1), _measure(1), _measure(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:, 1], c[:, 1])


def test_sensor_quantisation_steps():
    m = _measure(4)
    q = m[:, 0] / 75e-6
    np.testing.assert_allclose(q, np.round(q), atol=1e-6)
    qp = m[:, 1] / 50.0
    np.testing.assert_allclose(qp, np.round(qp), atol=1e-6)


def test_sensor_disturbance_is_added_to_the_potentiometer_only():
    n = 300
    d = np.zeros(n + 1)
    d[100:200] = 0.01
    clean = SimBackend(PlantParams(), 1e-3, n, 5, 0.0)
    dist = SimBackend(PlantParams(), 1e-3, n, 5, 0.0, d)
    out = []
    for b in (clean, dist):
        b.open()
        b.arm()
        rows = [b.read(k).copy() for k in range(n)]
        b.close()
        out.append(np.array(rows))
    diff = out[1][:, 0] - out[0][:, 0]
    assert np.allclose(diff[100:200], 0.01, atol=1e-4)
    assert np.allclose(diff[:100], 0) and np.allclose(diff[200:], 0)
    assert np.array_equal(out[0][:, 1:], out[1][:, 1:])


def test_gravity_pulls_a_load_down_with_the_valve_centred():
    """Chambers balanced for the bare piston, then 20 kg on a vertical rod with the valve at its null: the piston
    sinks and the load compresses chamber A (gravity acts towards −x, sign conventions of docs/plant.md)."""
    bare = PlantParams()
    loaded = PlantParams(payload_kg=20.0)
    X = plant.initial_state(pack(bare), 0.0, bare.pb0_over_ps)
    pa0 = X[plant.X_PA]
    _advance(X, pack(loaded), loaded.u_null_v, 0.3)
    assert X[plant.X_X] < -0.005
    assert X[plant.X_PA] > pa0 + 0.2e5  # the gas spring of chamber A takes the load


def test_valve_below_5_v_retracts_and_above_extends_against_a_load():
    p = PlantParams(payload_kg=20.0)
    P = pack(p)
    X = plant.initial_state(P, 0.0, p.pb0_over_ps)
    _advance(X, P, 3.0, 0.3)  # u < 5: A vents, B fills: retract
    assert X[plant.X_X] < -0.02
    Y = plant.initial_state(P, 0.0, p.pb0_over_ps)
    _advance(Y, P, 7.0, 0.3)  # u > 5: extend
    assert Y[plant.X_X] > 0.02


def test_end_stop_holds_the_piston_near_the_stroke_end():
    p = PlantParams()
    P = pack(p)
    X = plant.initial_state(P, 0.0, p.pb0_over_ps)
    _advance(X, P, 10.0, 1.0)
    assert p.stroke_m / 2 < X[plant.X_X] < p.stroke_m / 2 + 1e-3
    assert abs(X[plant.X_V]) < 1e-3
