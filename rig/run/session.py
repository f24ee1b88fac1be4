"""The session: owns the backend and the controller for the run, and guarantees the safe state on the way out."""

from __future__ import annotations

import time
from dataclasses import replace

from rig.controllers.base import Controller, LearningController
from rig.drivers.base import Backend
from rig.run.buffers import Buffers
from rig.run.interrupts import held
from rig.run.loop import Interlocks, LoopResult, run_loop
from rig.run.pacing import Lockstep, Realtime, RealtimeSettings, realtime_setup, realtime_teardown
from rig.run.plan import RunPlan
from rig.run.writers import RunContext


class Session:
    """Owns the backend and the controller of one run; leaving the block always closes the backend, whose
    ``disarm`` writes the safe command (valve centred) first.

    ``with Session(ctx) as s: s.run()`` — setup failures raise out of the block after the backend is closed; the
    loop's own failures come back as data in :class:`~rig.run.loop.LoopResult`.
    """

    def __init__(self, ctx: RunContext) -> None:
        self.ctx = ctx
        self.plan: RunPlan = ctx.plan
        self.backend: Backend | None = None
        self.controller: Controller | None = None
        self._rt: RealtimeSettings | None = None

    def __enter__(self) -> Session:
        ctx, plan = self.ctx, self.plan
        plan.controller_cls.warm_up()  # compile or load the kernels now, not in the first tick
        plan.backend_cls.warm_up()
        backend = plan.backend_cls.create(plan.setup)
        self.backend = ctx.backend = backend
        ctx.record.backend = backend.describe()
        controller = plan.controller_cls(plan.params, plan.period_s, plan.trajectory)
        self.controller = ctx.controller = controller
        ctx.record.controller = controller.describe()
        ctx.event(
            "configured",
            f"controller {plan.controller_name}, backend {plan.backend_name}, seed {plan.seed}, {plan.n_ticks} ticks",
        )
        names = (tuple(controller.diagnostic_names), tuple(backend.truth_names))
        if names != (ctx.layout.diagnostic_names, ctx.layout.truth_names):
            # an instance that names other columns than its class declares: its own names size and name the buffers
            ctx.layout = replace(ctx.layout, diagnostic_names=names[0], truth_names=names[1])
        ctx.buffers = Buffers.allocate(ctx.layout, shared=ctx.wants_shared_buffers())
        return self

    def run(self) -> LoopResult:
        """Open, arm, start the writers, run the loop; returns how the loop ended."""
        ctx, plan = self.ctx, self.plan
        backend, controller = self.backend, self.controller
        assert backend is not None and controller is not None and ctx.buffers is not None
        for w in ctx.writers:
            w.start(ctx)
        backend.open()
        controller.reset()
        if plan.warm_state is not None:
            assert isinstance(controller, LearningController)
            controller.load_learned_state(plan.warm_state)
            ctx.record.controller["warm_start"] = {"from": str(plan.warm_dir), "theta": plan.warm_state.get("theta")}
            ctx.event("configured", f"warm start from {plan.warm_dir}")
        backend.arm()
        ctx.event("armed", "backend armed")
        safety = plan.spec.safety
        limits = Interlocks(
            safety.x_limit_m, safety.p_min_pa, safety.p_max_pa, safety.max_missed_ticks, safety.max_late_s,
            stroke_m=plan.profile.plant.stroke_m,
        )  # fmt: skip
        pacer = Realtime(plan.period_s) if plan.realtime else Lockstep(plan.period_s)
        if plan.realtime:
            self._rt = rt = realtime_setup(announce=plan.announce)
            ctx.record.realtime_settings = {
                "sched_fifo": rt.sched_fifo,
                "affinity_cpu": rt.affinity_cpu,
                "timer_slack_ns": rt.timer_slack_ns,
                "notes": rt.notes,
            }
        ctx.event("running", "loop started", 0.0)
        w0 = time.perf_counter()
        c0 = time.process_time()
        try:
            return run_loop(
                backend,
                controller,
                plan.refs,
                None if backend.injects_sensor_disturbance else plan.dist_x_m,
                plan.n_ticks,
                plan.period_s,
                pacer,
                limits,
                ctx.buffers,
            )
        finally:
            ctx.wall_s = time.perf_counter() - w0
            ctx.cpu_s = time.process_time() - c0
            self._teardown_realtime()

    def _teardown_realtime(self) -> None:
        if self._rt is not None:
            realtime_teardown(self._rt)
            self._rt = None

    def __exit__(self, *exc: object) -> None:
        with held() as h:  # a second Ctrl-C must not cut the safe command short
            self._teardown_realtime()
            if self.backend is not None:
                try:
                    self.backend.close()  # disarm writes the safe command first
                except BaseException as e:  # noqa: BLE001 - the record must still be written
                    self.ctx.event("fault", f"closing the backend failed: {e!r}")
        self.ctx.held_signals += h.names
