"""The kernels compiled into numba's cache (rig/run/warm.py): ``python -m rig.run.warm`` and a run that finds the
cache incomplete, each saying so in one line."""

from __future__ import annotations

from helpers import SHORT_PROFILE, make_profile

from rig.core import kernel_cache
from rig.run import warm
from rig.run.plan import RunRequest
from rig.run.supervisor import run


def test_warm_says_what_it_compiled_or_that_the_cache_held_them(monkeypatch, capsys):
    states = iter([["rig.plant.kernels", "rig.controllers.td"], []])
    monkeypatch.setattr(warm, "missing", lambda: next(states))
    monkeypatch.setattr(warm, "warm_all", lambda: 2.5)
    assert warm.main() == 0
    assert (
        capsys.readouterr().out
        == "rig: compiled 2 kernel modules into numba's cache (2.5 s); runs load them from there\n"
    )
    monkeypatch.setattr(warm, "missing", lambda: [])
    assert warm.main() == 0
    assert "kernels already in numba's cache" in capsys.readouterr().out


def test_warm_fails_when_numba_keeps_no_cache(monkeypatch, capsys):
    monkeypatch.setattr(warm, "missing", lambda: ["rig.plant.kernels"])
    monkeypatch.setattr(warm, "warm_all", lambda: 1.0)
    assert warm.main() == 1
    assert "numba kept no cache for rig.plant.kernels" in capsys.readouterr().err


def test_warm_all_loads_every_built_in_kernel_and_leaves_none_missing():
    assert warm.warm_all() >= 0 and kernel_cache.missing() == []  # the cache make install filled


def test_a_run_that_finds_the_cache_incomplete_compiles_it_once_and_says_so(tmp_path, monkeypatch):
    compiled = []
    monkeypatch.setattr(kernel_cache, "missing", lambda: ["rig.plant.kernels"])
    monkeypatch.setattr("rig.run.session.warm_all", lambda: compiled.append(1) or 3.5)
    notes: list[str] = []
    prof = make_profile(SHORT_PROFILE, ["duration_s=0.5", "metrics.window_s=0.2"])
    res = run(RunRequest(prof, out_dir=tmp_path / "r", rerun="off", announce=notes.append))
    assert res.outcome == "PASS" and compiled == [1]
    assert "compiling the rig's numba kernels into their cache (1 modules, once)…" in notes
    assert "kernels compiled in 3.5 s; later runs load them" in notes
