"""The cylinder's frequency response from the excitation recordings (``profiles/identify/``: a chirp, a multisine),
measured against the calibrated model: ``rig identify`` draws ``bode_<recording>.png``.

The recordings are closed loop (the baseline tracks the excitation), so the response of the plant from valve
command to position is estimated through the reference, which the loop's noise does not correlate with: for a
chirp, :math:`\\hat P(f) = S_{ry}(f) / S_{ru}(f)` (Welch cross-spectra, kept where the coherence of r and u is high,
inside the sweep's band); for a multisine, :math:`Y(f_k) / U(f_k)` at its component frequencies over a whole number
of its common period after the fade-in (one DFT bin each, no leakage). u is the command about the valve's null
(5 V), y the measured position: the response is in m/V (drawn in mm/V). The model's response is estimated the same
way from the same profile and controller run on the calibrated sim (:func:`rig.identify.validate.closed_loop`), so
the two differ by the plant only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig.core.errors import InputError

#: the valve's null: the command's excursion from it drives the piston
U_NULL_V = 5.0
#: chirp bins kept: the coherence of the reference and the command at least this (the rest is noise or out of band)
MIN_COHERENCE = 0.9


@dataclass(frozen=True)
class Response:
    """A frequency response: frequencies (Hz) and the complex response x/u (m/V) at each."""

    f_hz: np.ndarray
    h_m_per_v: np.ndarray

    @property
    def gain_db(self) -> np.ndarray:
        """20 log10 of |x/u| in mm/V."""
        return 20.0 * np.log10(np.abs(self.h_m_per_v) * 1e3)

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.unwrap(np.angle(self.h_m_per_v)))


def excitation_kind(reference: dict[str, Any]) -> str | None:
    """``chirp`` or ``multisine`` for an excitation a response can be estimated from, else None."""
    kind = reference.get("kind")
    return kind if kind in ("chirp", "multisine") else None


def response(signals: dict[str, np.ndarray], reference: dict[str, Any], period_s: float, where: str) -> Response:
    """The plant's response x/u from one closed-loop run's signals (``ref_x_m``, ``u_v``, ``y_x_m``) under the
    excitation ``reference`` (the profile's ``reference`` section); raises :class:`InputError` (naming ``where``)
    for a reference that is neither a chirp nor a multisine, or a run too short to hold one period of it."""
    r, u, y = (np.asarray(signals[k], dtype=float) for k in ("ref_x_m", "u_v", "y_x_m"))
    u = u - U_NULL_V
    kind = excitation_kind(reference)
    if kind == "multisine":
        return _multisine(r, u, y, reference, period_s, where)
    if kind == "chirp":
        return _chirp(r, u, y, reference, period_s)
    raise InputError(
        f"{where}: a frequency response needs a chirp or multisine reference, got {reference.get('kind')!r}"
    )


def _common_period_s(freqs_hz: list[float]) -> float:
    """The shortest time holding a whole number of periods of every frequency: 1 / their greatest common divisor,
    the frequencies read to 1 mHz."""
    return 1000.0 / float(np.gcd.reduce([max(1, round(f * 1000)) for f in freqs_hz]))


def _multisine(
    r: np.ndarray, u: np.ndarray, y: np.ndarray, reference: dict[str, Any], period_s: float, where: str
) -> Response:
    freqs = sorted(float(c["frequency_hz"]) for c in reference.get("components", []))
    span_s = _common_period_s(freqs)
    start = int(np.ceil(float(reference.get("fade_in_s", 0.0)) / period_s))
    periods = int((len(u) - start) * period_s // span_s)
    if periods < 1:
        raise InputError(f"{where}: the run holds less than one {span_s:g} s period of its multisine after the fade-in")
    n = int(round(periods * span_s / period_s))
    t = np.arange(n) * period_s
    uu, yy = u[-n:], y[-n:]
    basis = np.exp(-2j * np.pi * np.outer(freqs, t))  # one DFT bin per component: a whole number of periods each
    return Response(np.asarray(freqs), (basis @ (yy - yy.mean())) / (basis @ (uu - uu.mean())))


def _chirp(r: np.ndarray, u: np.ndarray, y: np.ndarray, reference: dict[str, Any], period_s: float) -> Response:
    from scipy import signal

    fs = 1.0 / period_s
    f0, f1 = float(reference["f0_hz"]), float(reference["f1_hz"])
    # segments of 4 periods of the lowest frequency, and at least 4 of them: the coherence of a single segment is 1
    nperseg = max(16, min(len(u) // 4, int(2 ** np.ceil(np.log2(4.0 / f0 * fs)))))
    kw = {"fs": fs, "nperseg": nperseg, "detrend": "linear"}
    f, s_ru = signal.csd(r, u, **kw)
    _, s_ry = signal.csd(r, y, **kw)
    _, coh = signal.coherence(r, u, **kw)
    keep = (f >= f0) & (f <= f1) & (coh >= MIN_COHERENCE)
    return Response(f[keep], s_ry[keep] / s_ru[keep])


def mismatch_db(measured: Response, model: Response) -> float | None:
    """The median |gain difference| (dB) of the model against the measurement, on the measured frequencies inside
    the model's range (None when they share none)."""
    inside = (measured.f_hz >= model.f_hz.min()) & (measured.f_hz <= model.f_hz.max()) if len(model.f_hz) else []
    if not np.any(inside):
        return None
    g = np.interp(np.log(measured.f_hz[inside]), np.log(model.f_hz), model.gain_db)
    return float(np.median(np.abs(measured.gain_db[inside] - g)))


def bode_figure(path: Path, measured: Response, model: Response, title: str) -> None:
    """Gain (dB of mm/V) and phase (°) against frequency: the measurement as markers, the calibrated model as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ag, ap) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, attr, unit in ((ag, "gain_db", "gain (dB re 1 mm/V)"), (ap, "phase_deg", "phase (°)")):
        ax.semilogx(model.f_hz, getattr(model, attr), color="C0", lw=1.5, label="calibrated model (sim, same run)")
        ax.semilogx(measured.f_hz, getattr(measured, attr), "o", ms=3.5, color="0.2", label="measured")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3, which="both")
    ag.legend(fontsize=8)
    ap.set_xlabel("frequency (Hz)")
    ag.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
