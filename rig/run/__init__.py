"""One run: plan, session, the 1 kHz loop and its pacing, the signal layout, outcome, and the writers of the record
(signals, journal, telemetry) with their helper processes.

What a script uses: ``RunRequest`` (a profile and the command line's choices), ``run`` (plan, session, loop and
record: a :class:`RunResult`), ``plan_run`` (every choice checked, nothing started).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rig.core.exports import lazy_exports

if TYPE_CHECKING:  # the names as static tools and editors see them; at run time each is imported when first used
    from rig.core.contract import LOOP_ENGINES
    from rig.run.loop import Interlocks, LoopResult
    from rig.run.plan import RunPlan, RunRequest, RunResult, plan_run
    from rig.run.supervisor import run

__all__ = ["Interlocks", "LOOP_ENGINES", "LoopResult", "RunPlan", "RunRequest", "RunResult", "plan_run", "run"]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rig.run.plan": ("RunRequest", "RunPlan", "RunResult", "plan_run"),
        "rig.run.supervisor": ("run",),
        "rig.run.loop": ("Interlocks", "LoopResult"),
        "rig.core.contract": ("LOOP_ENGINES",),
    },
)
