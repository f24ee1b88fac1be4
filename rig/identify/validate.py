"""Validation of a fit: open-loop residuals on held-out recordings and closed-loop runs against them."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from rig.core.errors import InputError, ProfileError
from rig.identify.base import Base
from rig.identify.fit import per_signal_rms
from rig.identify.problem import Problem
from rig.identify.recordings import Recording
from rig.profile.load import profile_from_data


def fit_offsets_only(rec: Recording, base: Base, values: dict[str, float], threads: int = 1) -> Problem:
    """A problem over one recording with the plant fixed at ``values`` and only the sensors' offsets free."""
    fixed = Base(base.source, base.preset, {**base.params, **values})
    return Problem([rec], fixed, [], fit_offsets=True, threads=threads)


def open_loop_rms(rec: Recording, base: Base, values: dict[str, float]) -> tuple[dict[str, float], np.ndarray, Problem]:
    """Per-signal rms of a held-out recording re-simulated per segment with the plant at ``values`` (the offsets of
    its sensors fitted, nothing else)."""
    prob = fit_offsets_only(rec, base, values)
    x0 = prob.x0.copy()
    if len(x0):
        res = least_squares(prob.residuals, x0, bounds=(prob.lb, prob.ub), x_scale=prob.scale, method="trf")
        x0 = res.x
    return per_signal_rms(prob, x0)[rec.name], x0, prob


def closed_loop(
    rec: Recording,
    base: Base,
    values: dict[str, float],
    out_dir: Path,
    seed_offset: int = 1000,
) -> dict[str, Any]:
    """Run the recording's profile and controller on the simulated plant (base + ``values``) and return its metrics.

    The run uses the recorded seed + ``seed_offset``: a calibrated sim never shares a bench's noise, so it must not
    share the recording's noise realisation either."""
    from rig.run.plan import RunRequest
    from rig.run.supervisor import run

    rec_data = rec.record or {}
    loaded = (rec_data.get("profile") or {}).get("loaded")
    if not loaded:
        raise InputError(f"{rec.path}: no record.json with its profile: the closed-loop check needs it")
    data = dict(loaded)
    data.pop("backend", None)  # the calibrated sim, whatever the recording ran on
    ctl = dict(data.get("controller") or {})
    ctl.pop("warm_start", None)
    data["controller"] = ctl
    plant = dict(data.get("plant") or {})
    data["plant"] = {
        "preset": base.preset,
        "payload_kg": plant.get("payload_kg", 0.0),
        "params": {**base.params, **values},
    }
    prof = profile_from_data(data, f"{rec.path}/record.json:profile")
    controller = (rec_data.get("controller") or {}).get("name") or ctl.get("name", "baseline")
    seed = int(rec_data.get("seed", prof.spec.seed)) + seed_offset
    res = run(RunRequest(prof, controller=controller, backend="sim", seed=seed, out_dir=out_dir, rerun="off"))
    m = res.record.get("metrics") or {}
    return {
        "outcome": res.outcome,
        "s1rms_mm": m.get("s1rms_mm"),
        "s1m_mm": m.get("s1m_mm"),
        "out_dir": str(out_dir),
        "seed": seed,
        "controller": controller,
    }


def recorded_metrics(rec: Recording) -> dict[str, float | None]:
    m = (rec.record or {}).get("metrics") or {}
    return {"s1rms_mm": m.get("s1rms_mm"), "s1m_mm": m.get("s1m_mm")}


def default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_base(base: Base) -> None:
    """Raises ProfileError if the base plant does not validate."""
    try:
        base.plant()
    except Exception as e:  # noqa: BLE001 - pydantic's message, one line
        raise ProfileError(f"{base.source}: plant: {' '.join(str(e).split())}") from None
