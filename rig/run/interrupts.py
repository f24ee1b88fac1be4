"""Signals over the whole life of a run: SIGTERM means what Ctrl-C means, and neither cuts a record in half.

While the loop runs, Ctrl-C (SIGINT) and SIGTERM stop it at once: the loop writes the safe command and the record
says ABORTED. While the safe state is being reached and the record's files are written, both are *held*: noted,
not raised, and reported once the files are complete (:class:`Held`), so a second Ctrl-C cannot leave a record
RUNNING or a half-written signals file behind.

Signal handlers can only be installed from the main thread; elsewhere (a worker thread) these are no-ops.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

from rig.core.errors import Aborted

HANDLED = (signal.SIGINT, signal.SIGTERM)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _raise(signum: int, frame: FrameType | None) -> None:
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Aborted(f"stopped by signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Within the block Ctrl-C raises KeyboardInterrupt and SIGTERM :class:`~rig.core.errors.Aborted` (also when the
    block sits inside :func:`held`, which it then suspends)."""
    if not _main_thread():
        yield
        return
    old = {s: signal.signal(s, _raise) for s in HANDLED}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


class Held:
    """The signals that arrived while held (``names``), in order."""

    def __init__(self) -> None:
        self.names: list[str] = []

    def __bool__(self) -> bool:
        return bool(self.names)

    def note(self, signum: int, frame: FrameType | None) -> None:
        self.names.append(signal.Signals(signum).name)


@contextlib.contextmanager
def held() -> Iterator[Held]:
    """Within the block SIGINT and SIGTERM are noted in the yielded :class:`Held`, not raised."""
    h = Held()
    if not _main_thread():
        yield h
        return
    old = {s: signal.signal(s, h.note) for s in HANDLED}
    try:
        yield h
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
