"""``rig completion SHELL``: the shell's tab completion of every command and option (shtab, from the parser)."""

from __future__ import annotations

import argparse

from rig.cli.parser import COMMAND_HELP

SHELLS = ("bash", "zsh", "tcsh")


def register(sub) -> None:
    p = sub.add_parser(
        "completion",
        help=COMMAND_HELP["completion"],
        description="Print a script that completes rig's commands, options and choices in your shell. Bash: "
        "rig completion bash > ~/.local/share/bash-completion/completions/rig (or source <(rig completion bash) "
        'in ~/.bashrc). Zsh: rig completion zsh > "${fpath[1]}/_rig". Generated from the same parser as --help, '
        "so it never goes stale.",
        epilog="exit status: 0 printed, 2 an unknown shell",
    )
    p.add_argument("shell", choices=SHELLS, help="the shell")
    p.set_defaults(handler=cmd_completion)


def _words(name: str, words: list[str], files: bool = False) -> dict[str, object]:
    """A shtab completer offering ``words`` (and, with ``files``, file names too: a shipped name or a path)."""
    listed = " ".join(words)
    bash = (
        f"_rig_complete_{name}() {{\n  compgen -W '{listed}' -- \"$1\"\n"
        + ('  compgen -f -- "$1"\n' if files else "")
        + "}\n"
    )
    return {
        "bash": f"_rig_complete_{name}",
        "zsh": "_files" if files else f"({listed})",
        "tcsh": "f" if files else f"({listed})",
        "preamble": {"bash": bash},
    }


def completers() -> dict[str, dict[str, object]]:
    """What the rig's names complete to, as the completion script is written: the shipped files' names, the
    controllers and backends (built in and installed), the stations, the --rerun modes."""
    from rig.controllers import controller_names
    from rig.drivers import backend_names
    from rig.profile.catalog import shipped_files, shipped_name
    from rig.run.telemetry import MODES

    names = [n for n in map(shipped_name, shipped_files()) if n]
    return {
        "spec": _words("spec", names, files=True),
        "station": _words("station", [n for n in names if n.startswith("stations/")], files=True),
        "controller": _words("controller", controller_names()),
        "backend": _words("backend", backend_names()),
        "rerun": _words("rerun", list(MODES)),
    }


def annotate(parser: argparse.ArgumentParser, table: dict[str, dict[str, object]]) -> None:
    """Give every argument that takes one of the rig's names its completer from ``table`` (:func:`completers`),
    through every subcommand."""
    from rig.profile.catalog import spec_path

    by_option = {"--controller": "controller", "--controllers": "controller", "--backend": "backend",
                 "--rerun": "rerun", "--station": "station"}  # fmt: skip
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # an alias shares its parser
                annotate(sub, table)
            continue
        kind = next((by_option[o] for o in action.option_strings if o in by_option), None)
        if kind is None and action.type is spec_path:
            kind = "spec"
        if kind is not None:
            action.complete = table[kind]  # type: ignore[attr-defined]


def cmd_completion(a: argparse.Namespace) -> int:
    import shtab

    from rig.cli import build_parser  # here: rig.cli imports this module to register it

    parser = build_parser()
    annotate(parser, completers())
    print(shtab.complete(parser, shell=a.shell))
    return 0
