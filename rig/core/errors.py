"""One exception family for the rig, split by when and where a failure happens.

Every error the rig raises on purpose is a :class:`RigError`. The CLI turns each into one line on stderr and an
exit status (:func:`rig.record.schema.error_exit_status`: 2 for an :class:`InputError`, else 3); nothing else reaches
the user as a traceback unless it is a bug.
"""

from __future__ import annotations


class RigError(Exception):
    """Base class of every error the rig raises on purpose (exit 3)."""


class InputError(RigError):
    """Bad input from the user: a profile, a suite file, a CLI argument or a ``--set`` override (exit 2)."""


class ProfileError(InputError):
    """A profile or suite file that cannot be read or does not validate.

    The message is one line: ``FILE: FIELD.PATH: what was expected, got VALUE``.
    """


class UnknownNameError(InputError):
    """A controller, backend, preset or reference kind that is not registered; the message lists the valid names."""


class BackendError(RigError):
    """A backend failed (exit 3)."""


class BackendUnavailableError(BackendError):
    """The backend's driver or its packages are not installed or cannot be opened on this machine."""


class BackendStateError(BackendError):
    """A backend call in the wrong lifecycle state, such as a write while not armed."""


class BackendIOError(BackendError):
    """A read or write to the hardware (or its stand-in) failed."""


class BenchError(BackendError):
    """The bench could not do what a run needs of it before the controller is judged — the cylinder did not come
    to rest for the declared start, a homing move did not arrive: an error of the bench, not a verdict on the
    controller (the run ends ``ERROR``)."""


class SafetyTrip(RigError):
    """A safety limit of the bench tripped — a stale sensor, the DAQ's watchdog, a loop overrun, a measurement
    where the piston cannot be: the loop stops, the safe command is written, and the run ends ``ERROR`` (exit 3)."""


class InterlockTrip(SafetyTrip):
    """The unit under test drove the rig into an interlock — the measured position beyond the soft stroke limit, a
    chamber pressure out of range — or gave a non-finite command: the loop stops in the safe state, and the run
    ends ``FAIL`` (exit 1), a verdict on the controller, not a failure of the rig."""


class Aborted(RigError):
    """The run was stopped from outside (Ctrl-C, SIGTERM); it ends ``ABORTED``. ``signal`` names the signal."""

    def __init__(self, message: str = "", signal: str | None = None) -> None:
        super().__init__(message)
        self.signal = signal
