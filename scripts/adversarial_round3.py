"""The checks of issue 28 (round three) for ``scripts/adversarial.py --only round3``: each defect of the list, as a
user meets it — a command line, a signal at a seeded random moment, a fault, two busy loops — and what must now hold.

Every check returns ``(name, ok, detail)`` lines (a check that cannot run here, such as one needing user and mount
namespaces, holds with a detail that starts ``SKIPPED``); every run goes to the temporary directory it is given,
every process has a timeout, and nothing listens beyond loopback. The signal trials reuse
``scripts/signal_harness.py``'s :func:`trial` and :func:`busy_loops` and pick their moments from the seeded ``rng``.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from adversarial_faults import PY, REPO, SINE, Check, _no_traceback, full_filesystem
from signal_harness import RIG, busy_loops, trial

sys.path.insert(0, str(REPO / "tests"))  # tests/helpers.py: its read-only directory (on_readonly_dir)
SUITE = REPO / "profiles" / "paper" / "suite.yaml"
SHORT = ["--set", "duration_s=2", "--set", "metrics.window_s=1"]


def _rig(*args, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """``rig ARGS`` by its console script, as a user runs it."""
    return subprocess.run([str(RIG), *map(str, args)], cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          **kw)  # fmt: skip


def _lines(err: str) -> list[str]:
    return [x for x in err.splitlines() if x.strip()]


def _bad_input(r: subprocess.CompletedProcess, status: int = 2) -> list[str]:
    """What is wrong with the answer to bad input: not ``status``, not one line, a traceback or an internal error."""
    problems = [] if r.returncode == status else [f"exit {r.returncode}, expected {status}"]
    if len(_lines(r.stderr)) != 1:
        problems.append(f"{len(_lines(r.stderr))} lines on stderr")
    if not _no_traceback(r.stderr + r.stdout):
        problems.append("a traceback or internal error")
    return problems + ([f"stderr {r.stderr.strip()[-300:]!r}"] if problems else [])


def _read_only(ro_dir: Path, argv: list) -> subprocess.CompletedProcess | str:
    """``argv`` run with ``ro_dir`` read-only (tests/helpers.py's namespaces: root ignores permission bits); the
    reason as a string where the namespaces are not permitted here."""
    import pytest
    from helpers import on_readonly_dir

    try:
        return on_readonly_dir(ro_dir, argv)
    except pytest.skip.Exception as e:
        return f"SKIPPED: {e}"


def signals_to_suites(rng: random.Random, n: int, tmp: Path) -> list[Check]:
    """1, 2: SIGINT or SIGTERM at a random moment in [0, 8] s of ``rig suite --jobs 2``, every other trial beside two
    busy loops: the harness's rules (exit 130/143, an interrupted summary and JUnit, no process of the session alive
    10 s after, the pipes closed, no traceback or leak warning)."""
    fails, seen = [], []
    for i in range(n):
        signum = rng.choice((signal.SIGINT, signal.SIGTERM))
        delay_s = rng.uniform(0.0, 8.0)
        with busy_loops(i % 2 == 1):
            ok, what = trial("suite", signum, delay_s, tmp / f"sig_suite_{i}")
        seen.append(what.split(":")[0])
        if not ok:
            fails.append(f"{'loaded' if i % 2 else 'idle'}: {what}")
    name = f"1,2  SIGINT/SIGTERM at random moments to {n} suites --jobs 2, half beside two busy loops"
    return [(name, not fails, "; ".join(fails) or ", ".join(seen))]


def replays(tmp: Path) -> list[Check]:
    """3: a run on the emulator, replayed 5 times, idle and beside two busy loops in turn: every replay's verdict
    and mismatch count the same, and no mismatch (a loaded replay once found mismatches an idle one did not)."""
    run = tmp / "replay_src"
    r = _rig("run", SINE, "-i", "virtual", "-c", "rp1", "--emulator", *SHORT, "--rerun", "off", "--out", run)
    name = "3  a run on the emulator replayed 5×, idle and loaded in turn: the same verdict, 0 mismatches"
    if r.returncode != 0:
        return [(name, False, f"the run: exit {r.returncode}, {r.stderr.strip()[-300:]!r}")]
    seen, problems = [], []
    for i in range(5):
        with busy_loops(i % 2 == 1):
            x = _rig("replay", run, "--rerun", "off", "--out", tmp / f"replay_{i}", "--json")
        try:
            d = json.loads(x.stdout)
            seen.append((d["outcome"], d["outcome_reason"], d["replay"]["mismatches"], d["replay"]["ticks_compared"]))
        except (ValueError, KeyError, TypeError):
            problems.append(f"replay {i}: exit {x.returncode}, {x.stderr.strip()[-300:]!r}")
            continue
        if x.returncode != 0 or not _no_traceback(x.stderr):
            problems.append(f"replay {i}: exit {x.returncode}, {x.stderr.strip()[-300:]!r}")
    if len(set(seen)) > 1:
        problems.append(f"the replays differ: {seen}")
    if any(m for _, _, m, _ in seen):
        problems.append(f"mismatches: {[m for _, _, m, _ in seen]}")
    detail = f"{len(seen)} replays: {seen[0][0]}, {seen[0][2]} mismatches of {seen[0][3]} ticks" if seen else ""
    return [(name, not problems, "; ".join(problems) or detail)]


def junit_read_only(tmp: Path) -> list[Check]:
    """4: ``--junit`` into a read-only directory is bad input, one line, before any run directory is made."""
    ro = tmp / "ro_junit"
    ro.mkdir()
    out = tmp / "ro_junit_run"
    name = "4  rig run --junit into a read-only directory: exit 2, one line, no run directory"
    r = _read_only(ro, [RIG, "run", SINE, *SHORT, "--rerun", "off", "--out", out, "--junit", ro / "j.xml"])
    if isinstance(r, str):
        return [(name, True, r)]
    problems = _bad_input(r)
    if "Read-only file system" not in r.stderr or "--junit" not in r.stderr:
        problems.append(f"the line does not say --junit, read-only: {r.stderr.strip()!r}")
    if out.exists() or list(ro.iterdir()):
        problems.append(f"left: {out if out.exists() else ''} {[p.name for p in ro.iterdir()]}")
    return [(name, not problems, "; ".join(problems) or r.stderr.strip())]


def _station(d: Path, channel: str, emulator: bool) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    st = d / "bench.yaml"
    emu = ", emulator: true" if emulator else ""
    st.write_text(f"schema_version: 1\nname: bench\nbackend: {{interface: virtual, channel: {channel}{emu}}}\n")
    return st


def zero_through_link(tmp: Path) -> list[Check]:
    """5: ``rig daq zero`` through a symlinked station file writes the file it names and keeps the link."""
    st = _station(tmp / "zero_real", f"zlink-{os.getpid()}", emulator=True)
    original = st.read_text()
    link = tmp / "zero_link.yaml"
    link.symlink_to(st)
    r = _rig("daq", "zero", "--station", link, "--position-m", "0", "--hold-s", "0.2", "--timeout-s", "5",
             timeout=120)  # fmt: skip
    problems = [] if r.returncode == 0 and _no_traceback(r.stderr) else [f"exit {r.returncode}, {r.stderr[-300:]!r}"]
    if not (link.is_symlink() and link.resolve() == st.resolve()):
        problems.append("the link was replaced")
    text = st.read_text()
    if not text.startswith(original) or text.count("\nzero: {position_m: ") != 1:
        problems.append(f"the target holds {text[len(original) :][:200]!r} after its own lines")
    if sorted(p.name for p in st.parent.iterdir()) != [st.name]:
        problems.append(f"left beside it: {sorted(p.name for p in st.parent.iterdir())}")
    said = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
    return [("5  rig daq zero through a symlinked station: the target written, the link kept", not problems,
             "; ".join(problems) or said)]  # fmt: skip


def zero_read_only(tmp: Path) -> list[Check]:
    """6: on a station file it cannot write (a read-only file system, named or through a link), ``rig daq zero`` is
    bad input before it measures: no DAQ answers on the channel, so measuring would end exit 3, and slowly."""
    ro = tmp / "zero_ro"
    st = _station(ro, f"zro-{os.getpid()}", emulator=False)
    link = tmp / "zero_ro_link.yaml"
    link.symlink_to(st)  # the link's directory is writable, the file it names is not
    name = "6  rig daq zero on a read-only station (named, through a link): exit 2, one line, before measuring"
    problems, walls = [], []
    for path in (st, link):
        t0 = time.monotonic()
        r = _read_only(ro, [RIG, "daq", "zero", "--station", path, "--position-m", "0"])
        walls.append(time.monotonic() - t0)
        if isinstance(r, str):
            return [(name, True, r)]
        problems += [f"{path.name}: {p}" for p in _bad_input(r)]
        if f"{st}: cannot write it (Read-only file system)" not in r.stderr:
            problems.append(f"{path.name}: {r.stderr.strip()[-300:]!r}")
    if "zero:" in st.read_text():
        problems.append("the station was written")
    return [(name, not problems, "; ".join(problems) or f"{max(walls):.1f} s at most")]


def _damage(signals: Path, how: str, rng: random.Random) -> None:
    data = signals.read_bytes()
    if how == "truncated":
        signals.write_bytes(data[: len(data) // 2])
    elif how == "random bytes":
        signals.write_bytes(rng.randbytes(len(data)))
    else:
        signals.unlink()


def damaged_report(rng: random.Random, tmp: Path) -> list[Check]:
    """8: ``rig report RUN`` of a run whose signals.parquet is damaged: not exit 0, and the page written and saying
    so (it was exit 0, a page without a figure and no word of why)."""
    src = tmp / "report_src"
    r = _rig("run", SINE, *SHORT, "--rerun", "off", "--out", src)
    name = "8  rig report of a damaged signals.parquet (truncated, random bytes, deleted): not 0, the page says so"
    if r.returncode != 0:
        return [(name, False, f"the run: exit {r.returncode}, {r.stderr.strip()[-300:]!r}")]
    problems, statuses = [], []
    for how in ("truncated", "random bytes", "deleted"):
        run = tmp / f"report_{how.replace(' ', '_')}"
        shutil.copytree(src, run)
        _damage(run / "signals.parquet", how, rng)
        r = _rig("report", run)
        statuses.append(f"{how} {r.returncode}")
        page = run / "report.html"
        text = page.read_text() if page.is_file() else ""
        if r.returncode == 0 or not _no_traceback(r.stderr) or len(_lines(r.stderr)) != 1:
            problems.append(f"{how}: exit {r.returncode}, {r.stderr.strip()[-300:]!r}")
        if 'class="damaged">No figure: ' not in text:
            problems.append(f"{how}: the page {'does not say so' if text else 'is not written'}")
    return [(name, not problems, "; ".join(problems) or "exit " + ", ".join(statuses))]


def pytest_plugin(tmp: Path) -> list[Check]:
    """9: the pytest plugin's ``--rig-out`` naming a file is pytest's usage error, one line, before any item."""
    cwd = tmp / "pytest_cwd"
    cwd.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "RIG_PYTEST_OUT"}
    r = subprocess.run([PY, "-m", "pytest", "-p", "no:cacheprovider", "--rig-suite", "paper/suite", "--rig-out",
                        "/etc/passwd"], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    problems = _bad_input(r, status=4)
    if "--rig-out /etc/passwd" not in r.stderr:
        problems.append(f"the line does not name --rig-out: {r.stderr.strip()!r}")
    if any(w in r.stdout for w in ("passed", "failed", "PASSED", "FAILED", "error")) or list(cwd.iterdir()):
        problems.append(f"items ran: {r.stdout.strip()[-300:]!r}, {[p.name for p in cwd.iterdir()]}")
    return [("9  pytest --rig-suite paper/suite --rig-out /etc/passwd: exit 4, one usage line, no item", not problems,
             "; ".join(problems) or r.stderr.strip())]  # fmt: skip


def bad_commands(tmp: Path) -> list[Check]:
    """12, 13: bad input that escaped as an internal error or ran something: exit 2, one line, nothing run."""
    results = []
    for item, argv, out in (
        ("12", ["jog", "--to-m", "5", "-i", "virtual", "-c", "j", "--emulator"], None),
        ("13", ["suite", SUITE, "--controllers", "", "--rerun", "off", "--out", tmp / "empty_controllers"],
         tmp / "empty_controllers"),
        ("13", ["list", "--profiles-dir", "/nonexistent"], None),
    ):  # fmt: skip
        r = _rig(*argv, timeout=120)
        problems = _bad_input(r)
        if out is not None and out.exists():
            problems.append(f"{out} was made")
        shown = " ".join(f"'{a}'" if a == "" else str(a).replace(str(tmp), "T") for a in argv)
        detail = "; ".join(problems) or r.stderr.strip()
        results.append((f"{item}  rig {shown}: exit 2, one line", not problems, detail))
    return results


def _timed(argv: list, timeout_s: float = 120) -> tuple[float | None, int | None, str]:
    """Run ``rig argv``; returns (seconds from its first ``error:`` line on stderr to its exit, exit status, stderr).
    stderr is read line by line as it comes, each line stamped when it arrives."""
    p = subprocess.Popen([str(RIG), *map(str, argv)], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)  # fmt: skip
    stamped: list[tuple[float, str]] = []

    def read() -> None:
        for line in iter(p.stderr.readline, ""):
            stamped.append((time.monotonic(), line))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        status = p.wait(timeout_s)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        status = None
    exited = time.monotonic()
    reader.join(10)
    first = next((t for t, line in stamped if "error:" in line), None)
    return (exited - first if first is not None else None), status, "".join(line for _, line in stamped)


def exits_at_once(tmp: Path) -> list[Check]:
    """16: bad input exits at once — from the error line on stderr to the process's exit (it once took seconds to
    tear down what it had started before it checked its input). Fails above 2 s, a bound a loaded box meets; the
    detail carries the real figures."""
    cases = [
        ["run", SINE, "--set", "duration_s=-1", "--rerun", "off", "--out", tmp / "slow_run"],
        ["suite", SUITE, "--controllers", "", "--rerun", "off", "--out", tmp / "slow_suite"],
        ["campaign", REPO / "profiles/campaigns/gain_sweep.yaml", "--scheduler", "not a url", "--quiet", "--out",
         tmp / "slow_campaign"],
        ["campaign", REPO / "profiles/campaigns/gain_sweep.yaml", "--workers", "0", "--quiet", "--out",
         tmp / "slow_campaign0"],
        ["tune", REPO / "profiles/campaigns/tune_realistic.yaml", "--trials", "0", "--quiet", "--out",
         tmp / "slow_tune"],
        ["jog", "--to-m", "5", "-i", "virtual", "-c", "j", "--emulator"],
    ]  # fmt: skip
    gaps, problems = [], []
    for argv in cases:
        gap, status, err = _timed(argv)
        what = f"rig {argv[0]} {argv[-1] if argv[-2] == '--out' else argv[1]}".replace(str(tmp), "T")
        if gap is None or status != 2 or not _no_traceback(err) or len(_lines(err)) != 1:
            problems.append(f"{what}: exit {status}, {err.strip()[-300:]!r}")
        if gap is not None:
            gaps.append(gap)
            if gap > 2.0:
                problems.append(f"{what}: {gap * 1e3:.0f} ms from the error line to the exit")
        if argv[-2] == "--out" and Path(argv[-1]).exists():
            problems.append(f"{what}: its output directory was left")
    figures = (f"error line to exit: median {statistics.median(gaps) * 1e3:.0f} ms, max {max(gaps) * 1e3:.0f} ms "
               f"over {len(gaps)} command lines") if gaps else "no error line seen"  # fmt: skip
    name = f"16  bad input exits at once ({len(cases)} command lines): at most 2 s from the error line to the exit"
    return [(name, not problems, "; ".join([*problems, figures]))]


def campaign_interrupts(rng: random.Random, n: int, tmp: Path) -> list[Check]:
    """10: SIGINT at a random moment in [1, 10] s of ``rig campaign --workers 2``, every other trial beside two busy
    loops: exit 130, the summary written, no traceback (nor distributed's "AssertionError: Status.init", which the
    harness looks for too) on stderr."""
    fails, seen = [], []
    for i in range(n):
        delay_s = rng.uniform(1.0, 10.0)
        with busy_loops(i % 2 == 1):
            ok, what = trial("campaign", signal.SIGINT, delay_s, tmp / f"sig_campaign_{i}")
        seen.append(what.split(":")[0])
        if not ok:
            fails.append(f"{'loaded' if i % 2 else 'idle'}: {what}")
    name = f"10  SIGINT at random moments in [1, 10] s to {n} campaigns --workers 2, half beside two busy loops"
    return [(name, not fails, "; ".join(fails) or ", ".join(seen))]


def round_three(rng: random.Random, trials: int, tmp: Path) -> list[Check]:
    """Issue 28's list, one check per item (7, rig recover on a full filesystem, is adversarial_faults.py's
    :func:`full_filesystem`); ``trials`` signal trials of each kind."""
    tmp.mkdir(parents=True, exist_ok=True)
    out: list[Check] = []
    out += signals_to_suites(rng, trials, tmp)
    for check in (replays, junit_read_only, zero_through_link, zero_read_only, full_filesystem, pytest_plugin,
                  bad_commands, exits_at_once):  # fmt: skip
        out += check(tmp)
    out += damaged_report(rng, tmp)
    out += campaign_interrupts(rng, trials, tmp)
    return out
