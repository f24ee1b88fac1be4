"""The command line as a user meets it: exit statuses, one-line errors, and the files a run leaves."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
from helpers import (
    MAIN_EACH,
    REPO,
    SHORT_PROFILE,
    on_readonly_dir,
    one_line,
    rig,
    rig_popen,
    rig_process,
)

from rig.cli import main


def test_run_pass_and_record(short_file, tmp_path, capsys):
    assert main(["run", str(short_file), "--out", str(tmp_path / "r"), "--seed", "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("PASS") and f"record: {tmp_path / 'r'}" in out
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["seed"] == 2 and rec["outcome"] == "PASS"


def test_run_fail_exit_1(short_file, tmp_path):
    assert main(["run", str(short_file), "--out", str(tmp_path / "r"), "--set", "criteria.s1rms_mm.max=0.0001"]) == 1


def test_run_twice_is_bit_identical(tmp_path):
    prof = str(REPO / "profiles" / "paper" / "sine_025hz.yaml")
    for d in ("a", "b"):
        assert main(["run", prof, "--controller", "baseline", "--seed", "1", "--out", str(tmp_path / d)]) == 0
    assert (tmp_path / "a" / "signals.parquet").read_bytes() == (tmp_path / "b" / "signals.parquet").read_bytes()


@pytest.mark.parametrize(
    "args, words",
    [
        (["run", "nope.yaml"], "nope.yaml: no such file"),
        (["run", "{p}", "--controller", "lqr"], "valid controllers: arc, arnnc, arnnc_plus, baseline, drc"),
        (["run", "{p}", "--backend", "warp"], "unknown backend 'warp'; valid backends: "),
        (["run", "{p}", "--set", "reference.frequency_hz=-2"], "reference.frequency_hz"),
        (["run", "{p}", "--set", "nonsense"], "expected KEY.PATH=VALUE"),
        (["run", "{p}", "--seed", "minus"], "invalid int value"),
        (["run", "{p}", "--seed", "-4"], "--seed: must be >= 0"),
        (["run"], "required: PROFILE"),
        (["frobnicate"], "invalid choice"),
        (["suite", "{p}", "--jobs", "0"], "--jobs: must be >= 1"),
        (
            ["suite", "profiles/paper/suite.yaml", "--controllers", "arc", "--set", "controller.params.drc.k2=5"],
            "--set controller.params.drc.k2: this suite runs arc, so these parameters would be ignored",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(short_file, args, words):
    args = [a.replace("{p}", str(short_file)) for a in args]
    r = rig(*args)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert words in lines[0]
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("empty", ["", ",", " , "])
def test_an_empty_comma_list_is_refused_not_taken_for_every_one(empty, short_file, tmp_path, capsys):
    # the issue: --controllers "" ran the whole suite (the suite's own list), while "," was refused
    assert main(["run", str(short_file), "--rerun", "off", "--out", str(tmp_path / "r")]) == 0
    (tmp_path / "s.yaml").write_text("schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [short.yaml]\n")
    capsys.readouterr()
    run_dir, out = str(tmp_path / "r"), tmp_path / "out"
    for args in [
        ["suite", str(tmp_path / "s.yaml"), "--controllers", empty, "--rerun", "off", "--out", str(out)],
        ["plot", run_dir, "--panels", empty, "-o", str(out)],
        ["export", run_dir, "--columns", empty, "-o", str(out)],
        ["identify", str(tmp_path), "--params", empty, "--out", str(out)],
        ["identify", str(tmp_path), "--signals", empty, "--out", str(out)],
        ["study", "paper/study", "--sections", empty, "--out", str(out)],
    ]:
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"rig: error: {args[2]}"), (args, err)
        assert not out.exists(), args


def test_list_of_a_profiles_dir_that_is_not_one_is_refused(tmp_path, capsys):
    # the issue: "(none)" and exit 0, as for an empty directory
    (tmp_path / "f.yaml").write_text("x")
    for given, why in ((tmp_path / "nonexistent", "no such directory"), (tmp_path / "f.yaml", "not a directory")):
        assert main(["list", "--profiles-dir", str(given)]) == 2
        out, err = capsys.readouterr()
        assert out == "" and err == f"rig: error: --profiles-dir {given}: {why}\n"
    (tmp_path / "empty").mkdir()
    assert main(["list", "--profiles-dir", str(tmp_path / "empty")]) == 0  # a directory of no profiles is one
    assert "(none)" in capsys.readouterr().out


EXIT_GC = """
import atexit, gc, sys
from rig.cli import main
atexit.register(lambda: print("frozen at exit:", gc.get_freeze_count() > 0, file=sys.stderr))
sys.argv[1:] = sys.argv[2:] if sys.argv[1] == "--" else sys.argv[1:]
sys.exit(main())
"""


@pytest.mark.system
@pytest.mark.parametrize("args", [["run", "nope.yaml"], ["run", "--seed", "minus", "x.yaml"]])
def test_bad_input_exits_without_the_collections_of_the_interpreters_exit(args):
    # the issue: the line, then seconds of CPU on a loaded machine before the process ended — the interpreter's
    # exit collecting the ~100k objects the imports made (a cyclic GC pass each, ~0.1 s idle); nothing has run
    r = subprocess.run([sys.executable, "-c", EXIT_GC, "--", *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("error:") == 1, r.stderr
    assert r.stderr.endswith("frozen at exit: True\n"), r.stderr


@pytest.mark.system
def test_an_output_on_a_read_only_file_system_is_bad_input_before_anything_runs(short_file, tmp_path, capsys):
    # as --junit: the directory was made (or the figure written) as the first thing done, an OSError: exit 3
    assert main(["run", str(short_file), "--rerun", "off", "--out", str(tmp_path / "r")]) == 0
    capsys.readouterr()
    ro = tmp_path / "ro"
    ro.mkdir()
    commands = [
        ["study", "paper/study", "--sections", "readings", "--quiet", "--out", ro / "study"],
        ["identify", tmp_path / "r", "--no-figures", "--out", ro / "identify"],
        ["campaign", "profiles/campaigns/gain_sweep.yaml", "--quiet", "--out", ro / "campaign"],
        ["tune", "profiles/campaigns/tune_realistic.yaml", "--trials", "1", "--quiet", "--out", ro / "tune"],
        ["suite", "profiles/paper/suite.yaml", "-k", "step and baseline", "--rerun", "off", "--out", ro],
        ["plot", tmp_path / "r", "--out", ro / "p.png"],
    ]
    r = on_readonly_dir(ro, [sys.executable, "-c", MAIN_EACH, json.dumps([list(map(str, c)) for c in commands])])
    assert r.returncode == 0, r.stderr
    for cmd, (status, err) in zip(commands, json.loads(r.stdout), strict=True):
        assert status == 2 and err.count("\n") == 1, (cmd, err)
        assert f"--out {cmd[-1]}: " in err and "Read-only file system" in err, (cmd, err)
    assert list(ro.iterdir()) == []


def test_validate_everything_shipped():
    files = [str(p) for p in sorted((REPO / "profiles").rglob("*.yaml"))]
    r = rig("validate", *files)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("ok  ") == len(files)


def test_validate_reports_each_bad_file(short_file, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema_version: 1\n")
    r = rig("validate", str(short_file), str(bad))
    assert r.returncode == 2
    assert "ok  " in r.stdout and "bad.yaml: name: required field missing" in r.stderr


def test_list():
    r = rig("list")
    assert r.returncode == 0
    for word in (
        "shipped profiles",
        "paper/sine_025hz ",
        "stations/virtual_demo ",
        "suite",
        "controllers:",
        "baseline",
    ):
        assert word in r.stdout
    assert "backends:" in r.stdout and "sim" in r.stdout


def test_a_shipped_profile_runs_by_name_from_any_directory(tmp_path):
    r = rig(
        "run", "paper/sine_025hz", "--set", "duration_s=2", "--set", "metrics.window_s=1", "--rerun", "off",
        "--out", str(tmp_path / "run"), cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode in (0, 1), r.stderr
    assert (tmp_path / "run" / "record.json").is_file()
    # a file of the same name in the working directory wins over the shipped one
    (tmp_path / "paper").mkdir()
    (tmp_path / "paper" / "sine_025hz").write_text("not: [a, profile")
    r = rig("run", "paper/sine_025hz", "--out", str(tmp_path / "run2"), cwd=tmp_path)
    assert r.returncode == 2 and "paper/sine_025hz" in r.stderr and "malformed YAML" in r.stderr


@pytest.mark.system(serial=True)
def test_help_explains():
    r = rig("run", "--help")
    assert r.returncode == 0 and "--realtime" in r.stdout and "exit status" in r.stdout


@pytest.mark.system
def test_suite_with_jobs_and_junit(tmp_path, short_file):
    (tmp_path / "short2.yaml").write_text(
        SHORT_PROFILE.replace("name: short", "name: short2").replace("{max: 50}", "{max: 0.0001}")
    )
    suite = tmp_path / "suite.yaml"
    suite.write_text("schema_version: 1\nname: t\ncontrollers: [baseline]\nprofiles: [short.yaml, short2.yaml]\n")
    r = rig("suite", str(suite), "--jobs", "2", "--out", str(tmp_path / "out"), "--junit", str(tmp_path / "j.xml"))
    assert r.returncode == 1, r.stderr  # short2 fails its criterion
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["counts"] == {"PASS": 1, "FAIL": 1, "ERROR": 0, "ABORTED": 0}
    assert [x["profile"] for x in summary["runs"]] == ["short", "short2"]
    assert (tmp_path / "out" / "short_baseline" / "record.json").exists()
    assert "| short " in (tmp_path / "out" / "summary.md").read_text()
    junit = ET.parse(tmp_path / "j.xml").getroot()
    assert junit.tag == "testsuites" and junit.get("tests") == "2" and junit.get("failures") == "1"
    (ts,) = junit
    assert ts.get("hostname") and re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d", ts.get("timestamp"))
    assert [(c.get("classname"), c.get("name")) for c in ts.iter("testcase")] == [
        ("rig.t.short", "baseline"),
        ("rig.t.short2", "baseline"),
    ]
    props = {p.get("name"): p.get("value") for p in ts.find("properties")}
    assert props["controllers"] == "baseline" and props["rig.version"]
    assert ts.find("testcase[@classname='rig.t.short2']/failure").get("message").startswith("s1rms_mm = ")
    assert "short2" in r.stdout and "FAIL" in r.stdout
    assert "MB written" in r.stdout  # how much it wrote
    # stderr is not a terminal here: one plain line per finished run, no progress bar's carriage returns
    assert "\r" not in r.stderr and "\x1b" not in r.stderr
    done = [line for line in r.stderr.splitlines() if line.startswith("rig: suite t: ")]
    assert [d.split(" (")[0] for d in done] == ["rig: suite t: 1/2 runs", "rig: suite t: 2/2 runs"], r.stderr
    assert any("short2 × baseline: FAIL" in d for d in done)
    assert not (tmp_path / "out" / "short_baseline" / "run.rrd").exists()  # suites record Rerun only on request


def test_bench_json_runs():
    r = rig("bench", "--json", "--repeats", "1", "--peer-s", "0.05")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)  # the figures are printed, never judged here (speed belongs to rig bench)
    for k in ("speed_factor", "end_to_end_factor", "peer_speed_factor", "peer_ratio", "work_p50_us"):
        assert isinstance(d[k], float) and math.isfinite(d[k]) and d[k] > 0
    assert set(d["controller_cost_us"]) == {"baseline", "drc", "arc", "arnnc", "arnnc_plus"}


def test_bench_rerun_names_the_suites_size_as_measured():
    from rig.tools.bench.rerun import format_rerun

    mode = {"missed": 0, "late_p99_us": 0.1, "work_p50_us": 5.0, "work_p99_us": 9.0, "cpu_s": 1.0}
    r = {"off": mode, "save": {**mode, "samples_sent": 10, "rows_dropped": 0}, "cpu_per_sample_us": 0.1}
    text = format_rerun(r | {"suite_runs": 40, "suite_off_s": 8.0, "suite_save_s": 9.2, "suite_ratio": 1.15})
    assert "paper suite (40 runs, lockstep, 1 job): off 8.0 s, save 9.2 s (1.15×)" in text  # it said 32 for 40


@pytest.mark.system
def test_bench_startup_times_every_case():
    r = rig("bench", "--startup", "--json", "--repeats", "1")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)  # figures only: how fast a command starts belongs to rig bench, not to a test
    assert set(d["median_s"]) >= {"rig --version", "rig show --help", "rig run (0.5 s sim)", "every command module"}
    assert all(math.isfinite(s) and s > 0 for s in d["median_s"].values()) and d["every_module_over_show_help"] > 0
    assert "round 1 of 1" in r.stderr


@pytest.mark.system
def test_runs_without_jit_and_gives_the_same_bits(short_file, tmp_path):
    """The same code runs as plain Python with NUMBA_DISABLE_JIT=1 (for debugging the kernels), bit for bit."""
    args = ("--set", "duration_s=1.0", "--set", "metrics.window_s=0.5")
    # a process of its own: numba reads the variable as it is imported
    r = rig_process("run", str(short_file), "--out", str(tmp_path / "plain"), *args, env={"NUMBA_DISABLE_JIT": "1"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("PASS")
    assert rig("run", str(short_file), "--out", str(tmp_path / "jit"), *args).returncode == 0
    assert (tmp_path / "plain" / "signals.parquet").read_bytes() == (tmp_path / "jit" / "signals.parquet").read_bytes()


def test_run_over_the_virtual_can_bus_from_the_cli(short_file, tmp_path):
    r = rig(
        "run",
        str(short_file),
        "-i",
        "virtual",
        "-c",
        "cli-test",
        "--emulator",
        "--out",
        str(tmp_path / "r"),
        "--set",
        "duration_s=1.0",
        "--set",
        "metrics.window_s=0.5",
    )
    assert r.returncode == 0, r.stderr
    assert "CAN virtual/cli-test" in r.stdout and (tmp_path / "r" / "bus.log").exists()
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["backend"]["name"] == "can" and rec["backend"]["bitrate"] == 1_000_000


def test_station_file_and_bad_can_options(short_file, tmp_path):
    st = tmp_path / "station.yaml"
    st.write_text("backend:\n  interface: virtual\n  channel: station-test\n  bitrate: 500000\n")
    r = rig("run", str(short_file), "--station", str(st), "--emulator")
    assert r.returncode == 2 and "bus load 67% of 500 kbit/s exceeds 60%" in r.stderr
    r = rig("run", str(short_file), "--backend", "socketcan")
    assert r.returncode == 2 and "no interface" in r.stderr
    r = rig("run", str(short_file), "-i", "virtual", "-c", "x", "--fault", "boom@1", "--emulator")
    assert r.returncode == 2 and "--fault 'boom@1'" in r.stderr


@pytest.mark.system(serial=True)
@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])  # Ctrl-C, and a script's or a service manager's stop
def test_daq_emulator_starts_and_stops_on_ctrl_c_or_sigterm(signame):

    p = rig_popen("daq-emulator", "-i", "virtual", "-c", "emu-cli", "--duration-s", "5", stderr=subprocess.PIPE)
    try:
        first = p.stderr.readline()  # blocks until the emulator has started (imports can be slow on a cold machine)
        assert "daq-emulator on virtual/emu-cli" in first
        # at once: a Ctrl-C that lands as serving begins must stop it too (no sleep: nothing to wait for)
        p.send_signal(getattr(signal, signame))
        try:
            _, err = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGABRT)
            _, err = p.communicate(timeout=30)
            pytest.fail(f"the emulator did not stop on {signame} within 60 s; its threads:\n{err}")
        assert p.returncode == 0 and "stopped after" in err
    finally:
        if p.poll() is None:  # never leave it behind
            p.kill()
            p.wait(10)


@pytest.mark.system(serial=True)
def test_ctrl_c_stops_a_suite_with_a_summary_of_what_finished(tmp_path):
    import time

    p = rig_popen(
        "suite",
        str(REPO / "profiles" / "paper" / "suite.yaml"),
        "--quiet",
        "--rerun",
        "off",
        "--out",
        str(tmp_path / "s"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )

    def finished_runs() -> int:
        n = 0
        for f in (tmp_path / "s").glob("*/record.json"):
            with contextlib.suppress(OSError, ValueError):  # a record being replaced reads as nothing this time
                n += json.loads(f.read_text()).get("outcome") not in (None, "RUNNING")
        return n

    end = time.monotonic() + 120
    while finished_runs() < 1 and time.monotonic() < end:
        time.sleep(0.05)  # until one run has finished (imports can be slow on a cold machine)
    assert p.poll() is None, "the suite ended before it could be interrupted"
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert p.returncode == 130 and summary["interrupted"] and summary["interrupted_by"] == "SIGINT"
    assert [r for r in summary["runs"] if r["outcome"] in ("PASS", "FAIL")], "no finished run in the summary"
    assert 0 < len(summary["runs"]) < summary["cases_planned"]
    # every run that began has a complete record; a case Ctrl-C caught before its run began has none
    aborted = [r for r in summary["runs"] if r["outcome"] == "ABORTED" and "before the run started" not in r["reason"]]
    for r in aborted:
        assert (
            json.loads((tmp_path / "s" / f"{r['profile']}_{r['controller']}" / "record.json").read_text())["outcome"]
            == "ABORTED"
        )


@pytest.mark.parametrize(
    ("argv", "modules"),
    [
        (["show", "logs/x"], ("show",)),
        (["replay", "x.log"], ("run",)),
        (["list"], ("catalog",)),
        (["daq", "zero", "--help"], ("daq",)),
        (["--version"], ()),
    ],
)
def test_a_command_line_registers_only_its_commands_module(argv, modules):
    from rig.cli import COMMANDS, command_modules

    assert command_modules(argv) == modules
    every = tuple(m for m, _ in COMMANDS)
    assert command_modules([]) == command_modules(["-h"]) == command_modules(["rnu"]) == every


@pytest.mark.system
def test_a_command_starts_without_the_other_commands_imports():
    # every command's module used to be imported for any command line: 7-13 s of start-up on a loaded 2-core box
    code = (
        "import sys\nfrom rig.cli import main\n"
        "try:\n    main(['show', '--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('rig.cli.campaign', 'rig.cli.bench', 'distributed', 'optuna') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "[]"


@pytest.mark.system(serial=True)
def test_a_signal_after_the_command_decided_its_status_does_not_change_it():
    """A second SIGTERM that arrived while the interpreter exited (joining a pool, its threads) raised in an exit
    handler or ended the process by the signal (-15) instead of the command's status."""
    code = (
        "import os, signal, sys\n"
        "from rig.cli import main\n"
        "sys.argv = ['rig', 'list']\n"
        "status = main()\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "print('exit', status)\n"
        "sys.exit(status)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "exit 0" in r.stdout and "Traceback" not in r.stderr, r.stderr


def test_rig_run_given_a_suite_or_a_station_says_what_to_do():
    r = rig("run", REPO / "profiles/paper/suite.yaml")
    assert r.returncode == 2 and "run it with: rig suite" in r.stderr
    r = rig("run", REPO / "profiles/stations/can0.yaml")
    assert r.returncode == 2 and "give it as --station" in r.stderr


# -- the unit under test (issue 27 item 6) -------------------------------------------------------------------------

#: every command that writes a run's record, and what it needs besides the option to get as far as parsing it
RECORDING_COMMANDS = {
    "run": ["p.yaml"], "replay": ["r"], "suite": ["s.yaml"], "campaign": ["c.yaml"], "tune": ["t.yaml"],
    "jog": ["--to-m", "0"],
}  # fmt: skip


@pytest.mark.parametrize("command", RECORDING_COMMANDS)
@pytest.mark.parametrize(
    "option, value, got",
    [
        ("--dut", "", "got ''"),
        ("--operator", "ab\x1b[2J", "got 'ab\\x1b[2J'"),
        ("--dut", "x" * 65, "got 65 characters"),
    ],
)
def test_every_command_that_records_a_run_refuses_a_bad_dut_or_operator_in_one_line(command, option, value, got):
    line = one_line(rig(command, option, value, *RECORDING_COMMANDS[command]), 2)
    assert line.startswith(f"rig {command}: error: argument {option}: expected a non-empty printable string of at "
                           "most 64 characters, no control characters") and f", {got} (see " in line  # fmt: skip


def test_a_run_records_its_dut_operator_and_station_the_command_line_over_the_station_file(short_file, tmp_path):
    st = tmp_path / "bench.yaml"
    st.write_text("name: bench-7\ndut: CYL-0042\nbackend: {name: sim}\n")
    run = ["run", short_file, "--set", "duration_s=1", "--set", "metrics.window_s=0.5", "--rerun", "off"]
    for out, args, want in (
        ("a", ["--station", st, "--operator", "Zoë Müller"], {"dut": "CYL-0042", "operator": "Zoë Müller"}),
        ("b", ["--station", st, "--dut", "SN-1"], {"dut": "SN-1", "operator": None}),  # --dut wins; no operator
        ("c", ["--dut", "SN-2", "--operator", "bob"], {"dut": "SN-2", "operator": "bob", "station": None}),
        ("d", [], {"dut": None, "operator": None, "station": None}),  # nothing named: nothing guessed
    ):
        r = rig(*run, "--out", tmp_path / out, *args)
        assert r.returncode == 0, r.stderr
        uut = json.loads((tmp_path / out / "record.json").read_text())["uut"]
        assert uut == {"station": "bench-7", **want}, out
    shown = rig("show", tmp_path / "a")
    assert shown.returncode == 0 and "\nunit     DUT CYL-0042 · operator Zoë Müller · station bench-7\n" in shown.stdout
    assert "\nunit     DUT not given · operator not given · station none (no station file)\n" in rig(
        "show", tmp_path / "d").stdout  # fmt: skip


def test_a_replay_keeps_the_recorded_runs_dut_and_records_who_replayed_it(short_file, tmp_path):
    can = ["-i", "virtual", "-c", f"uut-{os.getpid()}", "--emulator"]
    r = rig("run", short_file, "--set", "duration_s=1", "--set", "metrics.window_s=0.5", *can, "--rerun", "off",
            "--out", tmp_path / "c", "--dut", "SN-9", "--operator", "alice")  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = rig("replay", tmp_path / "c", "--out", tmp_path / "rep", "--rerun", "off", "--operator", "bob")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "rep" / "record.json").read_text())["uut"] == {
        "dut": "SN-9", "operator": "bob", "station": None
    }  # fmt: skip
