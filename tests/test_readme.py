"""The command blocks of the README and of docs/: the README's first block runs as a reader walks it (short
durations), every console block shows what its commands print, and every ``rig …`` line of a ``sh`` block is a
command line the CLI accepts, and a ``rig run`` of a shipped profile passes the checks made before a run (its
profile, its --set overrides, its controller's parameters). Documentation that drifts from the CLI fails here."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from helpers import REPO, RT_MARGIN_ARGS

from rig.cli import build_parser
from rig.cli.common import command_line_overrides, plant_overlay
from rig.cli.run import _refuse_ignored_overrides
from rig.profile.load import load_profile

#: placeholders a reader fills in (``logs/<run>``, ``…``) and optional-argument syntax (``[--json]``)
_PLACEHOLDER = re.compile(r"<[^>]*>|…|\[-")


#: the pages whose examples are tested: the README and every page of docs/
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def _text() -> str:
    return "\n".join(p.read_text() for p in PAGES)


def readme_commands() -> list[str]:
    text = _text()
    out = []
    for block in re.findall(r"```sh\n(.*?)```", text, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            if not line.startswith("rig "):  # other tools' lines (python -c "…; …") are tested where they run
                continue
            for part in line.split(";"):
                words = shlex.split(part, comments=True)
                if words[:1] == ["rig"] and not _PLACEHOLDER.search(part.split("#", 1)[0]):
                    out.append(shlex.join(words))
    return out


COMMANDS = readme_commands()


def test_the_readme_has_command_blocks():
    assert len(COMMANDS) > 20 and any(c.startswith("rig run ") for c in COMMANDS)


@pytest.fixture(scope="module")
def walkthrough(tmp_path_factory) -> Path:
    """The checkout's shipped folders, and the files the README's earlier steps (or the reader) would have made: a
    tuned overrides file, an identified plant overlay, a station file of one's own."""
    d = tmp_path_factory.mktemp("readme")
    for name in ("profiles", "examples"):
        (d / name).symlink_to(REPO / name)
    (d / "logs/tune").mkdir(parents=True)
    (d / "logs/tune/best.yaml").write_text("overrides: [controller.params.arnnc.k1_per_s=30]\n")
    (d / "logs/calibration").mkdir(parents=True)
    (d / "logs/calibration/plant_fit.yaml").write_text("plant:\n  params: {fc_ext_n: 45.0}\n")
    (d / "bench.yaml").write_text((REPO / "profiles/stations/virtual_demo.yaml").read_text())
    return d


@pytest.mark.parametrize("command", COMMANDS)
def test_a_readme_command_line_is_one_the_cli_accepts(command, walkthrough, monkeypatch):
    monkeypatch.chdir(walkthrough)
    try:
        a = build_parser().parse_args(shlex.split(command)[1:])
    except SystemExit as e:
        pytest.fail(f"README: {command!r} does not parse (exit {e.code})")
    if a.command == "run" and Path(a.profile).is_file():
        prof = load_profile(a.profile, a.overrides, plant_overlay=plant_overlay(a))
        _refuse_ignored_overrides(prof, a.controller, command_line_overrides(a))


def readme_console_blocks() -> list[tuple[str, int | None, str]]:
    """The README's ``console`` blocks: each ``$ rig …`` command, the exit status its comment states ("exit N"),
    and the output shown under it (up to the next ``$``)."""
    text = _text()
    out = []
    for block in re.findall(r"```console\n(.*?)```", text, re.S):
        for chunk in re.split(r"^\$ ", block, flags=re.M)[1:]:
            command, _, shown = chunk.partition("\n")
            status = re.search(r"#\s*exit (\d+)", command)
            out.append((command.split("#", 1)[0].strip(), int(status.group(1)) if status else None, shown))
    return out


CONSOLE = readme_console_blocks()


def test_the_readme_has_console_blocks():
    assert len(CONSOLE) >= 2


@pytest.mark.system
@pytest.mark.parametrize(("command", "status", "shown"), CONSOLE, ids=[c for c, _, _ in CONSOLE])
def test_a_readme_console_block_shows_what_the_command_prints(command, status, shown, tmp_path):
    import subprocess
    import sys

    rig_bin = str(Path(sys.executable).parent / "rig")
    r = subprocess.run(command.replace("rig ", f"{rig_bin} ", 1), shell=True, cwd=REPO, capture_output=True,
                       text=True, timeout=300, stdin=subprocess.DEVNULL)  # fmt: skip
    if status is not None:
        assert r.returncode == status, r.stdout + r.stderr
    # the README folds long lines: compared word for word
    assert (r.stdout + r.stderr).split() == shown.split(), r.stdout + r.stderr


#: what a README command gets to run in seconds: short runs, no recording
SHORT_SETS = ["--set", "duration_s=1.5", "--set", "metrics.window_s=0.5", "--set", "metrics.convergence_window_s=0.5"]
#: the first command block ("Using it") as a reader walks it, on the simulated plant; the rest of the README's
#: commands need a bench, a long run or a cluster, and are parsed and checked above
WALK = [
    "rig run profiles/paper/sine_025hz.yaml --controller arnnc --seed 1 --out logs/my_run",
    "rig run profiles/paper/load_5kg.yaml --controller arc --set plant.payload_kg=3 --set controller.params.arc.k2=500",
    "rig run profiles/paper/load_5kg.yaml --controller arc --set plant.payload_kg=3 --print-config",
    "rig run profiles/paper/sine_025hz.yaml --realtime",
    "rig run profiles/paper/sine_025hz.yaml --controller arnnc --warm-start logs/my_run",
    "rig list",
    "rig check controller arnnc",
    "rig show logs/my_run",
    "rig plot logs/my_run",
    "rig report logs/my_run",
    "rig study profiles/paper/study.yaml --dry-run",
]


def test_the_walk_is_the_readmes():
    assert set(WALK) <= set(COMMANDS)


@pytest.mark.system(serial=True)
def test_the_readmes_first_block_runs_as_a_reader_walks_it(walkthrough, tmp_path):
    import subprocess
    import sys

    rig_bin = str(Path(sys.executable).parent / "rig")
    for command in WALK:
        words = shlex.split(command)
        if words[1] == "run":
            if "--print-config" not in words and "--out" not in words:
                words += ["--out", str(tmp_path / f"run{WALK.index(command)}")]
            words += [*SHORT_SETS, "--rerun", "off"]
            if "--realtime" in words:  # a loaded machine may start a tick late: not what this walk is about
                words += RT_MARGIN_ARGS
        r = subprocess.run([rig_bin, *words[1:]], cwd=walkthrough, capture_output=True, text=True, timeout=300)
        # a 1.5 s run may fail the profile's criteria (exit 1): a verdict, not a broken command
        assert r.returncode in (0, 1), f"{command}: exit {r.returncode}\n{r.stdout}{r.stderr}"
        assert "Traceback" not in r.stderr and "internal error" not in r.stderr, f"{command}\n{r.stderr}"
    assert (walkthrough / "logs/my_run/plot.png").is_file() and (walkthrough / "logs/my_run/report.html").is_file()
