"""``rig bench --startup`` (rig/tools/bench/startup.py): the command lines it times, the medians of its interleaved
rounds and their ratio, the case it names when a process fails, and the lines printed for given figures. The
processes and the clock are replaced: how fast a command starts belongs to ``rig bench``, not to a test."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from rig.core.errors import RigError
from rig.tools.bench import startup

#: seconds each case takes, round by round (3 rounds)
WALLS = {
    "python -c pass": [0.02, 0.03, 0.01],
    "rig --version": [0.10, 0.30, 0.20],
    "rig show --help": [0.40, 0.20, 0.30],
    "rig run --help": [0.50, 0.50, 0.50],
    "rig run (0.5 s sim)": [2.0, 3.0, 4.0],
    "every command module": [0.9, 1.5, 1.2],
}


def test_the_cases_are_this_interpreter_running_the_rig_and_the_run_writes_where_it_is_told(tmp_path):
    cases = startup._cases(tmp_path / "run-0")
    assert list(cases) == list(WALLS)
    assert all(argv[0] == sys.executable for argv in cases.values())
    assert cases["rig --version"][1:] == ["-m", "rig", "--version"]  # the module: no console script needed
    run = cases["rig run (0.5 s sim)"]
    assert run[1:4] == ["-m", "rig", "run"] and run[-2:] == ["--out", str(tmp_path / "run-0")]
    assert "--rerun" in run and run[run.index("--rerun") + 1] == "off"


def test_the_every_module_case_imports_each_command_module(monkeypatch):
    import importlib

    from rig.cli import COMMANDS

    code = startup._cases(Path("unused"))["every command module"][2]
    imported = []
    monkeypatch.setattr(importlib, "import_module", imported.append)
    exec(code, {})
    assert imported == ["rig.cli." + m for m, _ in COMMANDS] and len(imported) > 5


def _key(argv: list[str]) -> tuple[str, ...]:
    """A case's command line without the run's own directory (a new one each round)."""
    return tuple(argv[:-1]) if "--out" in argv else tuple(argv)


def _fake_processes(monkeypatch, fail: str | None = None):
    """Each case's process takes its WALLS seconds of a fake clock, round after round; ``fail`` exits 1."""
    clock = SimpleNamespace(now=0.0)
    seen: dict[str, int] = {}
    names = {_key(argv): name for name, argv in startup._cases(Path("x")).items()}

    def run(argv, **kw):
        name = names[_key(argv)]
        i = seen.get(name, 0)
        seen[name] = i + 1
        clock.now += WALLS[name][i]
        if name == fail:
            return subprocess.CompletedProcess(argv, 1, "", "Traceback ...\nImportError: no rig here\n")
        return subprocess.CompletedProcess(argv, 0, "", "")

    monkeypatch.setattr(startup, "subprocess", SimpleNamespace(run=run))
    monkeypatch.setattr(startup, "time", SimpleNamespace(perf_counter=lambda: clock.now))
    return seen


def test_startup_bench_reports_each_cases_median_over_interleaved_rounds_and_the_ratio(monkeypatch, capsys):
    seen = _fake_processes(monkeypatch)
    r = startup.startup_bench(repeats=3)
    assert seen == dict.fromkeys(WALLS, 3)
    assert r["repeats"] == 3
    assert r["median_s"] == pytest.approx(
        {
            "python -c pass": 0.02,
            "rig --version": 0.2,
            "rig show --help": 0.3,
            "rig run --help": 0.5,
            "rig run (0.5 s sim)": 3.0,
            "every command module": 1.2,
        }
    )
    assert r["every_module_over_show_help"] == pytest.approx(4.0)  # 1.2 s / 0.3 s: the medians' ratio
    assert [ln for ln in capsys.readouterr().err.splitlines()] == [
        f"bench --startup: round {i} of 3" for i in (1, 2, 3)
    ]


def test_a_case_whose_process_fails_is_named_with_its_last_line(monkeypatch):
    _fake_processes(monkeypatch, fail="rig show --help")
    with pytest.raises(RigError, match=r"^bench --startup: 'rig show --help' exited 1: ImportError: no rig here$"):
        startup.startup_bench(repeats=1, quiet=True)


def test_format_startup_prints_each_median_and_the_ratio():
    r = {
        "repeats": 5,
        "median_s": {"rig --version": 0.2345, "every command module": 1.5},
        "every_module_over_show_help": 3.26,
    }
    assert startup.format_startup(r).splitlines() == [
        "command start-up, wall time, median of 5 interleaved rounds:",
        "  rig --version            0.23 s",
        "  every command module     1.50 s",
        "  every command module / rig show --help: 3.3x (what any command line imported before it imported only its "
        "own module)",
    ]
