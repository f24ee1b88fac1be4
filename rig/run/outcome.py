"""The outcome of a run: the one mapping from how the loop ended to PASS / FAIL / ERROR / ABORTED, and the
criteria and metrics that decide it.
"""

from __future__ import annotations

import numpy as np

from rig.core.errors import Aborted, InterlockTrip, RigError
from rig.core.formats import count_of
from rig.core.metrics import ROLLING_WINDOW_S, in_window, percentile_us, tracking_metrics
from rig.profile.reference import amplitude_m
from rig.profile.reference import period_s as ref_period_s
from rig.record.schema import EndedBy, Measurement, Outcome, Verdict
from rig.run.loop import LoopResult
from rig.run.plan import RunPlan


def classify(err: BaseException | None) -> tuple[Outcome | None, str, str, EndedBy]:
    """How a run ended: (outcome or None when the criteria decide, reason, the event's state, what ended it).

    None: the loop ran to its end (PASS or FAIL by the criteria). An interlock the controller drove the rig into, or
    its non-finite command: FAIL, the unit under test's verdict. Any other trip or error of the rig (a backend, the
    bus, a loop overrun): ERROR, the bench's. Ctrl-C or a signal: ABORTED. Anything else is a bug somewhere: ERROR
    with the exception's type. The one mapping; the exit statuses follow from it (rig.record.schema.EXIT_STATUS).
    """
    if err is None:
        return None, "loop finished; safe command written", "safe-stop", EndedBy.CRITERIA
    if isinstance(err, KeyboardInterrupt):
        return Outcome.ABORTED, str(err) or "interrupted (Ctrl-C)", "fault", EndedBy.SIGINT
    if isinstance(err, Aborted):
        by = EndedBy.SIGINT if err.signal == "SIGINT" else EndedBy.SIGTERM
        return Outcome.ABORTED, str(err) or f"stopped by signal {by}", "fault", by
    if isinstance(err, InterlockTrip):
        return Outcome.FAIL, str(err), "fault", EndedBy.INTERLOCK
    if isinstance(err, RigError):
        return Outcome.ERROR, str(err), "fault", EndedBy.BENCH
    return Outcome.ERROR, f"{type(err).__name__}: {err}", "fault", EndedBy.RIG


def evaluate_criteria(criteria: dict, values: dict) -> list[Measurement]:
    """Each criterion of the profile as a measurement: value, limits and PASS / FAIL / UNSET."""
    out = []
    for name, lim in criteria.items():
        v = values.get(name)
        if v is None:
            status = Verdict.UNSET
        else:
            ok = (lim.min is None or v >= lim.min) and (lim.max is None or v <= lim.max)
            status = Verdict.PASS if ok else Verdict.FAIL
        # the rig's own values, typed already: not validated again
        out.append(Measurement.model_construct(name=name, value=v, min=lim.min, max=lim.max, outcome=status))
    return out


def criteria_outcome(meas: list[Measurement]) -> tuple[Outcome, str]:
    """PASS when every measurement passed (or there are none), else FAIL with what failed, in words."""
    failed = [m for m in meas if m.outcome != Verdict.PASS]
    if not meas:
        return Outcome.PASS, "run completed; the profile sets no criteria"
    if not failed:
        return Outcome.PASS, f"all {len(meas)} criteria passed"
    return Outcome.FAIL, "; ".join(_why(m) for m in failed)


def _why(m: Measurement) -> str:
    if m.detail:
        return m.detail
    if m.outcome == Verdict.UNSET:
        return f"{m.name} not available"
    lim = " and ".join(
        s for s in (f">= {m.min}" if m.min is not None else "", f"<= {m.max}" if m.max is not None else "") if s
    )
    return f"{m.name} = {m.value:.4g}, expected {lim}"


def compute_metrics(
    cols: dict, timing: dict, plan: RunPlan, result: LoopResult | None, rows: int, wall_s: float
) -> dict:
    """Tracking metrics (measured and, on sim, true position), loop timing, and the values criteria may limit."""
    spec = plan.spec
    period_s = plan.period_s
    amp = amplitude_m(spec.reference, plan.refs[:, 0])
    t = cols["t_s"]
    period = ref_period_s(spec.reference, spec.duration_s)  # None: aperiodic, the default window alone
    roll = spec.metrics.convergence_window_s or max(ROLLING_WINDOW_S, period or 0.0)
    roll = min(roll, spec.duration_s)  # a window longer than the run measures nothing
    # the loop reached its last tick (in real time, maybe by skipping it): the rows it has are the run's
    ended = result is not None and result.error is None
    win_s = spec.metrics.window_s
    tracking = tracking_metrics(t, cols["s1_mm"] / 1e3, win_s, amp, spec.duration_s, rolling_s=roll, ran_to_end=ended)
    if "true_s1_mm" in cols:
        tracking.update(
            tracking_metrics(
                t, cols["true_s1_mm"] / 1e3, win_s, amp, spec.duration_s, prefix="true_", rolling_s=roll,
                ran_to_end=ended,
            )
        )  # fmt: skip
    tracking["convergence_window_s"] = roll
    late_ns = timing["late_us"] * 1e3
    work_ns = timing["work_us"] * 1e3
    sim_s = rows * period_s
    loop = {
        "ticks": rows,
        "ticks_planned": plan.n_ticks,
        "period_s": period_s,
        "rate_hz": (rows / wall_s) if wall_s > 0 else None,
        "wall_s": wall_s,
        "speed_factor": (sim_s / wall_s) if wall_s > 0 else None,
        "missed": int(result.missed) if result else 0,
        "late_p50_us": percentile_us(late_ns, 50),
        "late_p99_us": percentile_us(late_ns, 99),
        "late_p999_us": percentile_us(late_ns, 99.9),
        "late_max_us": _late_max_us(late_ns, result),
        **(_tail_counts(late_ns, work_ns, result, period_s) if plan.realtime else {}),
        "work_p50_us": percentile_us(work_ns, 50),
        "work_p99_us": percentile_us(work_ns, 99),
        "work_max_us": (float(np.max(work_ns)) / 1e3) if rows else None,
        **_engine(result),
    }
    u = cols["u_v"]
    window = in_window(t, spec.duration_s, spec.metrics.window_s)
    # valve activity: rms of the command about the centre, over the metric window
    tracking["du_rms_v"] = float(np.sqrt(np.mean((u[window] - 5.0) ** 2))) if np.any(window) else None
    values = dict(tracking)
    values["missed_ticks"] = loop["missed"]
    values["late_p99_us"] = loop["late_p99_us"]
    values["work_p99_us"] = loop["work_p99_us"]
    out = {"tracking": tracking, "loop": loop, "all": values}
    if plan.realtime:
        out["timing"] = timing_section(late_ns, result, loop, plan)
        out["timing"]["io"] = io_figures(timing, period_s)
    return out


def _engine(result: LoopResult | None) -> dict:
    """Which loop ran the ticks, how its work per tick was timed, and why the compiled loop did not serve."""
    if result is None:
        return {}
    out: dict = {"engine": result.engine}
    if result.work_timing:
        out["work_timing"] = result.work_timing
    if result.engine_why:
        out["engine_why"] = result.engine_why
    return out


def _distribution_us(values_us: np.ndarray) -> dict[str, float | int] | None:
    """A distribution's n, min, p50, p99, p99.9 and max (µs; the tail in full: p99.9 and max beside the median);
    None when nothing was measured."""
    v = values_us[np.isfinite(values_us)]
    if not len(v):
        return None
    p50, p99, p999 = (float(x) for x in np.percentile(v, [50, 99, 99.9]))
    return {"n": int(len(v)), "min": float(v.min()), "p50": p50, "p99": p99, "p999": p999, "max": float(v.max())}


def io_figures(timing: dict, period_s: float) -> dict[str, dict | None]:
    """A real-time run's I/O instants as distributions (µs; None where the backend stamped none): the SYNC→SYNC
    period between consecutive ticks (the DAQ's sampling clock on the bus), SYNC to the sample's receipt (the DAQ's
    answer), and sample to actuation (the sample received to the command out: what a controller's phase margin
    pays). The instants themselves are in ``timing.parquet`` (:data:`~rig.run.layout.IO_TIMING_NAMES`)."""
    if "start_us" not in timing:
        return {"sync_period_us": None, "sync_to_sensor_us": None, "sample_to_actuation_us": None}
    tick = np.asarray(timing["tick"])
    sync_abs_us = np.asarray(timing["start_us"]) + np.asarray(timing["sync_tx_us"])
    consecutive = np.diff(tick) == 1  # a skipped tick sent no SYNC: its gap is no period
    period = np.diff(sync_abs_us)[consecutive]
    return {
        "sync_period_us": _distribution_us(period),
        "sync_to_sensor_us": _distribution_us(np.asarray(timing["sensor_rx_us"]) - np.asarray(timing["sync_tx_us"])),
        "sample_to_actuation_us": _distribution_us(
            np.asarray(timing["cmd_tx_us"]) - np.asarray(timing["sensor_rx_us"])
        ),
    }


#: the lateness the counts of a real-time run's loop section are taken at (µs), beside one period
LATE_COUNT_US = (50.0, 200.0)
#: the edges of the lateness histogram of a real-time run's ``timing`` section (µs); the last bin is open
LATE_HISTOGRAM_EDGES_US = (0, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000)


def _lateness_with_rowless(late_ns: np.ndarray, result: LoopResult | None) -> np.ndarray:
    """Every start's lateness (ns): the ticks that ran, and the wait that ended with no row (a trip, a stall over
    the run's end) — that one is the run's worst and must be counted."""
    rowless = result.late_without_row_ns if result is not None else None
    return late_ns if rowless is None else np.append(late_ns, float(rowless))


def _tail_counts(late_ns: np.ndarray, work_ns: np.ndarray, result: LoopResult | None, period_s: float) -> dict:
    """The tail of a real-time run's timing, which no percentile shows: how many ticks started later than 50 µs,
    200 µs and one period, and when each tick's command was out and its row written (late + work, µs)."""
    late = _lateness_with_rowless(late_ns, result)
    out: dict[str, float | int | None] = {
        f"late_over_{t:.0f}us": int(np.count_nonzero(late > t * 1e3)) for t in LATE_COUNT_US
    }
    out["late_over_period"] = int(np.count_nonzero(late > period_s * 1e9))
    done_ns = late_ns + work_ns
    out["late_plus_work_p999_us"] = percentile_us(done_ns, 99.9)
    out["late_plus_work_max_us"] = (float(np.max(done_ns)) / 1e3) if len(done_ns) else None
    return out


def timing_section(late_ns: np.ndarray, result: LoopResult | None, loop: dict, plan: RunPlan) -> dict:
    """A real-time run's ``timing``: its budget (:class:`~rig.profile.models.TimingBudget`), whether it held it
    (``within_budget``, and ``over_budget``: each excess in words) and the histogram of every start's lateness
    (``late_histogram``: ``edges_us``, the last bin open, and ``counts``)."""
    budget = plan.spec.timing_budget
    late_max_budget_us = budget.late_max_us if budget.late_max_us is not None else plan.period_s * 1e6
    over = []
    worst = loop.get("late_max_us")
    if worst is not None and worst > late_max_budget_us:
        over.append(f"worst tick started {worst:.0f} µs late (budget {late_max_budget_us:.0f} µs)")
    missed = int(loop.get("missed") or 0)
    if missed > budget.missed_ticks:
        over.append(f"{count_of(missed, 'missed tick')} (budget {budget.missed_ticks})")
    late_us = _lateness_with_rowless(late_ns, result) / 1e3
    edges = np.array([*LATE_HISTOGRAM_EDGES_US, np.inf])
    counts, _ = np.histogram(late_us, bins=edges)
    return {
        "budget": {"late_max_us": late_max_budget_us, "missed_ticks": budget.missed_ticks},
        "within_budget": not over,
        "over_budget": over,
        "late_histogram": {"edges_us": list(LATE_HISTOGRAM_EDGES_US), "counts": [int(c) for c in counts]},
    }


def timing_outcome(outcome: Outcome, reason: str, timing: dict) -> tuple[Outcome, str]:
    """A run that ran to its end (PASS or FAIL by its criteria) over its timing budget is ERROR: the bench's timing
    decided it, and what the criteria alone said stays in the reason. An ERROR or ABORTED run keeps its own."""
    if timing.get("within_budget", True) or outcome not in (Outcome.PASS, Outcome.FAIL):
        return outcome, reason
    return Outcome.ERROR, (
        f"timing over budget: {'; '.join(timing['over_budget'])} — by its criteria alone the run would be "
        f"{outcome}: {reason}"
    )


def _late_max_us(late_ns: np.ndarray, result: LoopResult | None) -> float | None:
    """The latest start of the run (µs): of the ticks that ran, and of the wait that ended with no row (the tick
    that tripped the lateness limit, or a stall over the run's end: no row, but it is the run's worst)."""
    late = _lateness_with_rowless(late_ns, result)
    return float(np.max(late)) / 1e3 if len(late) else None
