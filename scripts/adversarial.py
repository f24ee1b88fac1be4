#!/usr/bin/env python3
"""The adversarial checks of issues 12, 19 and 28, re-run on demand: fuzzed input, kill -9, signals to suites,
listeners, the faults of issue 19, the list of issue 28, load.

    .venv/bin/python scripts/adversarial.py [--seed N] [--profiles 1000] [--sets 200] [--cli 100] [--kills 20]
                                            [--trials 3] [--make-test 3]
                                            [--only fuzz,kill,suite,listen,faults,round3,load]

Prints one line per check and a summary; exit 0 when every check holds. Everything runs on this machine: runs go to
a temporary directory, servers bind to 127.0.0.1, and the load test's busy loops are ended on the way out.

* fuzz: mutated copies of the shipped profiles through ``rig validate``, random ``--set`` overrides, and random
  command lines through ``rig`` (in-process: no traceback may escape, the exit status must be 0–3 and bad input 2);
* kill: ``kill -9`` of a ``--realtime`` run at random moments, then ``rig recover``: the recovered signals must
  reach within 1 s of the moment of the kill, and the record must end ABORTED;
* suite: SIGTERM to ``rig suite --jobs 2``: no process and none of its /dev/shm files may outlive it;
* listen: every default server (``--rerun serve``, real time and lockstep) listens on loopback only;
* faults: issue 19's items 1-9 (``scripts/adversarial_faults.py``): a grid too large to plan, a suite with a tick-0
  run, a full disk then ``rig recover``, bad scheduler addresses, SIGSTOP stalls of a real-time run, a torn row log,
  and ``--trials`` signal trials each: Ctrl-C to the process group of a starting ``--realtime --rerun save`` run,
  two SIGTERMs to a starting ``suite --jobs 2``, Ctrl-C to a suite at a random moment, SIGTERM then kill -9 to
  a starting campaign;
* round3: issue 28's list (``scripts/adversarial_round3.py``), each reproduction as a check: ``--trials`` SIGINT or
  SIGTERM trials each to ``suite --jobs 2`` and SIGINT to ``campaign --workers 2`` at seeded moments, half beside two
  busy loops (``scripts/signal_harness.py``'s rules); a run on the emulator replayed 5× idle and loaded; ``--junit``
  and ``rig daq zero`` on a read-only file system; ``daq zero`` through a symlink; ``rig recover`` on a full
  filesystem; ``rig report`` of damaged signals; the pytest plugin's bad ``--rig-out``; bad ``jog``, ``suite`` and
  ``list`` input; and how long bad input takes from its error line to its exit;
* load: ``make test`` N times in a row with two busy loops on both cores.

``make test-slow`` runs a bounded set (``tests/test_scripts.py``, marked slow).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from adversarial_faults import RT_SETS, faults  # scripts/, this script's directory, is on sys.path
from adversarial_round3 import round_three

from rig.cli import main as rig_main
from rig.run.journal import JOURNAL_FILE, read_journal

REPO = Path(__file__).resolve().parent.parent

PY = sys.executable
PROFILES = sorted((REPO / "profiles" / "paper").glob("*.yaml"))
WEIRD = [
    None,
    True,
    False,
    0,
    -1,
    1e308,
    -1e308,
    "nan",
    "inf",
    ".inf",
    "",
    "x" * 5000,
    "é∂ƒ",
    [],
    {},
    [1, 2],
    {"a": 1},
    "1:20",
    "0x28",
    "010",
    1e-308,
    2**70,
    -(2**70),
    "true",
    "null",
    "~",
    3.5,
    "3.5",
    [[[]]],
]


def in_process(argv: list[str]) -> tuple[int, str]:
    """Run ``rig argv`` in this process; returns (exit status, stdout + stderr). An escaped exception is status 99."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = rig_main(argv)
        except SystemExit as e:
            status = e.code if isinstance(e.code, int) else 2
        except BaseException as e:  # noqa: BLE001 - exactly what this script looks for
            status = 99
            err.write(f"ESCAPED {type(e).__name__}: {e}")
    return int(status or 0), out.getvalue() + err.getvalue()


def _paths(node, prefix=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield (*prefix, str(k))
            yield from _paths(v, (*prefix, str(k)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield (*prefix, str(i))
            yield from _paths(v, (*prefix, str(i)))


def _mutate(data, rng: random.Random):
    data = copy.deepcopy(data)
    for _ in range(rng.randint(1, 4)):
        paths = list(_paths(data))
        if not paths:
            break
        path = rng.choice(paths)
        node = data
        for p in path[:-1]:
            node = node[int(p)] if isinstance(node, list) else node[p]
        key = int(path[-1]) if isinstance(node, list) else path[-1]
        action = rng.random()
        if action < 0.2 and isinstance(node, dict):
            del node[key]
        elif action < 0.3 and isinstance(node, dict):
            node[rng.choice(["bogus", "x" * 300, "1", ""])] = copy.deepcopy(rng.choice(WEIRD))
        else:
            node[key] = copy.deepcopy(rng.choice(WEIRD)) if rng.random() < 0.7 else rng.uniform(-1e6, 1e6)
    return data


def fuzz(rng: random.Random, n_profiles: int, n_sets: int, n_cli: int, tmp: Path) -> list[tuple[str, bool, str]]:
    results = []
    bad = []
    originals = [yaml.safe_load(p.read_text()) for p in PROFILES if "suite" not in p.name]
    for i in range(n_profiles):
        data = _mutate(rng.choice(originals), rng)
        f = tmp / f"fuzz_{i}.yaml"
        try:
            text = yaml.safe_dump(data, allow_unicode=True) if rng.random() < 0.9 else "{" + "[" * rng.randint(1, 5000)
        except yaml.YAMLError:
            text = "!!python/object:os.system ls"
        f.write_text(text)
        status, out = in_process(["validate", str(f)])
        if status not in (0, 2) or "Traceback" in out or "ESCAPED" in out:
            bad.append(f"{f.name}: exit {status}: {out.strip().splitlines()[-1:]}")
    results.append((f"{n_profiles} fuzzed profiles through rig validate", not bad, "; ".join(bad[:3])))
    bad = []
    base = yaml.safe_load((REPO / "profiles" / "paper" / "sine_025hz.yaml").read_text())
    paths = [".".join(p) for p in _paths(base)] + [
        "controller.params.arnnc.k2",
        "plant.params.fc_ext_n",
        "controller.params.nope.x",
        "a.b.c",
        "disturbances.5.start_s",
    ]
    for _ in range(n_sets):
        value = rng.choice(WEIRD + [rng.uniform(-10, 10)])
        text = f"{rng.choice(paths)}={json.dumps(value) if rng.random() < 0.5 else value}"
        status, out = in_process(["validate", str(REPO / "profiles" / "paper" / "sine_025hz.yaml"), "--set", text])
        if status not in (0, 2) or "Traceback" in out or "ESCAPED" in out:
            bad.append(f"--set {text[:60]}: exit {status}: {out.strip().splitlines()[-1:]}")
    results.append((f"{n_sets} random --set overrides", not bad, "; ".join(bad[:3])))
    bad = []
    prof = str(REPO / "profiles" / "paper" / "sine_025hz.yaml")
    short = ["--set", "duration_s=0.2", "--set", "metrics.window_s=0.1", "--rerun", "off"]
    pieces = [
        ["--seed", "-3"],
        ["--seed", "x"],
        ["--controller", ""],
        ["--controller", "nope"],
        ["--backend", "x"],
        ["--rerun", "bogus"],
        ["--rerun", "serve=not-an-ip"],
        ["-b", "0"],
        ["-i", "virtual"],
        ["--fault", "x"],
        ["--warm-start", "/nonexistent"],
        ["--set", "nonsense"],
        ["--out", "/proc/self/x"],
        ["--jobs", "0"],
        ["--junit", "/"],
        ["--station", "/dev/null"],
        ["--can-config", "/nonexistent.ini"],
        ["--realtime"],
        ["--json"],
        ["--overwrite"],
        ["--ticks", "1"],
        ["--peer-s", "inf"],
    ]
    for i in range(n_cli):
        cmd = rng.choice(["run", "validate", "suite", "replay", "check", "list", "recover", "bench", "view"])
        argv = [cmd]
        if cmd in ("run", "validate"):
            argv += [prof] + (short if cmd == "run" else [])
        elif cmd == "suite":
            argv += [
                str(REPO / "profiles" / "paper" / "suite.yaml"),
                "--quiet",
                "--rerun",
                "off",
                "--controllers",
                "baseline",
                "--set",
                "duration_s=0.2",
                "--set",
                "metrics.window_s=0.1",
            ]
        elif cmd in ("replay", "recover", "view"):
            argv += [str(tmp / "no_such_run")]
        elif cmd == "check":
            argv += [rng.choice(["controller", "backend", "neither"]), rng.choice(["baseline", "nope", "sim"])]
        for piece in rng.sample(pieces, rng.randint(0, 3)):
            argv += piece
        if cmd in ("run", "suite", "replay") and "--out" not in argv:
            argv += ["--out", str(tmp / f"cli_{i}")]
        if cmd == "bench" and "--peer-s" not in argv:
            argv += ["--peer-s", "nan"]  # bad input only: a real bench would take minutes
        status, out = in_process(argv)
        if status not in (0, 1, 2, 3) or "Traceback" in out or "ESCAPED" in out or "internal error" in out:
            bad.append(f"rig {' '.join(argv)[:90]}: exit {status}: {out.strip().splitlines()[-1:]}")
    results.append((f"{n_cli} random command lines", not bad, "; ".join(bad[:3])))
    return results


def kills(rng: random.Random, n: int, tmp: Path) -> list[tuple[str, bool, str]]:
    prof = tmp / "kill.yaml"
    prof.write_text((REPO / "profiles" / "paper" / "sine_025hz.yaml").read_text())
    worst = None
    failures = []
    for i in range(n):
        out = tmp / f"kill_{i}"
        p = subprocess.Popen(
            [
                PY,
                "-m",
                "rig",
                "run",
                str(prof),
                "--set",
                "duration_s=40",
                *RT_SETS,  # margins a busy machine still meets: the run must outlive the kill
                "--realtime",
                "--rerun",
                "off",
                "--out",
                str(out),
            ],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        start = None
        target = rng.uniform(0.5, 25.0)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            j = out / JOURNAL_FILE
            if j.exists() and start is None:
                ticks = read_journal(j)[0].get("tick")
                if ticks is not None and len(ticks):
                    start = time.monotonic() - float(ticks[-1]) * 1e-3  # when tick 0 ran, within a poll
            if start is not None and time.monotonic() - start >= target:
                break
            time.sleep(0.02)
        t_kill = time.monotonic()
        if p.poll() is not None:
            failures.append(f"kill {i}: the run ended by itself (exit {p.returncode}) before the kill")
            continue
        p.kill()
        p.wait(30)
        status, text = in_process(["recover", str(out)])
        try:
            rec = json.loads((out / "record.json").read_text())
            import pyarrow.parquet as pq

            last = int(pq.read_table(out / "signals.parquet", columns=["tick"]).column("tick")[-1].as_py())
        except (OSError, ValueError, KeyError) as e:
            failures.append(f"kill {i}: nothing recovered ({e}; {text.strip()})")
            continue
        elapsed = t_kill - start if start else None
        lost_s = (elapsed - last * 1e-3) if elapsed is not None else None
        if elapsed is None:  # the journal never showed a tick: the kill met a run that had not started
            failures.append(f"kill {i}: the journal never appeared; outcome {rec.get('outcome')}, last tick {last}")
        elif rec.get("outcome") != "ABORTED" or lost_s is None or lost_s > 1.0:
            failures.append(f"kill {i} at {elapsed:.2f} s: outcome {rec.get('outcome')}, last tick {last}")
        worst = lost_s if worst is None or (lost_s is not None and lost_s > worst) else worst
    detail = f"worst loss {worst:.3f} s" if worst is not None else ""
    return [
        (
            f"kill -9 at {n} random moments of a real-time run, then rig recover",
            not failures,
            "; ".join(failures[:3]) or detail,
        )
    ]


def _shm_of(pids) -> set[str]:
    out = set()
    for pid in pids:
        with contextlib.suppress(OSError):
            out.update(x.split()[-1] for x in Path(f"/proc/{pid}/maps").read_text().splitlines() if "/dev/shm/" in x)
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def suite_sigterm(tmp: Path) -> list[tuple[str, bool, str]]:
    p = subprocess.Popen(
        [
            PY,
            "-m",
            "rig",
            "suite",
            str(REPO / "profiles" / "paper" / "suite.yaml"),
            "--jobs",
            "2",
            "--quiet",
            "--rerun",
            "off",
            "--out",
            str(tmp / "suite"),
        ],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    end = time.monotonic() + 120
    while not list((tmp / "suite").glob("*/record.json")) and time.monotonic() < end:
        time.sleep(0.05)
    kids = [
        int(x)
        for x in subprocess.run(
            ["ps", "-o", "pid=", "--ppid", str(p.pid)], capture_output=True, text=True
        ).stdout.split()
    ]
    shm = _shm_of([p.pid, *kids])
    p.send_signal(signal.SIGTERM)
    p.wait(120)
    time.sleep(0.5)
    alive = [k for k in kids if _alive(k)]
    left = [f for f in shm if Path(f).exists()]
    ok = not alive and not left and p.returncode == 143  # stopped by SIGTERM
    return [("SIGTERM to rig suite --jobs 2", ok, f"exit {p.returncode}, alive {alive}, /dev/shm left {left}")]


def _listeners(pid: int) -> list[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            t = os.readlink(fd)
            if t.startswith("socket:["):
                inodes.add(t[8:-1])
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:
                found.append(f[1])
    return found


def listeners(tmp: Path) -> list[tuple[str, bool, str]]:
    results = []
    prof = str(REPO / "profiles" / "paper" / "sine_025hz.yaml")
    for extra in ([], ["--realtime"]):
        p = subprocess.Popen(
            [
                PY,
                "-m",
                "rig",
                "run",
                prof,
                "--set",
                "duration_s=2",
                "--set",
                "metrics.window_s=1",
                "--rerun",
                "serve",
                "--out",
                str(tmp / f"serve{len(extra)}"),
                *extra,
            ],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for line in p.stderr:
            if "still serving" in line:
                break
        pids = [p.pid] + [
            int(x)
            for x in subprocess.run(
                ["ps", "-o", "pid=", "--ppid", str(p.pid)], capture_output=True, text=True
            ).stdout.split()
        ]
        found = [a for pid in pids if _alive(pid) for a in _listeners(pid)]
        outside = [a for a in found if not a.startswith(("0100007F:", "00000000000000000000000001000000:"))]
        p.send_signal(signal.SIGTERM)
        p.wait(30)
        results.append(
            (
                f"--rerun serve {' '.join(extra) or '(lockstep)'}: listeners on loopback only",
                bool(found) and not outside,
                f"listening {found}",
            )
        )
    return results


def load(times: int) -> list[tuple[str, bool, str]]:
    busy = [subprocess.Popen(["sh", "-c", "while :; do :; done"]) for _ in range(2)]
    fails, runs = [], []
    try:
        for i in range(times):
            t0 = time.monotonic()
            r = subprocess.run(["make", "test"], cwd=REPO, capture_output=True, text=True)
            last = (r.stdout.strip().splitlines() or [""])[-1].strip("= ")
            runs.append(f"run {i + 1}: {last} ({time.monotonic() - t0:.0f} s)")
            if r.returncode:
                kept = Path(tempfile.gettempdir()) / f"adversarial-make-test-{i + 1}.log"
                kept.write_text(r.stdout + r.stderr)
                fails.append(f"run {i + 1}: {last} (output in {kept})")
    finally:
        for b in busy:
            b.kill()
    return [(f"make test {times}× with both cores busy", not fails, "; ".join(fails or runs))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--profiles", type=int, default=1000)
    ap.add_argument("--sets", type=int, default=200)
    ap.add_argument("--cli", type=int, default=100)
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--trials", type=int, default=3, help="signal trials of each kind in the faults and round3 checks")
    ap.add_argument("--make-test", type=int, default=3, metavar="N")
    ap.add_argument("--only", default="fuzz,kill,suite,listen,faults,round3,load")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    only = set(a.only.split(","))
    results = []
    with tempfile.TemporaryDirectory(prefix="rig-adversarial-") as d:
        tmp = Path(d)
        t0 = time.monotonic()
        if "fuzz" in only:
            results += fuzz(rng, a.profiles, a.sets, a.cli, tmp)
        if "kill" in only:
            results += kills(rng, a.kills, tmp)
        if "suite" in only:
            results += suite_sigterm(tmp)
        if "listen" in only:
            results += listeners(tmp)
        if "faults" in only:
            results += faults(rng, a.trials, tmp / "faults")
        if "round3" in only:
            results += round_three(rng, a.trials, tmp / "round3")
        if "load" in only and a.make_test:
            results += load(a.make_test)
    for name, ok, detail in results:
        print(f"{'PASS' if ok else 'FAIL'}  {name}" + (f" — {detail}" if detail else ""))
    print(f"{sum(ok for _, ok, _ in results)}/{len(results)} checks hold; seed {a.seed}; {time.monotonic() - t0:.0f} s")
    return 0 if all(ok for _, ok, _ in results) else 1


if __name__ == "__main__":
    sys.exit(main())
