"""The session: owns the backend and the controller for the run, and guarantees the safe state on the way out."""

from __future__ import annotations

import resource
import threading
import time
from dataclasses import replace

from rig.controllers.base import Controller, LearningController
from rig.core import host, kernel_cache
from rig.core.errors import BackendError, InputError, SafetyTrip
from rig.drivers.base import Backend
from rig.run.buffers import Buffers
from rig.run.cpus import LoopSched, ProcessSetup, helpers_sched, prepare_process, restore_process
from rig.run.interrupts import held
from rig.run.loop import LoopResult, refusal, run_loop
from rig.run.pacing import Lockstep, Realtime, RealtimeSettings, realtime_setup, realtime_teardown
from rig.run.plan import RunPlan
from rig.run.rest import declared_start, interlocks_of, start_failed, start_setup
from rig.run.warm import warm_all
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
        self._proc: ProcessSetup | None = None

    def __enter__(self) -> Session:
        ctx, plan = self.ctx, self.plan
        if plan.realtime and threading.current_thread() is threading.main_thread():
            # before any helper, thread or shared memory (its resource tracker) starts: what starts later inherits
            # this process's policy and CPUs, which must not be the loop's (an outside chrt/taskset included)
            self._proc = prepare_process(plan.loop_sched or LoopSched())
            for line in plan.platform_warnings:
                plan.announce(line)
            for note in self._proc.notes:
                plan.announce(f"realtime: {note}")
            ctx.record.add_sections({"platform": host.static_facts(self._proc.cpu)})
        cold = kernel_cache.missing()
        if cold:  # a first run after pip install (make install compiles them): say so, not a silent minute
            plan.announce(f"compiling the rig's numba kernels into their cache ({len(cold)} modules, once)…")
            plan.announce(f"kernels compiled in {warm_all():.1f} s; later runs load them")
        plan.controller_cls.warm_up()  # compile or load the kernels now, not in the first tick
        plan.backend_cls.warm_up()
        if plan.loop_engine != "python" and refusal(plan.backend_cls, plan.controller_cls, plan.realtime) is None:
            from rig.run.compiled import warm_up_once  # the loop that will run, loaded before its first chunk

            warm_up_once()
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
        backend.bind_live_counters(ctx.buffers.counters)
        return self

    def _declared_start(self) -> None:
        """Bring the bench to the station's declared start with a backend of the phase's own (closed, safe command
        sent, before the run's opens); its figures go into the record's ``bench.start``. Raises BenchError or
        SafetyTrip naming the bench."""
        ctx, plan = self.ctx, self.plan
        bench = plan.bench
        assert bench is not None and bench.start is not None
        what = f"station {bench.station_name} ({bench.where})"
        section = ctx.record.section("bench")
        ctx.event("configured", f"declared start ({bench.start.kind}) on {what}")
        phase = plan.backend_cls.create(start_setup(plan.setup))
        try:
            phase.open()
            phase.arm()
            figures = declared_start(
                phase, bench.start, interlocks_of(plan.spec.safety), plan.period_s, plan.realtime,
                float(plan.refs[0, 0]), what,
            )  # fmt: skip
        except (BackendError, SafetyTrip) as e:
            if isinstance(section, dict):
                section["start"] = {"kind": bench.start.kind, "settled": False, "error": str(e)}
            raise start_failed(what, e) from e
        except BaseException:
            if isinstance(section, dict):
                section["start"] = {"kind": bench.start.kind, "settled": False, "error": "stopped"}
            raise
        finally:
            phase.close()
        if isinstance(section, dict):
            section["start"] = figures
        ctx.event(
            "configured",
            f"at rest after {figures['duration_s']:.2f} s: x = {figures['position_m'] * 1e3:.3f} mm, "
            f"pa = {figures['pa_pa'] / 1e3:.1f} kPa, pb = {figures['pb_pa'] / 1e3:.1f} kPa",
        )

    def run(self) -> LoopResult:
        """Open, arm, start the writers, run the loop; returns how the loop ended."""
        ctx, plan = self.ctx, self.plan
        backend, controller = self.backend, self.controller
        assert backend is not None and controller is not None and ctx.buffers is not None
        for w in ctx.writers:
            w.start(ctx)
        if plan.bench is not None and plan.bench.start is not None:
            self._declared_start()
        backend.open()
        controller.reset()
        if plan.warm_state is not None:
            assert isinstance(controller, LearningController)
            controller.load_learned_state(plan.warm_state)
            ctx.record.controller["warm_start"] = {"from": str(plan.warm_dir), "theta": plan.warm_state.get("theta")}
            ctx.event("configured", f"warm start from {plan.warm_dir}")
        backend.arm()
        ctx.event("armed", "backend armed")
        if plan.realtime:
            backend.enable_io_instants()
        limits = interlocks_of(plan.spec.safety, stroke_m=plan.profile.plant.stroke_m)
        pacer = Realtime(plan.period_s) if plan.realtime else Lockstep(plan.period_s)
        if plan.realtime:
            proc = self._proc
            caps = host.capabilities()
            unlimited = host.limits()["memlock_bytes"]["soft"] is None
            if proc is None:  # not the main thread (a tool's worker thread): the loop's own thread only
                rt = realtime_setup(announce=plan.announce, may_lock=False)
            else:
                rt = realtime_setup(
                    proc.priority, plan.announce, cpu=proc.cpu if proc.take_rt else None, policy=proc.policy,
                    may_lock=caps["cap_ipc_lock"] or unlimited,
                )  # fmt: skip
            self._rt = rt
            if rt.mlockall is not None:
                ctx.buffers.prefault()
            ctx.record.realtime_settings = {
                "sched_fifo": rt.sched_fifo,
                "policy": rt.policy,
                "priority": rt.priority,
                "affinity_cpu": rt.affinity_cpu,
                "timer_slack_ns": rt.timer_slack_ns,
                "mlockall": rt.mlockall,
                "cpu_dma_latency_us": rt.cpu_dma_latency_us,
                "notes": ([f"{n}" for n in proc.notes] if proc else []) + rt.notes,
                **(proc.describe() if proc else {}),
                # the evidence: no other thread or child runs at real-time priority or on the loop's CPU
                "others": helpers_sched(exclude_tid=threading.get_native_id()),
            }
        ctx.event("running", "loop started", 0.0)
        w0 = time.perf_counter()
        c0 = time.process_time()
        u0 = resource.getrusage(resource.RUSAGE_THREAD) if plan.realtime else None
        why = "--loop python" if plan.loop_engine == "python" else refusal(
            backend, controller, plan.realtime, plan.spec.criteria
        )  # fmt: skip
        if why is not None and plan.loop_engine == "compiled":
            raise InputError(f"--loop compiled: {why} (--loop auto or python)")
        try:
            if why is None:
                from rig.run.compiled import run_compiled  # numba's loop: only the runs it serves import it

                return run_compiled(backend, controller, plan.refs, plan.n_ticks, plan.period_s, limits, ctx.buffers)
            res = run_loop(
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
            res.engine_why = why
            return res
        finally:
            ctx.wall_s = time.perf_counter() - w0
            ctx.cpu_s = time.process_time() - c0
            if u0 is not None and ctx.record.realtime_settings is not None:
                u1 = resource.getrusage(resource.RUSAGE_THREAD)  # the loop thread's own, over the loop
                ctx.record.realtime_settings["loop_thread"] = {
                    "minor_page_faults": u1.ru_minflt - u0.ru_minflt,
                    "major_page_faults": u1.ru_majflt - u0.ru_majflt,
                    "involuntary_context_switches": u1.ru_nivcsw - u0.ru_nivcsw,
                    "voluntary_context_switches": u1.ru_nvcsw - u0.ru_nvcsw,
                }
            self._teardown_realtime()

    def _teardown_realtime(self) -> None:
        if self._rt is not None:
            realtime_teardown(self._rt)
            self._rt = None
        if self._proc is not None:
            restore_process(self._proc)
            self._proc = None

    def __exit__(self, *exc: object) -> None:
        with held() as h:  # a second Ctrl-C must not cut the safe command short
            self._teardown_realtime()
            if self.backend is not None:
                try:
                    self.backend.close()  # disarm writes the safe command first
                except BaseException as e:  # noqa: BLE001 - the record must still be written
                    self.ctx.event("fault", f"closing the backend failed: {e!r}")
        self.ctx.held_signals += h.names
