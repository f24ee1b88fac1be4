"""The compiled lockstep loop: the Python loop's signals byte for byte over the paper suite, the same ends (interlock,
non-finite command, an exception, Ctrl-C) with the same rows, and the runs it refuses with the reason."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from helpers import RECORDING, REPO, make_profile, one_line, rig

from rig.controllers.backstepping import DRC
from rig.controllers.backstepping.layout import K3
from rig.controllers.baseline import BaselineController
from rig.core.errors import InputError, InterlockTrip
from rig.drivers.sim import SimBackend
from rig.plant.params import PlantParams
from rig.profile.load import load_profile
from rig.run import compiled
from rig.run.buffers import Buffers
from rig.run.layout import SignalLayout
from rig.run.loop import Interlocks, refusal, run_loop
from rig.run.pacing import Lockstep
from rig.run.plan import RunRequest
from rig.run.supervisor import run

SUITE = yaml.safe_load((REPO / "profiles" / "paper" / "suite.yaml").read_text())
CASES = [REPO / "profiles" / "paper" / name for name in SUITE["profiles"]]
CONTROLLERS = tuple(SUITE["controllers"])


def test_the_paper_suite_is_eight_cases_and_five_controllers():
    assert len(CASES) == 8 and len(CONTROLLERS) == 5


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_signals_are_byte_identical_to_the_python_loop(case, tmp_path):
    prof = load_profile(case)
    for ctl in CONTROLLERS:
        out = {}
        for engine in ("python", "compiled"):
            d = tmp_path / f"{ctl}-{engine}"
            res = run(RunRequest(prof, controller=ctl, seed=1, out_dir=d, rerun="off", loop_engine=engine))
            assert res.record["loop"]["engine"] == engine
            out[engine] = (d, res)
        (dp, rp), (dc, rc) = out["python"], out["compiled"]
        assert (dc / "signals.parquet").read_bytes() == (dp / "signals.parquet").read_bytes(), (case.stem, ctl)
        assert rc.record["metrics"] == rp.record["metrics"], (case.stem, ctl)
        assert (rc.outcome, rc.reason) == (rp.outcome, rp.reason)
        if (dp / "controller_state.json").exists():
            assert (dc / "controller_state.json").read_bytes() == (dp / "controller_state.json").read_bytes()


def test_auto_takes_the_compiled_loop_and_says_how_work_was_timed(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    loop = res.record["loop"]
    assert loop["engine"] == "compiled" and "chunk of 5000 ticks" in loop["work_timing"]
    assert "engine_why" not in loop
    assert loop["work_p50_us"] > 0 and loop["ticks"] == 3001


# ---- the same ends as the Python loop ----------------------------------------------------------------------------
def _both(n_ticks=3000, limits=None, tweak=None, chunk_ticks=700, ctl_cls=BaselineController):
    """The same run on both loops, from scratch: (result, backend, controller, buffers) for each."""
    prof = make_profile()
    refs = np.ascontiguousarray(
        np.column_stack([0.05 * np.sin(np.arange(n_ticks) * 1e-3 * math.pi), *np.zeros((3, n_ticks))])
    )
    limits = limits or Interlocks(0.2, 1e3, 1e7, 100, 0.01)
    out = {}
    for engine in ("python", "compiled"):
        be = SimBackend(prof.plant, 1e-3, n_ticks, 7, 0.0)
        ctl = ctl_cls(ctl_cls.Params(), 1e-3)
        layout = SignalLayout(1e-3, refs, np.zeros(n_ticks), ctl.diagnostic_names, be.truth_names)
        buf = Buffers.allocate(layout)
        be.open()
        ctl.reset()
        if tweak:
            tweak(ctl)
        be.arm()
        if engine == "python":
            res = run_loop(be, ctl, refs, None, n_ticks, 1e-3, Lockstep(1e-3), limits, buf)
        else:
            res = compiled.run_compiled(be, ctl, refs, n_ticks, 1e-3, limits, buf, chunk_ticks=chunk_ticks)
        out[engine] = (res, be, ctl, buf)
    return out


def _same(out):
    (rp, bp, cp, up), (rc, bc, cc, uc) = out["python"], out["compiled"]
    assert (rc.rows, rc.trip_tick) == (rp.rows, rp.trip_tick)
    assert type(rc.error) is type(rp.error) and str(rc.error) == str(rp.error)
    n = rp.rows
    for name in ("tick", "meas", "u_ctrl_v", "u_v", "diag", "truth"):
        assert np.array_equal(getattr(uc, name)[:n], getattr(up, name)[:n], equal_nan=True), name
    assert np.all(uc.work_ns[:n] > 0) and not np.any(uc.work_ns[n:])
    assert np.array_equal(cc._st, cp._st, equal_nan=True) and np.array_equal(cc._diag, cp._diag, equal_nan=True)
    assert (bc._tick, bc._u, bc.state, bc.safe_command_sent) == (bp._tick, bp._u, bp.state, bp.safe_command_sent)
    assert np.array_equal(bc.truth(), bp.truth())
    return rp, rc


def test_a_run_to_its_end_leaves_backend_and_controller_as_the_python_loop_does():
    rp, rc = _same(_both())
    assert rc.error is None and rc.rows == 3000 and rc.engine == "compiled" and rp.engine == "python"


def test_an_interlock_trip_mid_chunk_stops_at_the_same_tick():
    rp, rc = _same(_both(limits=Interlocks(0.03, 1e3, 1e7, 100, 0.01)))
    assert isinstance(rc.error, InterlockTrip) and "soft stroke limit" in str(rc.error)
    assert 0 < rc.rows < 3000 and rc.rows % 700 and rc.trip_tick == rc.rows


def test_a_trip_before_the_first_command_is_the_benchs():
    rp, rc = _same(_both(limits=Interlocks(0.2, 1e3, 1e3, 100, 0.01)))  # no pressure fits [1, 1] kPa
    assert rc.rows == 0 and rc.trip_tick == 0 and "before the controller's first command" in str(rc.error)


def test_a_non_finite_command_stops_at_the_same_tick():
    def nan_gain(ctl):
        ctl._pr[K3] = math.nan  # the pressure loop's gain: the flow it asks for, and so the command, is nan

    rp, rc = _same(_both(tweak=nan_gain, ctl_cls=DRC))
    assert isinstance(rc.error, InterlockTrip) and "non-finite command nan from the controller" in str(rc.error)
    assert rc.rows == 0 and rc.trip_tick == 0


def test_ctrl_c_between_chunks_keeps_every_row_before_it(monkeypatch):
    real = compiled._chunk
    calls = []

    def interrupted(*a):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a)

    monkeypatch.setattr(compiled, "_chunk", interrupted)
    out = _both()
    rc, be, _, buf = out["compiled"]
    assert isinstance(rc.error, KeyboardInterrupt) and rc.rows == 1400 and rc.trip_tick == 1400
    assert be._tick == 1399 and be.safe_command_sent and be._u == 5.0
    assert np.all(buf.work_ns[:1400] > 0) and not np.any(buf.work_ns[1400:])


def test_an_exception_inside_a_kernel_names_the_tick_it_stopped_at(monkeypatch):
    real = compiled._chunk

    def raising(k0, k1, *a):
        prog = a[-1]
        real(k0, min(k1, k0 + 5), *a)
        prog[compiled._P_TICK] += 1  # the next tick was read, and its controller step raised
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(compiled, "_chunk", raising)
    rc, be, _, _ = _both()["compiled"]
    assert isinstance(rc.error, ZeroDivisionError) and rc.rows == 5 and rc.trip_tick == 5
    assert be._tick == 5 and be.safe_command_sent


# ---- what it refuses ------------------------------------------------------------------------------------------------
class OwnStep(BaselineController):
    name = "own-step"

    def step(self, t_s, meas, ref):
        return super().step(t_s, meas, ref)


def test_refusal_names_why_a_run_takes_the_python_loop():
    be = SimBackend(PlantParams(), 1e-3, 2, 0, 0.0)
    ctl = BaselineController(BaselineController.Params(), 1e-3)
    assert refusal(be, ctl, False) is None and refusal(SimBackend, BaselineController, False) is None
    assert refusal(be, ctl, True) == "a real-time run times every tick"
    assert "has no compiled kernel" in refusal(be, OwnStep(OwnStep.Params(), 1e-3), False)
    assert "judge the work per tick (work_p99_us)" in refusal(be, ctl, False, {"work_p99_us": None})
    from rig.drivers.can.backend import CANBackend

    assert refusal(CANBackend, BaselineController, False) == "the can backend has no plant kernel"


def test_a_subclass_of_the_sim_backend_that_reads_its_own_way_has_no_kernel(short_profile, tmp_path):
    res = run(RunRequest(short_profile, backend=RECORDING, out_dir=tmp_path / "r", rerun="off"))
    assert res.record["loop"]["engine"] == "python"
    assert res.record["loop"]["engine_why"] == "the recording-sim backend has no plant kernel"


class BiasedRead(SimBackend):
    name = "biased"

    def read(self, tick):
        m = super().read(tick)
        m[0] += 1e-3  # an offset the compiled loop, which calls no read(), would never add
        return m


class NoInjection(SimBackend):
    name = "no-injection"
    injects_sensor_disturbance = False  # the loop adds the disturbance in software: the compiled loop cannot


class NoTruth(SimBackend):
    name = "no-truth"
    truth_names = ()


class OwnDiagnostics(BaselineController):
    name = "own-diagnostics"

    def diagnostics(self):
        return super().diagnostics() * 2.0


@pytest.mark.parametrize("cls", [BiasedRead, NoInjection, NoTruth])
def test_a_sim_subclass_that_reads_injects_or_shows_its_own_way_takes_the_python_loop(cls):
    assert refusal(cls, BaselineController, False) == f"the {cls.name} backend has no plant kernel"
    be = cls(PlantParams(), 1e-3, 2, 0, 0.0)
    assert be.plant_kernel() is None and "no plant kernel" in refusal(be, BaselineController, False)


def test_a_controller_subclass_with_its_own_diagnostics_takes_the_python_loop():
    assert "has no compiled kernel" in refusal(SimBackend, OwnDiagnostics, False)
    assert OwnDiagnostics(OwnDiagnostics.Params(), 1e-3).kernel() is None


def test_loop_compiled_where_it_cannot_serve_is_one_line(short_profile, tmp_path):
    with pytest.raises(InputError, match=r"--loop compiled: a real-time run times every tick"):
        run(RunRequest(short_profile, realtime=True, loop_engine="compiled", out_dir=tmp_path / "a"))
    with pytest.raises(InputError, match=r"--loop: expected one of auto, compiled, python, got 'fast'"):
        run(RunRequest(short_profile, loop_engine="fast", out_dir=tmp_path / "b"))
    r = rig("run", str(REPO / "profiles/paper/step.yaml"), "--loop", "compiled", "--backend", RECORDING,
            "--set", "duration_s=1", "--set", "metrics.window_s=0.5")  # fmt: skip
    assert "--loop compiled: the recording-sim backend has no plant kernel" in one_line(r, 2)
    assert not any(tmp_path.iterdir())


def test_loop_python_on_the_command_line(tmp_path):
    r = rig("run", "paper/step", "--loop", "python", "--out", str(tmp_path / "r"), "--rerun", "off",
            "--set", "duration_s=1", "--set", "metrics.window_s=0.5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    loop = json.loads((tmp_path / "r" / "record.json").read_text())["loop"]
    assert (loop["engine"], loop["engine_why"]) == ("python", "--loop python") and "work_timing" not in loop
