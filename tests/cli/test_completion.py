"""rig.cli.completion: rig completion SHELL prints a completion script of every command and option, from the same
parser as --help; an unknown shell is one line and exit 2."""

from __future__ import annotations

import shutil
import subprocess

import pytest
from helpers import one_line, rig

from rig.cli import COMMANDS, build_parser
from rig.cli import completion as cli_completion

EVERY_COMMAND = [c for _, commands in COMMANDS for c in commands]


def test_the_shells_are_the_choices():
    assert cli_completion.SHELLS == ("bash", "zsh", "tcsh")
    a = build_parser(["completion"]).parse_args(["completion", "zsh"])
    assert a.shell == "zsh" and a.handler is cli_completion.cmd_completion


@pytest.mark.parametrize("shell", cli_completion.SHELLS)
def test_the_script_names_every_command(shell):
    r = rig("completion", shell)
    assert r.returncode == 0 and r.stderr == ""
    missing = [c for c in EVERY_COMMAND if c not in r.stdout]
    assert missing == []


@pytest.mark.system  # bash -n, a process of its own
def test_the_bash_script_completes_a_commands_options_and_choices_and_is_valid_bash():
    r = rig("completion", "bash")
    script = r.stdout
    assert "complete -o bashdefault -F _shtab_rig rig" in script
    for option in ("--rerun", "--controllers", "--junit", "--allow-unfit-platform", "--probe-s"):
        assert option in script, option
    assert "'controller' 'backend'" in script or "controller backend" in script  # rig check's choices
    bash = shutil.which("bash")
    if bash:
        p = subprocess.run([bash, "-n"], input=script, capture_output=True, text=True, timeout=30)
        assert p.returncode == 0, p.stderr


def test_an_unknown_shell_is_one_line_and_exit_2_with_a_suggestion():
    r = rig("completion", "bahs")
    line = one_line(r, 2)
    assert "argument shell: invalid choice: 'bahs'" in line and "did you mean 'bash'?" in line
    assert r.stdout == ""
    assert "required: shell" in one_line(rig("completion"), 2)


def _bash_completes(script_path, *words: str) -> list[str]:
    """What bash's completion of ``rig WORDS`` offers (the last word the one being completed)."""
    line = " ".join(("rig", *words))
    prog = "\n".join([f"source {script_path}", f"COMP_WORDS=(rig {' '.join(words)})", f"COMP_CWORD={len(words)}",
                      f"COMP_LINE='{line}'", f"COMP_POINT={len(line)}", "_shtab_rig",
                      "printf '%s\\n' \"${COMPREPLY[@]}\"", ""])  # fmt: skip
    p = subprocess.run([shutil.which("bash"), "--norc"], input=prog, capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    return p.stdout.split()


@pytest.mark.system  # bash, a process of its own
@pytest.mark.skipif(not shutil.which("bash"), reason="no bash")
def test_bash_completes_controllers_backends_rerun_modes_stations_and_shipped_names(tmp_path):
    script = tmp_path / "rig.bash"
    script.write_text(rig("completion", "bash").stdout)
    assert set(_bash_completes(script, "run", "--controller", "arn")) == {"arnnc", "arnnc_plus"}
    assert _bash_completes(script, "run", "--rerun", "sa") == ["save"]
    assert "canopen" in _bash_completes(script, "run", "--backend", "ca")
    assert "stations/canopen_demo" in _bash_completes(script, "run", "--station", "stations/can")
    assert "paper/sine_025hz" in _bash_completes(script, "run", "paper/sine_0")
    assert "paper/suite" in _bash_completes(script, "suite", "paper/su")
