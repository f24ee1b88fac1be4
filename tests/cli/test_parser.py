"""rig.cli.parser: one line and exit 2 for a bad argument, with a suggestion for a misspelt command, choice or
option and the help of the command the option belongs to; the exit-status epilog from the one table."""

from __future__ import annotations

import pytest
from helpers import one_line, rig

from rig.cli import parser as cli_parser
from rig.cli.parser import EPILOG_EXIT, Parser
from rig.record.schema import EXIT_BAD_INPUT, EXIT_STATUS, SIGNAL_EXIT_STATUS, Outcome


def _tool() -> Parser:
    """A small parser shaped like rig's: a top level, a subcommand with a choice and an option."""
    ap = Parser(prog="tool")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    p = sub.add_parser("build")
    p.add_argument("--mode", choices=("debug", "release"))
    p.add_argument("--jobs", type=int)
    sub.add_parser("clean")
    return ap


def _exit(ap: Parser, argv: list[str], capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as e:
        ap.parse_args(argv)
    out, err = capsys.readouterr()
    assert out == ""
    return e.value.code, err


def test_the_epilog_is_the_exit_status_table():
    assert EPILOG_EXIT.startswith(f"exit status: {EXIT_STATUS[Outcome.PASS]} pass, {EXIT_STATUS[Outcome.FAIL]} ")
    assert f"{EXIT_BAD_INPUT} bad input" in EPILOG_EXIT
    assert f"{EXIT_STATUS[Outcome.ERROR]} the tool or the bench failed" in EPILOG_EXIT
    assert (
        f"{SIGNAL_EXIT_STATUS['SIGINT']} / {SIGNAL_EXIT_STATUS['SIGTERM']} stopped by Ctrl-C / SIGTERM" in EPILOG_EXIT
    )
    assert cli_parser.EPILOG_EXIT is EPILOG_EXIT


def test_an_error_is_one_line_naming_the_help_and_exit_2(capsys):
    ap = Parser(prog="tool")
    with pytest.raises(SystemExit) as e:
        ap.error("something is wrong")
    assert e.value.code == EXIT_BAD_INPUT == 2
    assert capsys.readouterr().err == "tool: error: something is wrong (see tool --help)\n"


def test_a_misspelt_command_gets_a_suggestion(capsys):
    status, err = _exit(_tool(), ["biuld"], capsys)
    assert status == 2 and err.count("\n") == 1
    assert "invalid choice: 'biuld'" in err and "did you mean 'build'?" in err and err.endswith("(see tool --help)\n")


def test_a_misspelt_choice_gets_a_suggestion_from_its_choices(capsys):
    status, err = _exit(_tool(), ["build", "--mode", "relase"], capsys)
    assert status == 2 and err.count("\n") == 1
    assert err.startswith("tool build: error: argument --mode: invalid choice: 'relase'")
    assert "did you mean 'release'?" in err and "(see tool build --help)" in err


def test_a_word_like_no_choice_gets_no_suggestion(capsys):
    status, err = _exit(_tool(), ["build", "--mode", "zzzz"], capsys)
    assert status == 2 and "did you mean" not in err


def test_an_unknown_option_names_its_commands_help_and_the_option_it_looks_like(capsys):
    # argparse alone would report it as the top-level parser's ("tool: error: unrecognized arguments")
    status, err = _exit(_tool(), ["build", "--jbos", "3"], capsys)
    assert status == 2 and err.count("\n") == 1
    assert err.startswith("tool build: error: unrecognized arguments: --jbos 3; did you mean '--jobs'?")
    assert err.endswith("(see tool build --help)\n")
    # an option given as --name=value is matched by its name
    _, err = _exit(_tool(), ["build", "--mdoe=debug"], capsys)
    assert "did you mean '--mode'?" in err


def test_an_unknown_argument_without_a_command_is_the_top_levels(capsys):
    status, err = _exit(_tool(), ["--verbose"], capsys)
    assert status == 2 and err.startswith("tool: error: unrecognized arguments: --verbose") and "see tool --help" in err


def test_arguments_it_knows_parse_as_argparse_parses_them():
    ns = _tool().parse_args(["build", "--mode", "debug", "--jobs", "4"])
    assert (ns.command, ns.mode, ns.jobs) == ("build", "debug", 4)


def test_the_command_parser_is_found_by_name():
    ap = _tool()
    assert ap._command_parser("build").prog == "tool build"
    assert ap._command_parser("clean").prog == "tool clean"
    assert ap._command_parser("nope") is None and ap._command_parser(None) is None
    assert Parser(prog="flat")._command_parser("build") is None  # no subcommands at all


def test_rigs_own_parser_says_the_same_in_one_line():
    assert "did you mean 'show'?" in one_line(rig("shwo", "x"), 2)
    line = one_line(rig("show", "x", "--evnets", "3"), 2)
    assert line.startswith("rig show: error: unrecognized arguments: --evnets 3; did you mean '--events'?")
    assert line.endswith("(see rig show --help)")


def test_every_command_is_registered_with_its_line_of_rig_help_in_its_order():
    import argparse

    from rig.cli import COMMANDS, build_parser
    from rig.cli.parser import COMMAND_HELP

    full = build_parser(None)  # every command module registered
    sub = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction))
    registered = {ca.dest: ca.help for ca in sub._choices_actions}
    assert registered == COMMAND_HELP
    assert list(COMMAND_HELP) == [c for _, commands in COMMANDS for c in commands]


@pytest.mark.system
def test_rig_help_and_a_misspelt_command_import_no_command_module():
    import subprocess
    import sys

    code = (
        "import contextlib, io, sys\n"
        "from rig.cli import main\n"
        "for argv in (['--help'], ['sho']):\n"
        "    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
        "        try: main(argv)\n"
        "        except SystemExit: pass\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('rig.cli.') or m.split('.')[0] in "
        "('numba', 'dask', 'distributed', 'can', 'scipy', 'optuna', 'matplotlib'))))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["rig.cli.parser"], r.stdout
