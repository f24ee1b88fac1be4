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

    def parse_args(self, args=None, namespace=None):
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


#: each command's line in ``rig --help``, in the order it shows them: the command modules register their parsers with
#: these words, and ``rig --help`` prints them without importing any command module (each imports what its command
#: needs: numba, Dask, scipy, python-can)
COMMAND_HELP: dict[str, str] = {
    "run": "run one profile and write its record",
    "replay": "replay a recorded run's bus log through a controller, open loop: a gate on its commands",
    "suite": "run every profile × controller of a suite",
    "study": "run a readings study and write readings.md",
    "campaign": "run a sweep of profile fields × controllers × seeds on Dask",
    "tune": "tune controller gains with Optuna, trials in parallel on Dask",
    "identify": "fit the simulated plant's parameters to recorded runs (plant_fit.yaml, identify.md)",
    "show": "summarise a finished run in the terminal",
    "plot": "figures (PNG, SVG, PDF) of a run, or of several runs overlaid",
    "compare": "compare a run with a reference run: parameters, metrics with ratios, a regression gate",
    "export": "write a run's signals as CSV, MATLAB .mat, Parquet or ASAM MDF 4",
    "report": "one self-contained HTML page of a run, a suite or a campaign",
    "validate": "check profiles, suites, studies, campaigns and station files without running them",
    "list": "list profiles, controllers and backends",
    "check": "check a controller or a backend against the rig's contracts",
    "doctor": "check this machine for real-time runs: kernel, isolation, IRQs, limits, and the latency floor",
    "recover": "complete the record of a run whose process died",
    "view": "open saved recordings in the Rerun viewer",
    "daq-emulator": "run the DAQ emulator (simulated plant behind a CAN bus)",
    "daq": "the DAQ on its bus: ping it, zero its sensors (nothing moves)",
    "jog": "move the piston under guard: to a position (baseline controller), or a bounded valve pulse",
    "bench": (
        "speed figures: the loop against a solve_ivp peer; also CAN, Rerun, soak, real "
        "time against the platform probe, campaign, pools, identify"
    ),
    "completion": "print the shell completion script (bash, zsh, tcsh)",
    "schema": "print the JSON Schema of a profile file or of a run's record.json",
}
