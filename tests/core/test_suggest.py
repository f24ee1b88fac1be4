"""A misspelt command, option, choice, controller or profile name gets "did you mean …?" in its one line, and an
unknown option points at its own command's help."""

from __future__ import annotations

import pytest

from rig.cli import main
from rig.core.suggest import did_you_mean


@pytest.mark.parametrize(
    "argv, words",
    [
        (["rn"], "did you mean 'run'? (see rig --help)"),
        (["run", "paper/sine_025hz", "--controler", "arnnc"], "did you mean '--controller'? (see rig run --help)"),
        (
            ["suite", "paper/suite", "--jbos=2"],
            "rig suite: error: unrecognized arguments: --jbos=2; did you mean '--jobs' or '--json'?",
        ),
        (["export", ".", "-f", "mf5"], "did you mean 'mf4'?"),
        (["run", "paper/sine_025hz", "--controller", "arx"], "valid controllers: arc, arnnc"),
        (["run", "paper/sine_025hz", "--controller", "arx"], "did you mean 'arc'?"),
        (["run", "paper/sine_025h"], "paper/sine_025h: no such file; did you mean 'paper/sine_025hz'"),
    ],
)
def test_a_misspelling_gets_a_suggestion_in_one_line(argv, words, capsys):
    try:
        status = main(argv)
    except SystemExit as e:  # argparse's own errors exit
        status = e.code
    err = capsys.readouterr().err
    assert status == 2 and words in err and len(err.strip().splitlines()) == 1, err


def test_no_suggestion_for_what_looks_like_nothing(tmp_path, capsys):
    assert did_you_mean("zzzz", ["arc", "drc"]) == ""
    (tmp_path / "step.yaml").write_text("x: 1\n")
    assert main(["run", str(tmp_path / "stpe.yaml")]) == 2
    assert f"did you mean '{tmp_path / 'step.yaml'}'?" in capsys.readouterr().err  # a file beside it


@pytest.mark.system
def test_bash_completion_completes_commands_and_a_command_s_options():
    import subprocess

    from helpers import RIG

    script = (
        f"source <({RIG} completion bash); "
        'COMP_WORDS=(rig ru); COMP_CWORD=1; _shtab_rig 2>/dev/null; echo "${COMPREPLY[@]}"; '
        'COMP_WORDS=(rig suite x --jo); COMP_CWORD=3; _shtab_rig 2>/dev/null; echo "${COMPREPLY[@]}"'
    )
    out = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=120)
    assert out.stdout.split("\n")[:2] == ["run", "--jobs"], out.stdout + out.stderr
