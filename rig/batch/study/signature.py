"""One run of a study and its physical signature: what the signals show (cushion contact, estimates on their
bounds, valve saturation, a limit cycle...), kept after the signals are dropped.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rig.batch.study.spec import ON_STOP_M
from rig.batch.suite import _job
from rig.controllers import controller_class
from rig.core.metrics import in_window


def signature(out_dir: Path, record: dict[str, Any]) -> dict[str, Any]:  # noqa: C901 - issue 17: to split
    """What the run's signals say about why it did what it did, over the metric window (the last ``window_s``).

    Fractions of the window are in [0, 1]. ``on_stop``: the true piston within 0.5 mm of a stroke end;
    ``valve_sat``: the command at 0 or 10 V; ``p_clip``: the virtual control p on its guard; ``theta_bound``: per
    θ̂ entry, the fraction on a bound (and which); ``w_bound``: the largest fraction of q-network weights on ±δq at
    the end; ``hf``: the share of the error's power above 2 Hz (a limit cycle, not tracking); ``bias``: mean/rms
    of s1; ``peak_at_reversal``: whether the largest error is within 0.1 s of a reference velocity reversal.
    """
    import pyarrow.parquet as pq

    sig = out_dir / "signals.parquet"
    if not sig.exists():
        return {}
    prof = record.get("profile", {}).get("loaded", {})
    duration = float(prof.get("duration_s", 0.0))
    window = float(prof.get("metrics", {}).get("window_s", 12.0))
    cols = set(pq.read_schema(sig).names)
    want = ["t_s", "s1_mm", "u_v", "true_x_m", "true_v_mps", "true_s1_mm", "ref_v_mps", "ctrl_s3_bar"]
    want += ["ctrl_p_clipped", "ctrl_adapt_frozen"]
    want += [c for c in cols if c.startswith("ctrl_theta")]
    t = pq.read_table(sig, columns=[c for c in want if c in cols])
    d = {c: t.column(c).to_numpy() for c in t.column_names}
    ts = d["t_s"]
    if len(ts) == 0:
        return {}
    sel = in_window(ts, duration, window) if duration else np.ones(len(ts), bool)
    if not np.any(sel):
        sel = ts >= ts[-1] - window
    out: dict[str, Any] = {"window_s": [float(ts[sel][0]), float(ts[sel][-1])]}
    # the early error, for warm starts: over the first reference period and over 0–10 s
    ref = prof.get("reference", {})
    period = 1.0 / ref["frequency_hz"] if ref.get("frequency_hz") else ref.get("period_s")
    full = d["s1_mm"]
    for key, end in (("s1rms_first_period_mm", period), ("s1rms_0_10s_mm", 10.0)):
        m = ts <= end + 1e-9 if end else None
        if m is not None and ts[-1] >= end - 2e-3 and np.any(m):
            out[key] = float(np.sqrt(np.mean(full[m] ** 2)))
    s1 = d["s1_mm"][sel]
    rms = float(np.sqrt(np.mean(s1 * s1)))
    out["bias"] = float(np.mean(s1)) / rms if rms > 0 else 0.0
    out["mean_mm"] = float(np.mean(s1))
    out["valve_sat"] = float(np.mean((d["u_v"][sel] <= 0.0) | (d["u_v"][sel] >= 10.0)))
    stroke = float(record.get("backend", {}).get("plant", {}).get("stroke_m", 0.0) or 0.0)
    if "true_x_m" in d and stroke > 0:
        x = d["true_x_m"][sel]
        out["on_stop_low"] = float(np.mean(x <= -stroke / 2 + ON_STOP_M))
        out["on_stop_high"] = float(np.mean(x >= stroke / 2 - ON_STOP_M))
        xa = d["true_x_m"]
        out["on_stop_run"] = float(np.mean(np.abs(xa) >= stroke / 2 - ON_STOP_M))
    if "ctrl_p_clipped" in d:
        out["p_clip"] = float(np.mean(d["ctrl_p_clipped"][sel]))
    if "ctrl_adapt_frozen" in d:
        out["frozen"] = float(np.mean(d["ctrl_adapt_frozen"][sel]))
    # the error's spectrum: power above 2 Hz is oscillation, not tracking
    # the error's spectrum (of the true position where there is one: no quantisation noise): an oscillation is a
    # narrow peak above 3 Hz, far above every reference harmonic that matters
    e = d["true_s1_mm"][sel] if "true_s1_mm" in d else s1
    n = len(e)
    if n > 64:
        spec = np.abs(np.fft.rfft(e - np.mean(e))) ** 2
        f = np.fft.rfftfreq(n, float(np.median(np.diff(ts))))
        tot = float(np.sum(spec[1:]))
        if tot > 0:
            hi = f > 3.0
            out["hf"] = float(np.sum(spec[hi]) / tot)
            k = int(np.argmax(np.where(hi, spec, 0.0)))
            out["f_osc_hz"] = float(f[k])
            out["osc"] = float(np.sum(spec[np.abs(f - f[k]) <= 0.5]) / tot)
    if "true_v_mps" in d and "ref_v_mps" in d:
        v, vr = np.abs(d["true_v_mps"][sel]), np.abs(d["ref_v_mps"][sel])
        moving, resting = vr > 5e-3, vr < 1e-4
        out["stick"] = float(np.mean(v[moving] < 1e-3)) if np.any(moving) else 0.0
        # hunting needs a reference that really rests (the step's plateaus), not a sinusoid's instant of reversal
        out["hunt"] = float(np.mean(v[resting] > 5e-3)) if np.mean(resting) >= 0.05 else 0.0
    if "ctrl_s3_bar" in d:
        out["s3_rms_bar"] = float(np.sqrt(np.mean(d["ctrl_s3_bar"][sel] ** 2)))
    i = int(np.argmax(np.abs(s1)))
    if "ref_v_mps" in d:
        v = d["ref_v_mps"][sel]
        rev = np.nonzero(np.diff(np.sign(v)) != 0)[0]
        tw = ts[sel]
        out["peak_at_reversal"] = bool(len(rev) and np.min(np.abs(tw[rev] - tw[i])) <= 0.1)
        out["peak_s"] = float(tw[i])
        if len(rev):
            half = min(0.5, period / 8.0) if period else 0.25  # the zone around a reversal: an eighth of a period
            near = np.min(np.abs(tw[:, None] - tw[rev][None, :]), axis=1) <= half
            if 0 < np.mean(near) < 1:
                out["reversal_half_s"] = half
                out["reversal_time"] = float(np.mean(near))
                out["reversal_power"] = float(np.sum(s1[near] ** 2) / max(np.sum(s1 * s1), 1e-30))
        rest = np.abs(v) < 1e-4
        if 0.05 <= np.mean(rest) < 1:
            out["rest_time"] = float(np.mean(rest))
            out["rest_power"] = float(np.sum(s1[rest] ** 2) / max(np.sum(s1 * s1), 1e-30))
    bounds = _theta_bounds(record)
    if bounds is not None:
        lo, hi = bounds
        tb = {}
        for j in range(4):
            col = f"ctrl_theta{j + 1}"
            if col not in d:
                continue
            th = d[col][sel]
            at_lo = float(np.mean(th <= lo[j] + 1e-9 * max(1.0, abs(lo[j]))))
            at_hi = float(np.mean(th >= hi[j] - 1e-9 * max(1.0, abs(hi[j]))))
            if max(at_lo, at_hi) > 0:
                tb[f"theta{j + 1}"] = ["min", at_lo] if at_lo >= at_hi else ["max", at_hi]
        out["theta_bound"] = tb
    state = out_dir / "controller_state.json"
    cp = record.get("controller", {}).get("params", {})
    if state.exists() and "delta_q" in cp:
        import json

        st = json.loads(state.read_text())
        wq = np.abs(np.asarray(st.get("wq") or [], dtype=float))
        if len(wq):
            out["w_bound"] = float(np.mean(wq >= cp["delta_q"] * (1 - 1e-9)))
    return out


def _theta_bounds(record: dict[str, Any]) -> tuple[list[float], list[float]] | None:
    c = record.get("controller", {})
    try:
        cls = controller_class(c.get("name", ""))
        params = cls.Params(**c.get("params", {}))
    except Exception:  # noqa: BLE001 - a controller without θ bounds has none to report
        return None
    design = getattr(params, "theta_design", None)
    if design is None:
        return None
    _, lo, hi = design()
    return lo, hi


def physical_reason(sig: dict[str, Any], outcome: str, reason: str) -> str:  # noqa: C901 - issue 17: to split
    """One line on what the run's signals show, most telling first (the rule of thumb is stated, not tuned)."""
    if outcome == "ERROR":
        return f"ended ERROR: {reason.split(' at t = ')[0]}" + (
            f" at t = {reason.split(' at t = ')[1]}" if " at t = " in reason else ""
        )
    if not sig:
        return "no signals"
    parts = []
    stop = max(sig.get("on_stop_low", 0.0), sig.get("on_stop_high", 0.0))
    if stop >= 0.01:
        where = "bottom" if sig.get("on_stop_low", 0) >= sig.get("on_stop_high", 0) else "top"
        parts.append(f"on the {where} cushion {stop:.0%} of the window")
    if sig.get("osc", 0.0) >= 0.2:
        parts.append(f"an oscillation at {sig['f_osc_hz']:.1f} Hz holds {sig['osc']:.0%} of the error's power")
    elif sig.get("hf", 0.0) >= 0.5:
        parts.append(f"{sig['hf']:.0%} of the error's power above 3 Hz, no single peak (noise, chatter)")
    sat = [f"θ̂{k[-1]} at its {b}" for k, (b, frac) in sig.get("theta_bound", {}).items() if frac >= 0.5]
    if sat:
        parts.append(", ".join(sat))
    if abs(sig.get("bias", 0.0)) >= 0.7:
        parts.append(f"a steady offset (mean s1 {sig['mean_mm']:+.2f} mm)")
    if sig.get("valve_sat", 0.0) >= 0.02:
        parts.append(f"valve saturated {sig['valve_sat']:.0%} of the window")
    if sig.get("w_bound", 0.0) >= 0.1:
        parts.append(f"{sig['w_bound']:.0%} of the q-network weights on their bound")
    if sig.get("hunt", 0.0) >= 0.05:
        parts.append(f"hunts while the reference rests (moving {sig['hunt']:.0%} of that time: stiction and integral)")
    if sig.get("stick", 0.0) >= 0.05:
        parts.append(f"stuck {sig['stick']:.0%} of the time the reference moves (stiction)")
    if sig.get("s3_rms_bar", 0.0) >= 0.1:
        parts.append(f"pressure error s3 {sig['s3_rms_bar']:.2f} bar rms")
    rp, rt = sig.get("reversal_power", 0.0), sig.get("reversal_time", 1.0)
    if rp >= 0.5 and rp >= 2 * rt:
        parts.append(
            f"{rp:.0%} of the error's power within {sig.get('reversal_half_s', 0.25):g} s of a velocity reversal "
            f"({rt:.0%} of the time): friction and the network at the reversals"
        )
    qp, qt = sig.get("rest_power", 0.0), sig.get("rest_time", 1.0)
    if qp >= 0.5 and qp >= 1.5 * qt:
        parts.append(f"{qp:.0%} of the error's power while the reference rests ({qt:.0%} of the time): settling")
    if not parts and sig.get("peak_at_reversal"):
        parts.append("the largest error at a velocity reversal (stick-slip)")
    if not parts:
        parts.append("a periodic residual error (no saturation, contact, oscillation or stick)")
    return "; ".join(parts)


def _study_job(
    profile_path: str,
    overrides: tuple[str, ...],
    controller: str,
    seed: int,
    out_dir: str,
    keep_signals: bool,
) -> dict[str, Any]:
    """One run (in a worker): its summary row plus its signature; the signals are dropped unless kept."""
    import json

    row = _job(profile_path, overrides, controller, seed, out_dir, rerun="off")
    od = Path(out_dir)
    rec_path = od / "record.json"
    sig: dict[str, Any] = {}
    if rec_path.exists():
        try:
            sig = signature(od, json.loads(rec_path.read_text()))
        except Exception as e:  # noqa: BLE001 - a signature is evidence, never a reason to lose the run
            sig = {"error": f"{type(e).__name__}: {e}"}
    row["signature"] = sig
    row["seed"] = seed
    row.pop("measurements", None)
    if not keep_signals:
        for name in ("signals.parquet", "timing.parquet"):
            with _suppress():
                (od / name).unlink()
    return row


class _suppress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return exc[0] is not None and issubclass(exc[0], OSError)
