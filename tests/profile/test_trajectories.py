"""The excitation and point-to-point references: analytic derivatives against finite differences, the table's
round trip, Schroeder phases, periods, stroke checks and one-line errors; the controllers on an aperiodic one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig.controllers.backstepping.laws import rbf_centres
from rig.core.errors import ProfileError
from rig.profile import trajectories
from rig.profile.load import load_profile, load_profile_text
from rig.profile.reference import amplitude_m, evaluate, period_s, trajectory
from rig.run.plan import RunRequest
from rig.run.supervisor import run

HEAD = """
schema_version: 1
name: ref
duration_s: {dur}
metrics: {{window_s: 1}}
"""


def prof(ref: str, dur: float = 10, extra: str = "", source: str = "p.yaml"):
    return load_profile_text(HEAD.format(dur=dur) + f"reference: {ref}\n" + extra, source)


KINDS = {
    "chirp_linear": "{kind: chirp, amplitude_m: 0.05, f0_hz: 0.2, f1_hz: 3.0, sweep: linear, sweep_s: 8}",
    "chirp_log": "{kind: chirp, amplitude_m: 0.05, f0_hz: 0.2, f1_hz: 3.0, sweep: log, sweep_s: 8}",
    "multisine": "{kind: multisine, offset_m: 0.01, components: [{frequency_hz: 0.3, amplitude_m: 0.02, phase_rad: 1},"
    " {frequency_hz: 1.1, amplitude_m: 0.01}]}",
    "multisine_schroeder_fade": "{kind: multisine, phases: schroeder, fade_in_s: 2, components: "
    "[{frequency_hz: 0.2, amplitude_m: 0.02}, {frequency_hz: 0.6, amplitude_m: 0.015}, "
    "{frequency_hz: 1.4, amplitude_m: 0.01}]}",
    "trapezoid": "{kind: trapezoid, positions_m: [-0.05, 0.04, 0.0], dwell_s: [0.5, 1.0, 0.3], v_max_mps: 0.1, "
    "a_max_mps2: 0.8, j_max_mps3: 15}",
    "trapezoid_short_moves": "{kind: trapezoid, positions_m: [0.0, 0.002, -0.001], dwell_s: 0.2, repeat: true}",
}


def _fd_check(ref, t, h=1e-5, breakpoints=None):
    """Central differences of each derivative against the next one, away from any jerk switch."""
    f0 = evaluate(ref, t)
    fp = evaluate(ref, t + h)
    fm = evaluate(ref, t - h)
    keep = np.ones(len(t), dtype=bool)
    if breakpoints is not None and len(breakpoints):
        keep = np.min(np.abs(np.mod(t[:, None], ref.plan.period_s or np.inf) - breakpoints[None, :]), axis=1) > 3 * h
    for d in range(3):
        fd = (fp[keep, d] - fm[keep, d]) / (2 * h)
        exact = f0[keep, d + 1]
        scale = max(1e-9, float(np.max(np.abs(exact))))
        err = float(np.max(np.abs(fd - exact))) / scale
        assert err < 1e-5, f"derivative {d + 1}: relative error {err:.2e}"
    return f0


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_derivatives_match_finite_differences(kind):
    p = prof(KINDS[kind])
    ref = p.spec.reference
    t = np.linspace(0.013, 9.97, 4001)
    bp = ref.plan.breakpoints_s if kind.startswith("trapezoid") else None
    f0 = _fd_check(ref, t, breakpoints=bp)
    assert np.all(np.isfinite(f0))


def test_table_round_trips_a_sampled_sinusoid(tmp_path):
    ts = np.arange(0, 12.0 + 1e-9, 0.01)  # 100 Hz table of a 0.25 Hz sinusoid
    w = 2 * math.pi * 0.25
    a = 0.06
    (tmp_path / "sine.csv").write_text("t_s,x_m\n" + "".join(f"{float(t)!r},{a * math.sin(w * t)!r}\n" for t in ts))
    (tmp_path / "p.yaml").write_text(HEAD.format(dur=10) + "reference: {kind: table, file: sine.csv}\n")
    p = load_profile(tmp_path / "p.yaml")
    t = np.linspace(0.5, 9.5, 2000)
    got = evaluate(p.spec.reference, t)
    want = np.column_stack(
        [a * np.sin(w * t), a * w * np.cos(w * t), -a * w**2 * np.sin(w * t), -a * w**3 * np.cos(w * t)]
    )
    for d, tol in enumerate((1e-9, 1e-7, 1e-5, 1e-3)):
        err = np.max(np.abs(got[:, d] - want[:, d])) / np.max(np.abs(want[:, d]))
        assert err < tol, f"derivative {d}: relative error {err:.2e}"
    _fd_check(p.spec.reference, t)
    # the resolved file and its hash are in the profile (a record replays it, or refuses a changed file)
    assert p.spec.reference.file == str((tmp_path / "sine.csv").resolve())
    assert len(p.spec.reference.sha256) == 64
    # and a Parquet table gives the same
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"time": ts, "pos": a * np.sin(w * ts)}), tmp_path / "sine.parquet")
    (tmp_path / "q.yaml").write_text(
        HEAD.format(dur=10) + "reference: {kind: table, file: sine.parquet, time_column: time, position_column: pos}\n"
    )
    q = load_profile(tmp_path / "q.yaml")
    assert np.allclose(evaluate(q.spec.reference, t), got, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "rows, extra, expect",
    [
        (None, "", "no such table file 'missing.csv'"),
        ("t_s,x_m\n0,0\n1,0\n0.5,0\n2,0\n3,0\n4,0\n5,0\n", "", "data row 3 has t = 0.5 s after 1 s"),
        ("t_s,x_m\n" + "".join(f"{i},{0.15 if i == 3 else 0}\n" for i in range(12)), "", "outside the stroke"),
        ("t_s,x_m\n" + "".join(f"{i},0\n" for i in range(8)), "", "the table ends at t = 7 s, before duration_s"),
        ("t,x\n" + "".join(f"{i},0\n" for i in range(12)), "", "no column 't_s' (columns: t, x)"),
        ("t_s,x_m\n" + "".join(f"{i + 1},0\n" for i in range(12)), "", "must start at t = 0"),
    ],
)
def test_bad_tables_are_one_line(tmp_path, rows, extra, expect):
    if rows is not None:
        (tmp_path / "missing.csv").write_text(rows)
    (tmp_path / "p.yaml").write_text(HEAD.format(dur=10) + "reference: {kind: table, file: missing.csv}\n" + extra)
    with pytest.raises(ProfileError) as e:
        load_profile(tmp_path / "p.yaml")
    msg = str(e.value)
    assert "\n" not in msg and expect in msg, msg
    assert msg.startswith(str(tmp_path / "p.yaml")) and "reference" in msg


def test_a_changed_table_is_refused(tmp_path):
    (tmp_path / "a.csv").write_text("t_s,x_m\n" + "".join(f"{i},0\n" for i in range(12)))
    p = load_profile_text(HEAD.format(dur=10) + f"reference: {{kind: table, file: {tmp_path / 'a.csv'}}}\n", "p.yaml")
    digest = p.spec.reference.sha256
    (tmp_path / "a.csv").write_text("t_s,x_m\n" + "".join(f"{i},0.001\n" for i in range(12)))
    with pytest.raises(ProfileError, match="has changed since"):
        load_profile_text(
            HEAD.format(dur=10) + f"reference: {{kind: table, file: {tmp_path / 'a.csv'}, sha256: {digest}}}\n", "p"
        )


def test_schroeder_phases_and_crest_factor():
    n = 8
    ph = trajectories.schroeder_phases(np.ones(n))
    k = np.arange(1, n + 1)
    assert np.allclose(np.mod(ph - (-math.pi * k * (k - 1) / n), 2 * math.pi), 0, atol=1e-12) or np.allclose(
        np.cos(ph), np.cos(-math.pi * k * (k - 1) / n)
    )
    f = 0.1 * k
    t = np.linspace(0, 10, 20001)  # one period of the 0.1 Hz base
    zero = trajectories.multisine(t, f, np.ones(n), np.zeros(n), 0.0, 0.0)[:, 0]
    schr = trajectories.multisine(t, f, np.ones(n), ph, 0.0, 0.0)[:, 0]
    crest = lambda y: np.max(np.abs(y)) / np.sqrt(np.mean(y * y))  # noqa: E731
    assert crest(schr) < 2.0 < 0.7 * crest(zero)


def test_periods_of_the_new_kinds():
    assert period_s(prof(KINDS["chirp_log"]).spec.reference) is None
    ms = prof(KINDS["multisine"]).spec.reference
    assert period_s(ms, 100.0) == pytest.approx(10.0)  # 0.3 and 1.1 Hz: harmonics 3 and 11 of 0.1 Hz
    assert period_s(ms, 5.0) is None  # a period longer than the run is no period
    assert period_s(prof(KINDS["multisine_schroeder_fade"]).spec.reference, 100.0) is None  # it fades in
    tr = prof(KINDS["trapezoid_short_moves"]).spec.reference
    assert period_s(tr) == pytest.approx(tr.plan.period_s) and tr.plan.period_s > 0.6
    assert period_s(prof(KINDS["trapezoid"]).spec.reference) is None


def test_trapezoid_reaches_each_position_within_its_limits():
    p = prof(KINDS["trapezoid"], dur=12)
    ref = p.spec.reference
    t = np.arange(0, 12, 1e-4)
    r = evaluate(ref, t)
    assert np.max(np.abs(r[:, 1])) <= 0.1 + 1e-12
    assert np.max(np.abs(r[:, 2])) <= 0.8 + 1e-9
    assert np.max(np.abs(r[:, 3])) <= 15 + 1e-9
    assert r[0, 0] == -0.05 and r[-1, 0] == 0.0 and np.all(r[-1, 1:] == 0)
    assert np.any(np.abs(r[:, 0] - 0.04) < 1e-15)  # dwells exactly at the middle target
    assert np.all(np.diff(r[:, 0][t < 0.5]) == 0)  # the first dwell


def test_new_kinds_outside_the_stroke_are_refused():
    with pytest.raises(ProfileError, match=r"reference: reaches x = 120\.0 mm.*outside the stroke ±100 mm"):
        prof("{kind: chirp, amplitude_m: 0.1, f0_hz: 0.2, f1_hz: 1, offset_m: 0.02}")
    with pytest.raises(ProfileError, match=r"reaches x = .* at t = .* s, outside the stroke"):
        prof("{kind: trapezoid, positions_m: [0, 0.11]}")
    with pytest.raises(ProfileError, match="components.1.phase_rad: not allowed with phases: schroeder"):
        prof(
            "{kind: multisine, phases: schroeder, components: [{frequency_hz: 0.2, amplitude_m: 0.01}, "
            "{frequency_hz: 0.4, amplitude_m: 0.01, phase_rad: 1}]}"
        )
    with pytest.raises(ProfileError, match="dwell_s: give one value or one per position"):
        prof("{kind: trapezoid, positions_m: [0, 0.01, 0.02], dwell_s: [1, 2]}")


def test_chirp_sweeps_the_run_by_default_and_is_aperiodic_for_the_controllers(tmp_path):
    p = prof("{kind: chirp, amplitude_m: 0.05, f0_hz: 0.2, f1_hz: 1.5}", dur=6)
    assert p.spec.reference.sweep_s == 6.0
    traj = trajectory(p.spec.reference, 6.0)
    assert traj.period_s is None and traj.span_s == 6.0
    centres = rbf_centres(traj, 48)
    x = evaluate(p.spec.reference, np.linspace(0, 6, 6001))
    # spread over the whole run: the centres reach the late, fast part of the sweep
    assert np.max(np.abs(centres[:, 1])) > 0.8 * np.max(np.abs(x[:, 1]))
    assert amplitude_m(p.spec.reference) == 0.05
    res = run(RunRequest(p, controller="arnnc", out_dir=tmp_path / "run", rerun="off"))
    assert res.outcome == "PASS", res.reason
    assert res.record["metrics"]["convergence_window_s"] == 2.0  # aperiodic: the default window
    assert res.record["metrics"]["s1rms_mm"] < 5.0
