"""The ``rig`` argument parser and the exit-status epilog: what every command line imports before it knows its
command, so nothing here imports the rig's heavy modules (numba, the plant, the profiles)."""

from __future__ import annotations

import argparse
import re

from rig.core.suggest import did_you_mean
from rig.record.schema import EXIT_BAD_INPUT, EXIT_STATUS, SIGNAL_EXIT_STATUS, Outcome

#: a run command's --help epilog, from the one exit-status table
EPILOG_EXIT = (
    f"exit status: {EXIT_STATUS[Outcome.PASS]} pass, {EXIT_STATUS[Outcome.FAIL]} the unit under test failed (a "
    f"criterion, an interlock), {EXIT_BAD_INPUT} bad input, {EXIT_STATUS[Outcome.ERROR]} the tool or the bench "
    f"failed (backend, bus, disk, loop overrun, a bug), {SIGNAL_EXIT_STATUS['SIGINT']} / "
    f"{SIGNAL_EXIT_STATUS['SIGTERM']} stopped by Ctrl-C / SIGTERM"
)


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line and exits 2, with a suggestion for a misspelt command,
    choice or option, and the help of the command the option belongs to."""

    def error(self, message: str):  # noqa: D401
        choice = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)$", message)
        if choice:
            message += did_you_mean(choice.group(1), re.findall(r"'([^']*)'", choice.group(2)))
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            # argparse reports an unknown option of a command as the top-level parser's: name the command's help
            # and the option it looks like
            sub = self._command_parser(getattr(ns, "command", None)) or self
            options = [o for a in sub._actions for o in a.option_strings]
            hint = next((did_you_mean(x.split("=", 1)[0], options) for x in extras if x.startswith("-")), "")
            sub.error(f"unrecognized arguments: {' '.join(extras)}{hint}")
        return ns

    def _command_parser(self, command: str | None) -> argparse.ArgumentParser | None:
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction) and command in action.choices:
                return action.choices[command]
        return None
