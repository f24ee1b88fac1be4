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


def cmd_completion(a: argparse.Namespace) -> int:
    import shtab

    from rig.cli import build_parser  # here: rig.cli imports this module to register it

    print(shtab.complete(build_parser(), shell=a.shell))
    return 0
