"""One run of a batch — a suite's case, a study's, a campaign's point, a tune's trial run — as every batch command
runs it: the profile made, the run, and the outcome, never raising; and the rows the commands keep of it.

:func:`execute` is the only place a batch catches what a run raises, and this module the only place a batch reads
what the run's record says (:attr:`Ran.metrics`, :attr:`Ran.loop`, the measurements). The rows differ by command
because their files do: a suite's row (in ``summary.json``) nests the record's sections, a campaign's
(``campaign.parquet``) is flat.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from rig.batch import pool
from rig.core.uut import uut_of
from rig.profile.load import Profile, load_profile
from rig.profile.overlays import PlantOverlay
from rig.record.schema import Outcome
from rig.run.interrupts import held
from rig.run.plan import Announce, RunRequest
from rig.run.supervisor import run

#: the reason of a run Ctrl-C (or SIGTERM) stopped before it began: it has no record
NOT_STARTED = "interrupted before the run started"


def announce_stderr(msg: str) -> None:
    """How a batch command says what it does: ``rig: MSG`` on stderr, at once."""
    print(f"rig: {msg}", file=sys.stderr, flush=True)


@dataclass
class Ran:
    """How one run ended: its outcome and reason, its record (empty when it never started), its directory, the
    signals held while its record was written, and its wall time (s) including making the profile."""

    outcome: str
    reason: str
    wall_s: float
    profile: str = ""  # the profile's name when the run returned; empty when it raised or never began
    record: dict[str, Any] = field(default_factory=dict)
    out_dir: Optional[Path] = None
    held_signals: list[str] = field(default_factory=list)

    @property
    def started(self) -> bool:
        return bool(self.record)

    @property
    def metrics(self) -> dict[str, Any]:
        return self.record.get("metrics") or {}

    @property
    def loop(self) -> dict[str, Any]:
        return self.record.get("loop") or {}


def execute(
    make_profile: Callable[[], Profile],
    controller: str,
    seed: Optional[int],
    out_dir: Path,
    rerun: str = "off",
    overwrite: bool = False,
    announce: Optional[Announce] = None,
    not_started: str = NOT_STARTED,
    run_options: Optional[dict[str, Any]] = None,
) -> Ran:
    """Make the profile and run it; never raises. A signal while the profile is made stops it before it begins
    (ABORTED with ``not_started`` as the reason, no record); anything raised is ERROR with its type and message. A
    signal after the run's record was complete, before this returns, is in :attr:`Ran.held_signals`: it cannot
    turn a finished run into one that never started (main thread: signals are held throughout).
    ``run_options``: where the run goes (:class:`~rig.run.plan.RunRequest`'s backend, backend_options, station,
    realtime, readout), as the command line chose it for every run of the batch."""
    t0 = time.perf_counter()
    with held() as stop:
        try:
            prof = make_profile()
            if stop:  # it came while the profile was made: nothing began
                return Ran(Outcome.ABORTED, not_started, time.perf_counter() - t0)
            res = run(
                RunRequest(
                    prof, controller=controller, seed=seed, out_dir=out_dir, rerun=rerun, overwrite=overwrite,
                    announce=announce, **(run_options or {}),
                )
            )  # fmt: skip
        except KeyboardInterrupt:  # off the main thread no signal is held, and none raises there either: a safeguard
            return Ran(Outcome.ABORTED, not_started, time.perf_counter() - t0)
        except Exception as e:  # noqa: BLE001 - one run must not stop the batch
            return Ran(Outcome.ERROR, f"{type(e).__name__}: {e}", time.perf_counter() - t0)
        wall_s = time.perf_counter() - t0
        ran = Ran(res.outcome, res.reason, wall_s, prof.name, res.record, res.out_dir, list(res.held_signals))
    ran.held_signals += stop.since_nested()
    return ran


def suite_row(profile: str, controller: str, ran: Ran, out_dir: str) -> dict[str, Any]:
    """A suite's (and a study's) row of one run: ``profile``, ``controller``, the ``seed`` it ran with (the batch's,
    else its profile's; None for a run that never began), ``outcome``, ``reason``, ``ended_by``, the record's
    ``metrics``, ``measurements`` and ``loop``, the run directory, the wall time (s) and, for a run that began, the
    signals held while its record was written."""
    row: dict[str, Any] = {
        "profile": ran.profile or profile,
        "controller": controller,
        "seed": ran.record.get("seed"),
        "outcome": ran.outcome,
        "reason": ran.reason,
        "ended_by": ran.record.get("ended_by"),
        "metrics": ran.metrics,
        "measurements": ran.record.get("measurements", []),
        "loop": ran.loop,
        "out_dir": str(ran.out_dir) if ran.started else out_dir,
        "wall_s": ran.wall_s,
    }
    if ran.started:
        row["held_signals"] = ran.held_signals
    return row


def suite_job(
    profile_path: str,
    overrides: tuple[str, ...],
    controller: str,
    seed: Optional[int],
    out_dir: str,
    rerun: str = "save",
    overwrite: bool = False,
    plant_overlay: PlantOverlay | None = None,
    run_options: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:
    """One case of a suite (in a worker of :mod:`rig.batch.pool`, or in this process): the profile file loaded
    with the overrides, run into ``out_dir``; returns its :func:`suite_row`, never raises. Starts nothing once the
    process is stopping; a run that ends ABORTED, or with signals held, stops the process's later ones. Signals are
    held from the job's start to its return: none can cost a finished run its row."""
    with held() as late, pool.in_job():
        if pool.stopping():
            return suite_row(Path(profile_path).stem, controller, Ran(Outcome.ABORTED, NOT_STARTED, 0.0), out_dir)
        ran = execute(
            lambda: load_profile(profile_path, overrides, plant_overlay=plant_overlay),
            controller, seed, Path(out_dir), rerun=rerun, overwrite=overwrite, run_options=run_options,
        )  # fmt: skip
        ran.held_signals += late.since_nested()
        if ran.outcome == Outcome.ABORTED or ran.held_signals:
            pool.stop()
        return suite_row(Path(profile_path).stem, controller, ran, out_dir)


def task_row(task: dict[str, Any]) -> dict[str, Any]:
    """The head of a campaign's (and a tune's) row of one task: key, point, profile, the swept values, controller
    and seed, and — when the command line named them (``task["uut"]``) — ``dut``, ``operator`` and ``station``; the
    rest is the run's (:func:`flat_row`), or an ERROR of a worker that died."""
    row = {k: task[k] for k in ("key", "point", "profile")}
    row.update(task.get("columns", {}))
    row.update({"controller": task["controller"], "seed": task["seed"]})
    uut = uut_of(task)
    if uut is not None:
        row.update(uut)
    return row


def flat_row(row: dict[str, Any], ran: Ran) -> dict[str, Any]:
    """``row`` with the run's outcome, reason and what ended it, every numeric metric of its record (others as
    None), ticks, missed ticks and speed factor: a campaign's flat row."""
    row["outcome"], row["reason"] = ran.outcome, ran.reason
    row["ended_by"] = ran.record.get("ended_by")
    if ran.started:
        for k, v in ran.metrics.items():
            row[k] = v if isinstance(v, (int, float)) or v is None else None
        row["ticks"] = ran.loop.get("ticks")
        row["missed_ticks"] = ran.loop.get("missed")
        row["speed_factor"] = ran.loop.get("speed_factor")
    return row
