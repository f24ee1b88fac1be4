"""A run's record on disk: atomic files, the record as a typed model with its outcomes and exit statuses (schema),
and reading a finished run back.

What a script uses: ``open_run`` (a run directory: its typed record, its signals), ``Outcome``, ``EXIT_STATUS``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rig.core.exports import lazy_exports

if TYPE_CHECKING:  # the names as static tools and editors see them; at run time each is imported when first used
    from rig.record.read import RunDir, open_run
    from rig.record.schema import EXIT_STATUS, EndedBy, Outcome, RunRecord, exit_status
    from rig.record.units import unit_of, words_of

__all__ = ["EXIT_STATUS", "EndedBy", "Outcome", "RunDir", "RunRecord", "exit_status", "open_run", "unit_of", "words_of"]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rig.record.read": ("open_run", "RunDir"),
        "rig.record.schema": ("RunRecord", "Outcome", "EndedBy", "EXIT_STATUS", "exit_status"),
        "rig.record.units": ("unit_of", "words_of"),
    },
)
