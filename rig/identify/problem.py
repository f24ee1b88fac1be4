"""The identification problem: multiple-shooting residuals of position and pressures, each weighted by its
sensor's declared noise, over the chosen parameters and one pressure-offset pair per recording.
"""

from __future__ import annotations

import concurrent.futures as cf
import time

import numpy as np

from rig.identify.base import Base, noise_sigmas
from rig.identify.params import OFFSET_BOUND_PA, OFFSET_SCALE_PA, TYPICAL_SCALE, field_bounds
from rig.identify.recordings import Recording
from rig.plant import resim
from rig.plant.kernels import initial_state
from rig.plant.params import PlantParams, pack


class Problem:
    """The residual vector of chosen plant parameters (and the sensors' offsets) over the recordings."""

    def __init__(
        self,
        recordings: list[Recording],
        base: Base,
        names: list[str],
        fit_offsets: bool = True,
        threads: int = 1,
    ) -> None:
        self.recs = recordings
        self.base = base
        self.names = list(names)
        self.threads = max(1, int(threads))
        b0 = base.plant()
        self.sigma_x, self.sigma_p = noise_sigmas(b0)
        self.base_values = np.array([float(getattr(b0, n)) for n in names])
        self.offset_slots: list[tuple[int, int]] = []  # per recording: index of o_a in the vector, or -1
        labels = list(names)
        for r in recordings:
            if fit_offsets and r.uses_pressure:
                self.offset_slots.append((len(labels), len(labels) + 1))
                labels += [f"{r.name}:pa_offset_pa", f"{r.name}:pb_offset_pa"]
            else:
                self.offset_slots.append((-1, -1))
        self.labels = labels
        self.n_plant = len(names)
        lo = [field_bounds(n)[0] for n in names] + [-OFFSET_BOUND_PA] * (len(labels) - len(names))
        hi = [field_bounds(n)[1] for n in names] + [OFFSET_BOUND_PA] * (len(labels) - len(names))
        self.lb, self.ub = np.array(lo), np.array(hi)
        self.scale = np.array(
            [TYPICAL_SCALE.get(n, abs(v) if v != 0 else 1.0) for n, v in zip(names, self.base_values, strict=True)]
            + [OFFSET_SCALE_PA] * (len(labels) - len(names))
        )
        self.x0 = np.clip(np.concatenate([self.base_values, np.zeros(len(labels) - len(names))]), self.lb, self.ub)
        # residual rows: per recording, per signal, ticks 1 .. n-1; cluster = (recording, segment)
        self.row_slices: list[tuple[int, int]] = []
        clusters = []
        off = 0
        c0 = 0
        for r in recordings:
            m = (r.n - 1) * len(r.signals)
            self.row_slices.append((off, off + m))
            off += m
            clusters += [np.tile(r.seg_of_row[1:] + c0, 1)] * len(r.signals)
            c0 += len(r.starts) - 1
        self.n_rows = off
        self.clusters = np.concatenate(clusters)
        self.n_clusters = c0
        self.evals = 0
        self.eval_s: list[float] = []
        self._cache: tuple[bytes, np.ndarray] | None = None

    # parameters -> kernels --------------------------------------------------------------------------------------
    def plant_values(self, theta: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, theta[: self.n_plant], strict=True)}

    def plant(self, theta: np.ndarray, payload_kg: float = 0.0) -> PlantParams:
        return self.base.plant(payload_kg, **self.plant_values(theta))

    def offsets(self, theta: np.ndarray, i: int) -> tuple[float, float]:
        a, b = self.offset_slots[i]
        return (float(theta[a]), float(theta[b])) if a >= 0 else (0.0, 0.0)

    def predict(self, theta: np.ndarray, i: int, work: np.ndarray | None = None) -> np.ndarray:
        """The re-simulated ``[x, pa, pb]`` of recording ``i`` at every tick (row 0: the measurement)."""
        r = self.recs[i]
        p = self.plant(theta, r.payload_kg)
        P = pack(p)
        n_sub = int(round(r.period_s / p.h_sim_s))
        oa, ob = self.offsets(theta, i)
        init = r.init.copy()
        init[:, resim.R_PA] -= oa
        init[:, resim.R_PB] -= ob
        first = initial_state(P, float(init[0, resim.R_X]), p.pb0_over_ps)
        pred = np.empty((r.n, 3))
        pred[0] = r.y[0]
        resim.simulate_segments(
            P,
            n_sub,
            r.period_s / n_sub,
            r.u_v,
            r.load,
            r.starts,
            init,
            first,
            r.uses_pressure,
            pred,
            work if work is not None else resim.new_work(),
        )
        return pred

    def residuals_of(self, theta: np.ndarray, i: int, pred: np.ndarray) -> np.ndarray:
        """Weighted residuals (measured − predicted) / σ of recording ``i``, signal by signal."""
        r = self.recs[i]
        oa, ob = self.offsets(theta, i)
        parts = []
        for s in r.signals:
            if s == "x":
                parts.append((r.y[1:, 0] - pred[1:, 0]) / self.sigma_x)
            elif s == "pa":
                parts.append((r.y[1:, 1] - oa - pred[1:, 1]) / self.sigma_p)
            else:
                parts.append((r.y[1:, 2] - ob - pred[1:, 2]) / self.sigma_p)
        out = np.concatenate(parts)
        return np.nan_to_num(out, nan=1e6, posinf=1e6, neginf=-1e6)

    def _residuals(self, theta: np.ndarray, work: np.ndarray | None = None) -> np.ndarray:
        return np.concatenate(
            [self.residuals_of(theta, i, self.predict(theta, i, work)) for i in range(len(self.recs))]
        )

    def costs(self, thetas: list[np.ndarray]) -> list[float]:
        """The cost (sum of squared weighted residuals) at each of ``thetas``, in parallel threads (the kernel
        releases the GIL); each counts as an evaluation, none is cached."""

        def cost(theta: np.ndarray) -> float:
            r = self._residuals(theta, resim.new_work())
            return float(r @ r)

        if self.threads > 1:
            with cf.ThreadPoolExecutor(max_workers=self.threads) as pool:
                out = list(pool.map(cost, thetas))
        else:
            out = [cost(t) for t in thetas]
        self.evals += len(thetas)
        return out

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """The weighted residual vector (cached for the last ``theta``); counts and times each evaluation."""
        key = np.asarray(theta, dtype=np.float64).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        t0 = time.perf_counter()
        r = self._residuals(np.asarray(theta, dtype=np.float64))
        self.eval_s.append(time.perf_counter() - t0)
        self.evals += 1
        self._cache = (key, r)
        return r

    def jacobian(self, theta: np.ndarray, central: bool = False) -> np.ndarray:
        """Finite-difference Jacobian of :meth:`residuals` (physical units), columns evaluated in parallel threads
        (the kernel releases the GIL). Steps are 1e-5 of each parameter's scale, away from a bound near it."""
        theta = np.asarray(theta, dtype=np.float64)
        r0 = self.residuals(theta)
        h = 1e-5 * self.scale

        def column(j: int) -> np.ndarray:
            work = resim.new_work()
            t0 = time.perf_counter()
            tp = theta.copy()
            step = h[j] if theta[j] + h[j] <= self.ub[j] else -h[j]
            tp[j] += step
            rp = self._residuals(tp, work)
            if central and self.lb[j] <= theta[j] - step <= self.ub[j]:
                tm = theta.copy()
                tm[j] -= step
                col = (rp - self._residuals(tm, work)) / (2 * step)
            else:
                col = (rp - r0) / step
            self.eval_s.append((time.perf_counter() - t0) / (2 if central else 1))
            return col

        cols = list(range(len(theta)))
        if self.threads > 1:
            with cf.ThreadPoolExecutor(max_workers=self.threads) as pool:
                out = list(pool.map(column, cols))
        else:
            out = [column(j) for j in cols]
        self.evals += len(cols) * (2 if central else 1)
        return np.column_stack(out)
