"""The simulated backend: the truth model of docs/plant.md behind the backend contract.

Simulated time is driven by the loop: ``read(tick)`` integrates from the last tick to ``tick`` with the last
command held (zero-order hold), then samples the sensors. In lockstep that is one period per call; under
``--realtime`` missed ticks are integrated too, so the plant never runs slower than the wall clock. All randomness
(sensor noise and the pressure-sensor offsets) comes from one seeded generator drawn before the run: a seeded run is
bit-reproducible.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rig.core.errors import InputError
from rig.drivers.base import Backend, BackendState, PlantKernel, RunSetup
from rig.plant import kernels as plant
from rig.plant.params import PlantParams, pack


class SimBackend(Backend):
    name = "sim"
    truth_names = tuple(f"true_{n}" for n in plant.STATE_NAMES)
    injects_sensor_disturbance = True
    applies_load_forces = True

    def __init__(
        self,
        params: PlantParams,
        period_s: float,
        n_ticks: int,
        seed: int,
        x0_m: float,
        dist_x_m: np.ndarray | None = None,
        force_n: np.ndarray | None = None,
        stiffness_n_m: np.ndarray | None = None,
    ) -> None:
        """``n_ticks`` ticks of ``period_s`` from rest at ``x0_m`` (m). Per tick: ``dist_x_m`` (m) is added to the
        potentiometer; the load ``force_n - stiffness_n_m * x`` (N) acts on the piston until the next tick."""
        super().__init__()
        self.params = params
        self.period_s = float(period_s)
        self.n_ticks = int(n_ticks)
        self.seed = int(seed)
        self.x0_m = float(x0_m if params.x0_m is None else params.x0_m)
        n_sub = round(self.period_s / params.h_sim_s)
        if n_sub < 1 or abs(n_sub * params.h_sim_s - self.period_s) > 1e-12:
            raise ValueError(f"h_sim_s ({params.h_sim_s}) must divide period_s ({self.period_s})")
        self.n_sub = n_sub
        self.h_s = self.period_s / n_sub
        rng = np.random.default_rng(self.seed)
        offsets = rng.uniform(-1.0, 1.0, size=2) * params.p_offset_max_pa
        self._P = np.concatenate(
            [
                pack(params),
                [
                    params.x_quant_m,
                    params.x_noise_m,
                    params.p_quant_pa,
                    params.p_noise_pa,
                    offsets[0],
                    offsets[1],
                    n_sub,
                    self.h_s,
                ],
            ]
        )
        assert self._P.shape == (plant.N_TICK_PARAMS,)
        self._noise = rng.standard_normal((self.n_ticks + 1, 3))
        # one (ticks, 3) array for all per-tick inputs: one kernel argument instead of three
        self._ext = np.zeros((self.n_ticks + 1, plant.N_EXT))
        for col, values in ((plant.E_DIST, dist_x_m), (plant.E_FORCE, force_n), (plant.E_STIFF, stiffness_n_m)):
            if values is not None:
                n = min(len(values), self.n_ticks + 1)
                self._ext[:n, col] = values[:n]
        self.has_load = force_n is not None or stiffness_n_m is not None
        self._W = np.zeros((plant.W_ROWS, plant.N_STATE))
        self._X = self._W[plant.W_STATE]
        self._meas = self._W[plant.W_MEAS, :3]
        self._X[:] = plant.initial_state(self._P, self.x0_m, params.pb0_over_ps)
        self._tick = 0
        self._u = self.safe_command()

    @classmethod
    def create(cls, setup: RunSetup) -> SimBackend:
        """The backend for one run (the supervisor's factory; sim takes no options)."""
        cls.check_options(setup)
        dist = setup.dist_x_m if cls.injects_sensor_disturbance else None  # else the loop adds it in software
        return cls(
            setup.plant,
            setup.period_s,
            setup.n_ticks,
            setup.seed,
            setup.x0_m,
            dist,
            setup.load_force_n,
            setup.load_stiffness_n_m,
        )

    @classmethod
    def check_options(cls, setup: RunSetup) -> None:
        """Raises InputError: the sim backend takes no options (its plant is set by the profile)."""
        if setup.options:
            raise InputError(
                f"sim backend: takes no backend options, got {', '.join(sorted(setup.options))} "
                "(CAN options need --backend can)"
            )

    @classmethod
    def warm_up(cls) -> None:
        """Compile (or load from cache) the kernels before a timed loop starts."""
        p = PlantParams()
        b = cls(p, 1e-3, 2, 0, 0.0)
        b.open()
        b.read(0)
        b.read(1)
        b.close()

    def _open(self) -> None:
        self._X[:] = plant.initial_state(self._P, self.x0_m, self.params.pb0_over_ps)
        self._tick = 0
        self._u = self.safe_command()

    def _read(self, tick: int) -> np.ndarray:
        if tick > self.n_ticks:
            raise IndexError(f"sim: tick {tick} beyond the {self.n_ticks} ticks it was built for")
        n = tick - self._tick
        if n < 0:
            raise ValueError(f"sim: tick {tick} is before the current tick {self._tick}")
        plant.advance_and_sample(self._W, self._P, self._u, n, self._noise, self._ext, tick)
        self._tick = tick
        return self._meas

    def _write(self, u_v: float) -> None:
        self._u = float(u_v)

    def truth(self) -> np.ndarray:
        return self._X

    @classmethod
    def offers_plant_kernel(cls) -> bool:
        # the compiled loop calls none of these: a subclass that reads, writes, shows or injects its own way (an
        # offset added in read(), no sensor disturbance of its own, other truth columns) takes the Python loop
        return (
            all(getattr(cls, m) is getattr(SimBackend, m) for m in ("read", "write", "_read", "_write", "truth"))
            and cls.injects_sensor_disturbance
            and cls.truth_names == SimBackend.truth_names
        )

    def plant_kernel(self) -> PlantKernel | None:
        if not self.offers_plant_kernel():
            return None
        return PlantKernel(self._W, self._P, self._noise, self._ext, self._tick, self._u)

    def kernel_ran(self, tick: int, u_v: float) -> None:
        if self.state != BackendState.ARMED:  # as write() would refuse
            raise RuntimeError(f"{self.name}: the compiled loop ran while {self.state}")
        self._tick = int(tick)
        self._u = self.last_command_v = float(u_v)

    def observed_command_v(self) -> float:
        """The command the simulated valve is driven with (what the plant integrates until the next write)."""
        return self._u

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "plant": self.params.model_dump(),
            "h_sim_s": self.h_s,
            "substeps_per_tick": self.n_sub,
            "pressure_offsets_pa": [float(self._P[plant.S_OA]), float(self._P[plant.S_OB])],
            "integrator": "RK4, fixed step",
            "load_forces": self.has_load,
        }
