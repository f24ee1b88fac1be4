"""The ``rig`` command line.

Each command lives in its own module under ``rig/cli/`` with a ``register(subparsers)`` function; :data:`COMMANDS`
lists them in the order ``rig --help`` shows them. A command's handler gets the parsed arguments and returns the
exit status.

Exit status (the one table: :data:`rig.record.schema.EXIT_STATUS`): 0 every criterion passed, 1 the unit under test
failed (a criterion, an interlock it drove the rig into), 2 bad input (profile, suite, argument), 3 the tool or the
bench failed (backend, bus, disk, loop overrun, a bug), 130 / 143 stopped by Ctrl-C / SIGTERM. Bad input and errors
are one line on stderr.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import signal
import sys
import threading
import traceback

from rig.cli.parser import COMMAND_HELP, EPILOG_EXIT, Parser
from rig.core.errors import RigError
from rig.core.provenance import rig_version, version_line
from rig.record.schema import EXIT_BAD_INPUT, error_exit_status
from rig.run.interrupts import first_signal, forget_signals, note_signal

#: the command modules under ``rig.cli``, in --help order, each with the commands it registers. A command line
#: imports only its own command's module (``rig show`` needs neither numba nor Dask, and each module imports what
#: its commands need at its top); ``rig``, ``rig -h`` and a command that is not one import them all.
COMMANDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("run", ("run", "replay")), ("suite", ("suite",)), ("study", ("study",)), ("campaign", ("campaign",)),
    ("tune", ("tune",)), ("identify", ("identify",)), ("show", ("show",)), ("plot", ("plot",)),
    ("compare", ("compare",)), ("export", ("export",)), ("report", ("report",)), ("catalog", ("validate", "list")),
    ("check", ("check",)), ("doctor", ("doctor",)), ("recover", ("recover",)), ("view", ("view",)),
    ("emulator", ("daq-emulator",)), ("daq", ("daq",)), ("jog", ("jog",)), ("bench", ("bench",)),
    ("completion", ("completion",)), ("schema", ("schema",)),
)  # fmt: skip

_MODULE_OF = {command: module for module, commands in COMMANDS for command in commands}
_EVERY_MODULE = tuple(module for module, _ in COMMANDS)


def command_modules(argv: list[str] | None = None) -> tuple[str, ...]:
    """The modules a command line needs registered: its command's alone, none for ``rig --version``, every one
    otherwise (``argv`` None: every one; :func:`build_parser` then registers the commands' names and lines alone)."""
    for tok in argv if argv is not None else ():
        if tok == "--version":
            return ()
        if not tok.startswith("-"):
            return (_MODULE_OF[tok],) if tok in _MODULE_OF else _EVERY_MODULE
        break
    return _EVERY_MODULE


def version() -> str:
    return rig_version()


class _Version(argparse.Action):
    """``--version``: the package version and, from a checkout, its git commit (looked up only when asked)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_line())
        parser.exit()


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The ``rig`` parser; given the command line, with only the command module it needs (:func:`command_modules`)."""
    ap = Parser(
        prog="rig",
        description="Hardware-in-the-loop test rig for servo-pneumatic motion control: "
        "runs YAML test profiles at 1 kHz on a simulated plant or real hardware and writes a record "
        "of every run.",
        epilog=EPILOG_EXIT,
    )
    ap.add_argument("--version", action=_Version, help="the rig's version (and git commit, from a checkout), then exit")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    modules = command_modules(argv)
    if argv is not None and modules == _EVERY_MODULE:
        # no command (rig, rig -h) or one that is not (did you mean …?): the list of commands is all there is to
        # show, and its words are in COMMAND_HELP — no command module is imported (rig --help took 2.5 CPU-s)
        for name in COMMAND_HELP:
            sub.add_parser(name, help=COMMAND_HELP[name])
        return ap
    for name in modules:
        importlib.import_module(f"rig.cli.{name}").register(sub)
    return ap


def _stop(signum, frame) -> None:
    note_signal(signum)  # the command exits with this signal's status (130, 143)
    raise KeyboardInterrupt


def _settle(argv: list[str] | None) -> None:
    """The command's status is decided: as the process's own command (``argv`` None, the console script), later
    stop signals are ignored — one during the interpreter's exit (joining threads, a pool, children) would print a
    traceback from an exit handler or end the process by the signal instead of the status (a second SIGTERM right
    after the first). In-process callers (``main([...])``, the tests) keep their handlers."""
    if argv is None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _exit_at_once(argv: list[str] | None, status: object) -> None:
    """Bad input, as the process's own command (``argv`` None): nothing ran, was opened or was written, so the
    interpreter's exit need not collect the ~100k objects the imports made — a cyclic GC pass over them each time
    it collects (~0.3 s idle, seconds on a loaded machine, after the error line is out). They are frozen out of
    the collector; the exit handlers still run. In-process callers (the tests) keep their collector."""
    if argv is None and status == EXIT_BAD_INPUT:
        gc.freeze()


def main(argv: list[str] | None = None) -> int:
    forget_signals()
    if threading.current_thread() is threading.main_thread():
        # SIGTERM means what Ctrl-C means, for the whole life of every command (a run, a suite and its workers,
        # serving, the emulator): the commands' own handlers refine it where a record is being written
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
    try:
        status = _command(argv)
    except SystemExit as e:  # argparse's usage error (2), or --help / --version (0)
        _exit_at_once(argv, e.code)
        raise
    except KeyboardInterrupt as e:  # a second signal while the first one's line was printed: the first decides
        _settle(argv)
        return error_exit_status(e, first_signal())
    finally:
        _settle(argv)
    _exit_at_once(argv, status)
    return status


def _command(argv: list[str] | None) -> int:
    args = sys.argv[1:] if argv is None else argv
    ap = build_parser(args)
    a = ap.parse_args(args)
    if not a.command:
        ap.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(a.handler(a))
    except RigError as e:
        _settle(argv)
        from rig.profile.catalog import short_names  # here: the parser's start stays light

        print(f"rig: error: {short_names(' '.join(str(e).splitlines()))}", file=sys.stderr)
        return error_exit_status(e, first_signal())
    except KeyboardInterrupt as e:
        _settle(argv)
        print(f"rig: interrupted ({first_signal() or 'SIGINT'})", file=sys.stderr)
        return error_exit_status(e, first_signal())
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error of the run
        sys.stderr.close()
        return 0
    except Exception as e:  # noqa: BLE001 - the exit-code contract: a bug is exit 3 and one line, never exit 1
        print(
            f"rig: internal error: {type(e).__name__}: {' '.join(str(e).splitlines())[:500]} (a bug in the rig; "
            "please report it with the command line)",
            file=sys.stderr,
        )
        if os.environ.get("RIG_DEBUG"):
            traceback.print_exc()
        return error_exit_status(e)
