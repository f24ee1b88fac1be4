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
import sys
import threading
from collections.abc import Iterator
from types import FrameType

from rig.core.errors import Aborted

HANDLED = (signal.SIGINT, signal.SIGTERM)

#: the stop signals (SIGINT, SIGTERM) this process received, by name, in order: a command that stops because of one
#: exits with its status (128 + its number: rig.record.schema.signal_exit_status)
_RECEIVED: list[str] = []


def note_signal(signum: int) -> None:
    """Remember that this process received ``signum`` (every handler of the rig's calls this)."""
    _RECEIVED.append(signal.Signals(signum).name)


def first_signal() -> str | None:
    """The first stop signal this process received since :func:`forget_signals` (its name), or None."""
    return _RECEIVED[0] if _RECEIVED else None


def signals_seen() -> int:
    """How many stop signals this process has received: a mark for :func:`first_signal_since`."""
    return len(_RECEIVED)


def first_signal_since(mark: int) -> str | None:
    """The first stop signal received after ``mark`` (:func:`signals_seen`), or None: what stopped a batch."""
    return _RECEIVED[mark] if len(_RECEIVED) > mark else None


def forget_signals() -> None:
    """Start a command afresh (a process that runs several, such as the tests', in turn)."""
    _RECEIVED.clear()
    _SWALLOWED.clear()


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _raise(signum: int, frame: FrameType | None) -> None:
    note_signal(signum)
    _raise_noted(signal.Signals(signum).name)


#: the stop signals whose exception Python swallowed (raised inside a gc callback, a __del__, a weakref callback:
#: "Exception ignored in ..."), by name, in order: :func:`interruptible` raises the first again as its block ends
_SWALLOWED: list[str] = []


def _unraisable(hook):
    """An ``sys.unraisablehook`` that keeps a stop signal Python would swallow, and the noise it leaves behind."""

    def keep(u) -> None:
        if isinstance(u.exc_value, KeyboardInterrupt):
            _SWALLOWED.append("SIGINT")
        elif isinstance(u.exc_value, Aborted):
            _SWALLOWED.append(u.exc_value.signal or "SIGTERM")
        elif _SWALLOWED and isinstance(u.exc_value, AssertionError) and "distributed/gc.py" in _where(u):
            pass  # distributed's gc timer, left half-started by the swallowed interrupt, asserts at the next collection
        else:
            hook(u)

    return keep


def _where(u) -> str:
    tb, files = u.exc_traceback, []
    while tb is not None:
        files.append(tb.tb_frame.f_code.co_filename)
        tb = tb.tb_next
    return " ".join(files)


@contextlib.contextmanager
def interruptible(stop_at_end: bool = False) -> Iterator[None]:
    """Within the block Ctrl-C raises KeyboardInterrupt and SIGTERM :class:`~rig.core.errors.Aborted` (also when the
    block sits inside :func:`held`, which it then suspends). A signal the enclosing :func:`held` noted and no block
    took over yet is raised at once, on entry: it cannot wait, unseen, until the block has ended. One whose
    exception Python swallowed — the handler ran inside a gc callback (distributed's scheduler installs some) or a
    ``__del__``, where an exception is only printed — is raised as the block ends: a tune sent SIGTERM at 3 s ran
    all its trials and exited 0.

    ``stop_at_end`` (a batch, for which any stop signal means stop): a signal that came during the block is raised
    as it ends even when code inside caught its exception — an Aborted is an Exception, and a library's ``except
    Exception`` took one: a tune sent SIGTERM at 7.67 s under load ran to its end and exited 0. Not for a run's
    loop, which catches the signal itself and ends ABORTED."""
    if not _main_thread():
        yield
        return
    pending = take_held()
    old = {s: signal.signal(s, _raise) for s in HANDLED}
    old_hook = sys.unraisablehook
    sys.unraisablehook = _unraisable(old_hook)
    mark, received = len(_SWALLOWED), len(_RECEIVED)
    try:
        if pending:
            _raise_noted(pending[0])
        yield
        if len(_SWALLOWED) > mark:
            _raise_noted(_SWALLOWED[mark])
        if stop_at_end and len(_RECEIVED) > received:
            _raise_noted(_RECEIVED[received])
    finally:
        sys.unraisablehook = old_hook
        for s, handler in old.items():
            signal.signal(s, handler)


def _raise_noted(name: str) -> None:
    """Raise what the signal ``name`` (noted already) raises inside :func:`interruptible`."""
    if name == "SIGINT":
        raise KeyboardInterrupt
    raise Aborted(f"stopped by signal {name}", signal=name)


def take_held() -> list[str]:
    """The signals the :func:`held` block this one sits in has noted and not handed on yet (they are this block's
    now: it acts on them), or [] when it sits in none."""
    outer = getattr(signal.getsignal(signal.SIGINT), "__self__", None)
    if not isinstance(outer, Held):
        return []
    taken = outer.names[outer.handed_on :]
    outer.handed_on = len(outer.names)
    return taken


class Held:
    """The signals that arrived while held (``names``), in order; a block nested in this one (:func:`held`,
    :func:`interruptible`) takes over those noted before it began, and ``handed_on`` counts them."""

    def __init__(self, names: list[str] | None = None) -> None:
        self.names: list[str] = list(names or [])
        self.handed_on = 0

    def __bool__(self) -> bool:
        return bool(self.names)

    def since_nested(self) -> list[str]:
        """The signals noted here that no nested block took over: those that came after it ended (or before, when
        there was none) — for a batch, the ones that arrived after a run's record was complete."""
        return self.names[self.handed_on :]

    def raise_first(self) -> None:
        """Raise what the first signal noted here raises inside :func:`interruptible` (KeyboardInterrupt for SIGINT,
        :class:`~rig.core.errors.Aborted` for SIGTERM); nothing when none came. For a block that must not be cut
        short but whose caller acts on a signal as soon as it is over."""
        if self.names:
            _raise_noted(self.names[0])

    def note(self, signum: int, frame: FrameType | None) -> None:
        note_signal(signum)
        self.names.append(signal.Signals(signum).name)


@contextlib.contextmanager
def held() -> Iterator[Held]:
    """Within the block SIGINT and SIGTERM are noted in the yielded :class:`Held`, not raised. Nested in another
    :func:`held`, it starts with what that one noted and had not handed on: a signal that came while a batch made a
    run's profile is the run's, which then stops before it begins."""
    if not _main_thread():
        yield Held()
        return
    h = Held(take_held())
    old = {s: signal.signal(s, h.note) for s in HANDLED}
    try:
        yield h
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
