#!/usr/bin/env python3
"""Seeded signal trials against the batch commands (issue 28): SIGINT or SIGTERM at a random moment of a suite,
campaign, tune or study, idle or with two busy loops beside it.

    .venv/bin/python scripts/signal_harness.py [--seed N] [--trials 40] [--commands suite,campaign,tune,study]
                                               [--max-delay-s 8] [--load half|none|all] [--keep DIR]

Each trial starts the command in a session of its own (so that every process it starts can be found again, even
one re-parented to init), with stdout and stderr on pipes as a CI job holds them, and sends the signal to the
command's process (as ``kill`` or a CI runner's cancel does) after a delay drawn from [0, max-delay-s]. A trial
holds when:

* the exit status is the signal's (130 for SIGINT, 143 for SIGTERM), or a normal status (0, 1) when the command had
  written its summary for the last time before the signal came (its status was decided: a signal during the
  interpreter's exit changes nothing, by design), or the signal itself (-n) when it came within the interpreter's
  own start-up, before any of the rig's code ran and with nothing written;
* once the command wrote anything in its output directory, its summary is there, with ``interrupted`` true (or
  ``interrupted_by``: stopped after its runs) when the signal came before that (a signal that reached the command
  is never lost), and the JUnit file beside it;
* the caller's pipes close (no process of the batch holds them) and no process of the command's session is alive
  10 s after it exited;
* stderr has no traceback, no "AssertionError" and no "leaked semaphore" or "leaked shared_memory" warning.

Prints one line per failing trial and a summary per command; exit 0 when every trial holds. Everything runs on this
machine (the campaign's and tune's Dask clusters bind to 127.0.0.1), in a temporary directory unless ``--keep``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RIG = Path(sys.executable).with_name("rig")
SHORT = ["--set", "duration_s=2", "--set", "metrics.window_s=1"]

#: per command: its arguments after ``rig`` (``OUT`` is replaced by the trial's output directory), and the summary
#: file its output directory holds once it has run (with ``interrupted`` in it)
COMMANDS: dict[str, tuple[list[str], str]] = {
    "suite": (
        ["suite", "paper/suite", "--controllers", "baseline,drc", "--jobs", "2", "--rerun", "off", *SHORT,
         "--out", "OUT", "--junit", "OUT/junit.xml"],
        "summary.json",
    ),
    "campaign": (
        ["campaign", "campaigns/gain_sweep", "--workers", "2", *SHORT, "--quiet", "--no-figures", "--out", "OUT"],
        "summary.json",
    ),
    "tune": (
        ["tune", "campaigns/tune_realistic", "--trials", "4", "--workers", "2", *SHORT, "--quiet", "--out", "OUT"],
        "tune_summary.json",
    ),
    "study": (["study", "paper/study", "--jobs", "2", "--sections", "readings", "--quiet", "--out", "OUT"],
              "study.json"),
}  # fmt: skip


def _session_pids(sid: int) -> list[int]:
    """The live (not zombie) processes of session ``sid``."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        with contextlib.suppress(OSError, IndexError, ValueError):
            stat = (d / "stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            if int(fields[3]) == sid and fields[0] != "Z":
                pids.append(int(d.name))
    return pids


def _drain(stream, sink: list[str], closed: threading.Event) -> None:
    for line in iter(stream.readline, ""):
        sink.append(line)
    closed.set()


def _after_exit(sid: int, exited: float, closed: list[threading.Event]) -> list[str]:
    """What is wrong 10 s after the command exited: pipes still held, processes of its session alive (killed)."""
    problems = []
    if not all(ev.wait(max(0.0, exited + 10 - time.monotonic())) for ev in closed):
        problems.append("the caller's pipes still open 10 s after the exit")
    alive = _session_pids(sid)
    while alive and time.monotonic() < exited + 10:
        time.sleep(0.2)
        alive = _session_pids(sid)
    if alive:
        problems.append(f"processes of the session alive 10 s after the exit: {alive}")
        for pid in alive:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    return problems


def _decided_before(out: Path, summary_name: str, sent_at: float | None) -> bool:
    """Whether the batch had written its summary for the last time before the signal was sent (``sent_at``, wall
    clock): its status was decided, and a signal during the interpreter's exit rightly changes nothing."""
    summary = out / summary_name
    return sent_at is None or (summary.exists() and summary.stat().st_mtime <= sent_at)


def _outputs(out: Path, summary_name: str, junit: bool, decided: bool) -> list[str]:
    """What is wrong with the output directory: a started batch has its summary (saying it was interrupted, or
    stopped after its runs, when the signal came before it was decided) and its JUnit file."""
    if not (out.exists() and any(out.iterdir())):
        return []
    summary = out / summary_name
    if not summary.exists():
        return [f"no {summary_name} in a started output directory"]
    problems = []
    with contextlib.suppress(ValueError, OSError):
        s = json.loads(summary.read_text())
        if not decided and not (s.get("interrupted") or s.get("interrupted_by")):
            problems.append(f"{summary_name}: interrupted is {s.get('interrupted')!r} after the signal")
    if junit and not (out / "junit.xml").exists():
        problems.append("no JUnit file beside the summary")
    return problems


def trial(command: str, signum: int, delay_s: float, out: Path, timeout_s: float = 600.0) -> tuple[bool, str]:
    """One trial; returns (held, what was seen)."""
    argv, summary_name = COMMANDS[command]
    argv = [a.replace("OUT", str(out)) for a in argv]
    t0 = time.monotonic()
    p = subprocess.Popen([str(RIG), *argv], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)  # fmt: skip
    err: list[str] = []
    outl: list[str] = []
    closed = [threading.Event(), threading.Event()]
    for stream, sink, ev in ((p.stdout, outl, closed[0]), (p.stderr, err, closed[1])):
        threading.Thread(target=_drain, args=(stream, sink, ev), daemon=True).start()
    sent_at = None
    try:
        p.wait(delay_s)
    except subprocess.TimeoutExpired:
        sent_at = time.time()
        p.send_signal(signum)
    try:
        status = p.wait(timeout_s)
    except subprocess.TimeoutExpired:
        status = None
    exited = time.monotonic()
    problems = [] if status is not None else [f"no exit within {timeout_s:.0f} s"]
    problems += _after_exit(p.pid, exited, closed)
    expected = {signal.SIGINT: 130, signal.SIGTERM: 143}[signum]
    decided = _decided_before(out, summary_name, sent_at)
    # a signal within the interpreter's own start-up, before any of the rig's code ran, ends it by the signal (the
    # shell reports 128 + n): right, as long as nothing was started or written
    unborn = status == -signum and not out.exists()
    if status is not None and status != expected and not (decided and status in (0, 1)) and not unborn:
        problems.append(f"exit {status}, expected {expected}")
    problems += _outputs(out, summary_name, "--junit" in argv, decided)
    text = "".join(err)
    if "Traceback" in text:
        problems.append("a traceback on stderr: " + text[text.index("Traceback") :][-300:].replace("\n", " | "))
    # distributed's teardown of a cluster a signal met as it started printed "AssertionError: Status.init" without
    # a traceback (issue 28 item 10)
    problems += [
        f"'{w}' on stderr" for w in ("leaked semaphore", "leaked shared_memory", "AssertionError") if w in text
    ]
    seen = f"{command} {signal.Signals(signum).name} at {delay_s:.2f} s: exit {status} after {exited - t0:.1f} s"
    return not problems, seen + ("; " + "; ".join(problems) if problems else "")


@contextlib.contextmanager
def busy_loops(on: bool):
    """Two busy loops at low priority (one per core) while the block runs, when ``on``."""
    procs = [subprocess.Popen(["nice", "-n", "19", "sh", "-c", "while :; do :; done"]) for _ in range(2 if on else 0)]
    try:
        yield
    finally:
        for b in procs:
            b.kill()
            b.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=28)
    ap.add_argument("--trials", type=int, default=40, help="trials per command (default 40)")
    ap.add_argument("--commands", default="suite,campaign,tune,study")
    ap.add_argument("--max-delay-s", type=float, default=8.0)
    ap.add_argument("--load", choices=("half", "none", "all"), default="half", help="trials with two busy loops")
    ap.add_argument("--keep", type=Path, help="keep the trials' output directories here")
    a = ap.parse_args()
    commands = [c.strip() for c in a.commands.split(",") if c.strip()]
    unknown = [c for c in commands if c not in COMMANDS]
    if unknown or not commands:
        ap.error(f"--commands: expected some of {', '.join(COMMANDS)}, got {a.commands!r}")
    rng = random.Random(a.seed)
    failed = 0
    with contextlib.ExitStack() as stack:
        root = a.keep or Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="rig-signals-")))
        for command in commands:
            held = 0
            for i in range(a.trials):
                signum = rng.choice((signal.SIGINT, signal.SIGTERM))
                delay_s = rng.uniform(0.0, a.max_delay_s)
                loaded = {"half": i % 2 == 1, "none": False, "all": True}[a.load]
                with busy_loops(loaded):
                    ok, seen = trial(command, signum, delay_s, root / f"{command}-{i}")
                held += ok
                print(f"{'PASS' if ok else 'FAIL'}  {'loaded' if loaded else 'idle  '}  {seen}", flush=True)
            failed += a.trials - held
            print(f"{command}: {held}/{a.trials} trials hold (seed {a.seed})", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
