"""A run's physical signature: what its signals show (cushion contact, estimates on their bounds, valve
saturation, a limit cycle...), kept after the signals are dropped; and the one line of reason read from it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rig.batch.study.spec import ON_STOP_M
from rig.controllers import controller_class
from rig.core.metrics import in_window
from rig.record.schema import EndedBy, Outcome


def signature(out_dir: Path, record: dict[str, Any]) -> dict[str, Any]:
    """What the run's signals say about why it did what it did, over the metric window (the last ``window_s``).

    Fractions of the window are in [0, 1]. ``on_stop``: the true piston within 0.5 mm of a stroke end;
    ``valve_sat``: the command at 0 or 10 V; ``p_clip``: the virtual control p on its guard; ``theta_bound``: per
    θ̂ entry, the fraction on a bound (and which); ``w_bound``: the largest fraction of q-network weights on ±δq at
    the end; ``hf``: the share of the error's power above 3 Hz (a limit cycle, not tracking); ``bias``: mean/rms
    of s1; ``peak_at_reversal``: whether the largest error is within 0.1 s of a reference velocity reversal.
    Empty when the run left no signals.
    """
    sig = _Signals.read(out_dir / "signals.parquet", record)
    if sig is None:
        return {}
    out: dict[str, Any] = {"window_s": [float(sig.ts[sig.sel][0]), float(sig.ts[sig.sel][-1])]}
    out.update(_early_error(sig))
    out.update(_window_shares(sig, record))
    out.update(_spectrum(sig))
    out.update(_motion(sig))
    out.update(_reversals(sig))
    bounds = _theta_bounds(record)
    if bounds is not None:
        out["theta_bound"] = _theta_on_bounds(sig, *bounds)
    out.update(_weights_on_bound(out_dir, record))
    return out


class _Signals:
    """The columns of a run's signals a signature reads, and the metric window (``sel``)."""

    COLUMNS = ("t_s", "s1_mm", "u_v", "true_x_m", "true_v_mps", "true_s1_mm", "ref_v_mps", "ctrl_s3_bar",
               "ctrl_p_clipped", "ctrl_adapt_frozen")  # fmt: skip

    def __init__(self, d: dict[str, np.ndarray], sel: np.ndarray, period_s: float | None) -> None:
        self.d, self.ts, self.sel, self.period_s = d, d["t_s"], sel, period_s
        self.s1 = d["s1_mm"][sel]

    @classmethod
    def read(cls, path: Path, record: dict[str, Any]) -> _Signals | None:
        import pyarrow.parquet as pq

        if not path.exists():
            return None
        prof = record.get("profile", {}).get("loaded", {})
        duration = float(prof.get("duration_s", 0.0))
        window = float(prof.get("metrics", {}).get("window_s", 12.0))
        cols = set(pq.read_schema(path).names)
        want = [*cls.COLUMNS, *(c for c in cols if c.startswith("ctrl_theta"))]
        t = pq.read_table(path, columns=[c for c in want if c in cols])
        d = {c: t.column(c).to_numpy() for c in t.column_names}
        ts = d["t_s"]
        if len(ts) == 0:
            return None
        sel = in_window(ts, duration, window) if duration else np.ones(len(ts), bool)
        if not np.any(sel):
            sel = ts >= ts[-1] - window
        ref = prof.get("reference", {})
        period = 1.0 / ref["frequency_hz"] if ref.get("frequency_hz") else ref.get("period_s")
        return cls(d, sel, period)

    def __contains__(self, column: str) -> bool:
        return column in self.d

    def window(self, column: str) -> np.ndarray:
        return self.d[column][self.sel]


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def _early_error(sig: _Signals) -> dict[str, float]:
    """For warm starts: the s1 rms over the first reference period and over 0–10 s (of runs that long)."""
    out = {}
    ts, full = sig.ts, sig.d["s1_mm"]
    for key, end in (("s1rms_first_period_mm", sig.period_s), ("s1rms_0_10s_mm", 10.0)):
        if end and ts[-1] >= end - 2e-3:
            m = ts <= end + 1e-9
            if np.any(m):
                out[key] = float(np.sqrt(np.mean(full[m] ** 2)))
    return out


def _window_shares(sig: _Signals, record: dict[str, Any]) -> dict[str, float]:
    """Offset, valve saturation, cushion contact, p on its guard, adaptation frozen: fractions of the window."""
    s1 = sig.s1
    rms = _rms(s1)
    out = {"bias": float(np.mean(s1)) / rms if rms > 0 else 0.0, "mean_mm": float(np.mean(s1))}
    u = sig.window("u_v")
    out["valve_sat"] = float(np.mean((u <= 0.0) | (u >= 10.0)))
    stroke = float(record.get("backend", {}).get("plant", {}).get("stroke_m", 0.0) or 0.0)
    if "true_x_m" in sig and stroke > 0:
        x = sig.window("true_x_m")
        out["on_stop_low"] = float(np.mean(x <= -stroke / 2 + ON_STOP_M))
        out["on_stop_high"] = float(np.mean(x >= stroke / 2 - ON_STOP_M))
        out["on_stop_run"] = float(np.mean(np.abs(sig.d["true_x_m"]) >= stroke / 2 - ON_STOP_M))
    if "ctrl_p_clipped" in sig:
        out["p_clip"] = float(np.mean(sig.window("ctrl_p_clipped")))
    if "ctrl_adapt_frozen" in sig:
        out["frozen"] = float(np.mean(sig.window("ctrl_adapt_frozen")))
    return out


def _spectrum(sig: _Signals) -> dict[str, float]:
    """The error's spectrum (of the true position where there is one: no quantisation noise): an oscillation is a
    narrow peak above 3 Hz, far above every reference harmonic that matters."""
    e = sig.window("true_s1_mm") if "true_s1_mm" in sig else sig.s1
    n = len(e)
    if n <= 64:
        return {}
    spec = np.abs(np.fft.rfft(e - np.mean(e))) ** 2
    f = np.fft.rfftfreq(n, float(np.median(np.diff(sig.ts))))
    tot = float(np.sum(spec[1:]))
    if tot <= 0:
        return {}
    hi = f > 3.0
    k = int(np.argmax(np.where(hi, spec, 0.0)))
    return {
        "hf": float(np.sum(spec[hi]) / tot),
        "f_osc_hz": float(f[k]),
        "osc": float(np.sum(spec[np.abs(f - f[k]) <= 0.5]) / tot),
    }


def _motion(sig: _Signals) -> dict[str, float]:
    """Stiction (stuck while the reference moves), hunting (moving while it rests), the pressure error s3."""
    out = {}
    if "true_v_mps" in sig and "ref_v_mps" in sig:
        v, vr = np.abs(sig.window("true_v_mps")), np.abs(sig.window("ref_v_mps"))
        moving, resting = vr > 5e-3, vr < 1e-4
        out["stick"] = float(np.mean(v[moving] < 1e-3)) if np.any(moving) else 0.0
        # hunting needs a reference that really rests (the step's plateaus), not a sinusoid's instant of reversal
        out["hunt"] = float(np.mean(v[resting] > 5e-3)) if np.mean(resting) >= 0.05 else 0.0
    if "ctrl_s3_bar" in sig:
        out["s3_rms_bar"] = _rms(sig.window("ctrl_s3_bar"))
    return out


def _reversals(sig: _Signals) -> dict[str, Any]:
    """Where the error's power sits: near the reference's velocity reversals, or while the reference rests."""
    if "ref_v_mps" not in sig:
        return {}
    s1, v, tw = sig.s1, sig.window("ref_v_mps"), sig.ts[sig.sel]
    i = int(np.argmax(np.abs(s1)))
    rev = np.nonzero(np.diff(np.sign(v)) != 0)[0]
    out: dict[str, Any] = {"peak_at_reversal": bool(len(rev) and np.min(np.abs(tw[rev] - tw[i])) <= 0.1)}
    out["peak_s"] = float(tw[i])
    power = max(np.sum(s1 * s1), 1e-30)
    if len(rev):
        half = min(0.5, sig.period_s / 8.0) if sig.period_s else 0.25  # the zone around a reversal: 1/8 period
        near = np.min(np.abs(tw[:, None] - tw[rev][None, :]), axis=1) <= half
        if 0 < np.mean(near) < 1:
            out["reversal_half_s"] = half
            out["reversal_time"] = float(np.mean(near))
            out["reversal_power"] = float(np.sum(s1[near] ** 2) / power)
    rest = np.abs(v) < 1e-4
    if 0.05 <= np.mean(rest) < 1:
        out["rest_time"] = float(np.mean(rest))
        out["rest_power"] = float(np.sum(s1[rest] ** 2) / power)
    return out


def _theta_on_bounds(sig: _Signals, lo: list[float], hi: list[float]) -> dict[str, list]:
    """Per θ̂ entry on a bound for any of the window: which bound, and the fraction of the window."""
    tb = {}
    for j in range(4):
        col = f"ctrl_theta{j + 1}"
        if col not in sig:
            continue
        th = sig.window(col)
        at_lo = float(np.mean(th <= lo[j] + 1e-9 * max(1.0, abs(lo[j]))))
        at_hi = float(np.mean(th >= hi[j] - 1e-9 * max(1.0, abs(hi[j]))))
        if max(at_lo, at_hi) > 0:
            tb[f"theta{j + 1}"] = ["min", at_lo] if at_lo >= at_hi else ["max", at_hi]
    return tb


def _weights_on_bound(out_dir: Path, record: dict[str, Any]) -> dict[str, float]:
    """The fraction of the q-network's weights on their bound ±δq at the end (controller_state.json)."""
    state = out_dir / "controller_state.json"
    cp = record.get("controller", {}).get("params", {})
    if not state.exists() or "delta_q" not in cp:
        return {}
    wq = np.abs(np.asarray(json.loads(state.read_text()).get("wq") or [], dtype=float))
    return {"w_bound": float(np.mean(wq >= cp["delta_q"] * (1 - 1e-9)))} if len(wq) else {}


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


def physical_reason(sig: dict[str, Any], outcome: str, reason: str, ended_by: str | None = None) -> str:
    """One line on what the run's signals show, most telling first (the rule of thumb is stated, not tuned); for a
    run that stopped early (ERROR, an interlock trip), how it ended."""
    if outcome == Outcome.ERROR or ended_by == EndedBy.INTERLOCK:
        return f"ended {outcome}: {reason.split(' at t = ')[0]}" + (
            f" at t = {reason.split(' at t = ')[1]}" if " at t = " in reason else ""
        )
    if not sig:
        return "no signals"
    parts = [text for finding in _FINDINGS if (text := finding(sig))]
    if not parts and sig.get("peak_at_reversal"):
        parts.append("the largest error at a velocity reversal (stick-slip)")
    if not parts:
        parts.append("a periodic residual error (no saturation, contact, oscillation or stick)")
    return "; ".join(parts)


def _on_cushion(sig: dict[str, Any]) -> str:
    stop = max(sig.get("on_stop_low", 0.0), sig.get("on_stop_high", 0.0))
    if stop < 0.01:
        return ""
    where = "bottom" if sig.get("on_stop_low", 0) >= sig.get("on_stop_high", 0) else "top"
    return f"on the {where} cushion {stop:.0%} of the window"


def _oscillation(sig: dict[str, Any]) -> str:
    if sig.get("osc", 0.0) >= 0.2:
        return f"an oscillation at {sig['f_osc_hz']:.1f} Hz holds {sig['osc']:.0%} of the error's power"
    if sig.get("hf", 0.0) >= 0.5:
        return f"{sig['hf']:.0%} of the error's power above 3 Hz, no single peak (noise, chatter)"
    return ""


def _theta_saturated(sig: dict[str, Any]) -> str:
    return ", ".join(f"θ̂{k[-1]} at its {b}" for k, (b, frac) in sig.get("theta_bound", {}).items() if frac >= 0.5)


def _reversal_power(sig: dict[str, Any]) -> str:
    rp, rt = sig.get("reversal_power", 0.0), sig.get("reversal_time", 1.0)
    if not (rp >= 0.5 and rp >= 2 * rt):
        return ""
    return (
        f"{rp:.0%} of the error's power within {sig.get('reversal_half_s', 0.25):g} s of a velocity reversal "
        f"({rt:.0%} of the time): friction and the network at the reversals"
    )


def _rest_power(sig: dict[str, Any]) -> str:
    qp, qt = sig.get("rest_power", 0.0), sig.get("rest_time", 1.0)
    if not (qp >= 0.5 and qp >= 1.5 * qt):
        return ""
    return f"{qp:.0%} of the error's power while the reference rests ({qt:.0%} of the time): settling"


def _over(key: str, threshold: float, text: Callable[[dict[str, Any]], str]) -> Callable[[dict[str, Any]], str]:
    """A finding when ``sig[key]`` (in magnitude) reaches ``threshold``."""
    return lambda sig: text(sig) if abs(sig.get(key, 0.0)) >= threshold else ""


#: what a signature can show, most telling first
_FINDINGS: tuple[Callable[[dict[str, Any]], str], ...] = (
    _on_cushion,
    _oscillation,
    _theta_saturated,
    _over("bias", 0.7, lambda s: f"a steady offset (mean s1 {s['mean_mm']:+.2f} mm)"),
    _over("valve_sat", 0.02, lambda s: f"valve saturated {s['valve_sat']:.0%} of the window"),
    _over("w_bound", 0.1, lambda s: f"{s['w_bound']:.0%} of the q-network weights on their bound"),
    _over(
        "hunt",
        0.05,
        lambda s: f"hunts while the reference rests (moving {s['hunt']:.0%} of that time: stiction and integral)",
    ),
    _over("stick", 0.05, lambda s: f"stuck {s['stick']:.0%} of the time the reference moves (stiction)"),
    _over("s3_rms_bar", 0.1, lambda s: f"pressure error s3 {s['s3_rms_bar']:.2f} bar rms"),
    _reversal_power,
    _rest_power,
)
