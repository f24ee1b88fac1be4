"""The checks of issue 19 (round two) for ``scripts/adversarial.py --only faults``: items 1-9, each as a user meets
it — a command line, a signal at a seeded random moment, a fault — and what must hold afterwards.

Every check returns ``(name, ok, detail)`` lines; every run goes to the temporary directory it is given, and nothing
listens beyond loopback. The signal trials pick their moments from the seeded ``rng``.
"""

from __future__ import annotations

import errno
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PY = sys.executable
SUITE = REPO / "profiles" / "paper" / "suite.yaml"
SINE = REPO / "profiles" / "paper" / "sine_025hz.yaml"
# margins for real-time runs whose subject is a fault, not the loop's timing: a loaded machine stalls a process for
# hundreds of ms at a time, and the timing budget's strict defaults (one period late, no missed tick) would end such
# a run ERROR "timing over budget" before it shows the fault (tests/helpers.py's RT_MARGINS says more)
RT_MARGINS = ["safety.max_late_s=5", "safety.max_missed_ticks=1000000", "timing_budget.late_max_us=5000000",
              "timing_budget.missed_ticks=1000000"]  # fmt: skip
RT_SETS = ["--set", "metrics.window_s=1", *(w for s in RT_MARGINS for w in ("--set", s))]
Check = tuple[str, bool, str]


def _rig(*args, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "rig", *map(str, args)], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, **kw)  # fmt: skip


def _popen(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "rig", *map(str, args)], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)  # fmt: skip


def _wait_for(cond, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def _no_traceback(err: str) -> bool:
    return not any(w in err for w in ("Traceback", "InvalidStateError", "internal error", "Exception ignored"))


def _one_line(r: subprocess.CompletedProcess, status: int) -> bool:
    return r.returncode == status and len([x for x in r.stderr.splitlines() if x.strip()]) == 1


def _records(out: Path) -> dict[str, dict]:
    recs = {}
    for f in out.glob("*/record.json"):
        try:
            recs[f.parent.name] = json.loads(f.read_text())
        except (OSError, ValueError):
            recs[f.parent.name] = {"outcome": "UNREADABLE"}
    return recs


def grid(tmp: Path) -> list[Check]:
    """1: a grid whose product would not fit is refused with its count, at once."""
    f = tmp / "huge.yaml"
    f.write_text(
        f"schema_version: 1\nname: huge\nprofiles: [{SINE}]\nsweep:\n  grid:\n"
        "    plant.payload_kg: {start: 0, stop: 1, num: 100000}\n"
        "    plant.params.ps_pa: {start: 5.0e+5, stop: 7.0e+5, num: 100000}\n"
    )
    t0 = time.monotonic()
    r = _rig("campaign", f, "--dry-run", "--out", tmp / "huge_out", timeout=120)
    wall = time.monotonic() - t0
    ok = _one_line(r, 2) and "10000000000 runs" in r.stderr and wall < 60 and not (tmp / "huge_out").exists()
    return [("1  campaign --dry-run of a 10^10-point grid: refused with its count", ok, f"{wall:.1f} s")]


def tick0_report(tmp: Path) -> list[Check]:
    """2: a suite with a run that ends at tick 0 keeps its summaries; plot of that run is one line."""
    import yaml

    data = yaml.safe_load((REPO / "profiles" / "paper" / "step.yaml").read_text())
    data.update(duration_s=1, metrics={"window_s": 0.5}, safety={"x_limit_m": 0.05})
    (tmp / "step0.yaml").write_text(yaml.safe_dump(data))
    (tmp / "s0.yaml").write_text("schema_version: 1\nname: s0\ncontrollers: [arc]\nprofiles: [step0.yaml]\n")
    out = tmp / "s0_out"
    r = _rig("suite", tmp / "s0.yaml", "--out", out, "--junit", tmp / "j.xml", "--quiet", "--rerun", "off")
    files = all((out / n).is_file() for n in ("summary.json", "summary.md")) and (tmp / "j.xml").is_file()
    p = _rig("plot", out / "step0_arc")
    ok = r.returncode == 3 and files and _no_traceback(r.stderr) and _one_line(p, 2)
    return [("2  suite with a tick-0 run: summaries, JUnit; rig plot of it one line", ok, f"exit {r.returncode}")]


def full_disk(tmp: Path) -> list[Check]:
    """3: signals.parquet cannot be written (ENOSPC): rig recover gets the journal's rows back, outcome kept."""
    from rig.profile.load import load_profile
    from rig.record import files as records
    from rig.run.plan import RunRequest
    from rig.run.supervisor import run

    real = records.write_parquet

    def full_for_signals(path, columns, metadata=None):
        if Path(path).name == records.SIGNALS_FILE:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, columns, metadata)

    d = tmp / "full"
    records.write_parquet = full_for_signals
    try:
        prof = load_profile(SINE, ["duration_s=1", "metrics.window_s=0.5", *RT_MARGINS])
        res = run(RunRequest(prof, realtime=True, out_dir=d, rerun="off", announce=lambda m: None))
    finally:
        records.write_parquet = real
    r = _rig("recover", d)
    rec = json.loads((d / "record.json").read_text())
    ok = (
        res.outcome == "ERROR"
        and r.returncode == 0
        and rec["outcome"] == "ERROR"
        and rec.get("recovered", {}).get("journal_rows") == res.record["loop"]["ticks"]
        and (d / records.SIGNALS_FILE).is_file()
    )
    return [("3  disk full for signals.parquet: rig recover gets the rows back, ERROR kept", ok, r.stdout.strip())]


#: run inside a user and mount namespace of its own (``python -c FULL_FS MNT``): a 16 MB tmpfs on MNT (room for
#: two 10 s runs, which the rig checks before it starts one), a real-time
#: run on it killed with kill -9 once its journal holds rows, the tmpfs filled to its last block, then ``rig
#: recover``; then the same with the journal a refused first write leaves (empty); freed, ``rig recover`` again.
#: Prints one JSON object of what each step saw (the namespace, and the tmpfs with it, ends with the process).
FULL_FS = """
import json, subprocess, sys, time
from pathlib import Path
from rig.run.journal import JOURNAL_FILE, read_journal
mnt, rt_sets = Path(sys.argv[1]), json.loads(sys.argv[2])
subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mnt)], check=True)
rig = [sys.executable, "-m", "rig"]
def killed(d):
    p = subprocess.Popen([*rig, "run", sys.argv[3], "--set", "duration_s=10", *rt_sets, "--realtime", "--rerun",
                          "off", "--out", str(d)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end = time.monotonic() + 120
    while time.monotonic() < end and p.poll() is None:
        j = d / JOURNAL_FILE
        if j.exists() and j.stat().st_size and len(read_journal(j)[0].get("tick", ())) >= 1000:
            break
        time.sleep(0.05)
    p.kill()
    p.wait(30)
    return len(read_journal(d / JOURNAL_FILE)[0].get("tick", ())) if (d / JOURNAL_FILE).exists() else 0
def recover(d):
    r = subprocess.run([*rig, "recover", str(d)], capture_output=True, text=True, timeout=300)
    rec = json.loads((d / "record.json").read_text()) if (d / "record.json").exists() else {}
    return {"status": r.returncode, "stderr": r.stderr, "stdout": r.stdout, "outcome": rec.get("outcome"),
            "reason": rec.get("outcome_reason", ""), "files": sorted(x.name for x in d.iterdir()) if d.is_dir() else []}
seen = {"rows": killed(mnt / "r"), "rows_empty": killed(mnt / "e")}
if (mnt / "e").is_dir():
    (mnt / "e" / JOURNAL_FILE).write_bytes(b"")  # as a disk that refused the journal's first write leaves it
with open(mnt / "filler", "wb", buffering=0) as f:  # every block the filesystem has left
    try:
        while True:
            f.write(b"\\0" * 4096)
    except OSError:
        pass
seen["full"] = recover(mnt / "r")
seen["empty"] = recover(mnt / "e")
(mnt / "filler").unlink()
seen["freed"] = recover(mnt / "r")
print(json.dumps(seen))
"""


def full_filesystem(tmp: Path) -> list[Check]:
    """Issue 28, 7 (``--only round3``, scripts/adversarial_round3.py, runs it; it is here beside :func:`full_disk`,
    whose helpers it shares): a real-time run killed with kill -9, then ``rig recover`` on a filesystem full to its
    last block (a tmpfs in a user and mount namespace: no root needed, nothing mounted outside): exit 3 and one
    line naming the file it could not write, the record completed ABORTED (not left RUNNING), no internal error; a
    journal the full disk left empty is removed and the reason does not call a real-time run a lockstep one; once
    freed, ``rig recover`` gets every row back."""
    name = "7  kill -9 of a real-time run, rig recover on a real full filesystem: exit 3, one line, ABORTED"
    mnt = tmp / "fullfs"
    mnt.mkdir(exist_ok=True)
    cmd = ["unshare", "--map-root-user", "--mount", PY, "-c", FULL_FS, mnt, json.dumps(RT_SETS), SINE]
    try:
        r = subprocess.run(list(map(str, cmd)), cwd=REPO, capture_output=True, text=True, timeout=600)
    except FileNotFoundError:
        return [(name, True, "SKIPPED: no unshare here, cannot mount a small tmpfs to fill")]
    if r.returncode and ("unshare:" in r.stderr or "'mount'" in r.stderr) and not r.stdout.strip():
        return [(name, True, f"SKIPPED: no user and mount namespaces here ({r.stderr.strip()[-200:]})")]
    try:
        seen = json.loads(r.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return [(name, False, f"exit {r.returncode}: {r.stderr.strip()[-300:]}")]
    full, empty, freed = seen["full"], seen["empty"], seen["freed"]
    d = mnt / "r"
    problems = []
    if seen["rows"] < 1000:
        problems.append(f"the run journalled {seen['rows']} rows before the kill, not 1000")
    if not (_one_line(subprocess.CompletedProcess([], full["status"], "", full["stderr"]), 3)
            and f"{d / 'signals.parquet'}: cannot write it (No space left on device)" in full["stderr"]):  # fmt: skip
        problems.append(f"full: exit {full['status']}, {full['stderr'].strip()[-300:]!r}")
    if full["outcome"] != "ABORTED" or full["files"] != ["record.json", "signals.journal.arrows"]:
        problems.append(f"full: outcome {full['outcome']}, files {full['files']}")
    if empty["status"] != 0 or empty["outcome"] != "ABORTED" or empty["files"] != ["record.json"]:
        problems.append(f"empty journal: exit {empty['status']}, outcome {empty['outcome']}, files {empty['files']}, "
                        f"{empty['stderr'].strip()[-200:]!r}")  # fmt: skip
    if "lockstep" in empty["reason"] or "lockstep" in full["reason"]:
        problems.append(f"a real-time run's reason says lockstep: {empty['reason'] or full['reason']!r}")
    if freed["status"] != 0 or "signals.parquet" not in freed["files"] or "signals.journal.arrows" in freed["files"]:
        problems.append(f"freed: exit {freed['status']}, files {freed['files']}, {freed['stderr'].strip()[-200:]!r}")
    elif f"{seen['rows']} rows recovered" not in freed["reason"]:
        problems.append(f"freed: {freed['reason']!r}")
    if not all(_no_traceback(x["stderr"]) for x in (full, empty, freed)):
        problems.append("a traceback or internal error: " + " | ".join(x["stderr"][-200:] for x in (full, empty)))
    return [(name, not problems, "; ".join(problems) or f"{seen['rows']} rows; {full['stderr'].strip()}")]


def bad_addresses(tmp: Path) -> list[Check]:
    """5: a bad scheduler file or address is one line, at once, and leaves no directory."""
    results = []
    for name, content, args in (
        ("{}", "{}", ["--scheduler-file", tmp / "sched.json"]),
        ("bad JSON", "{not json", ["--scheduler-file", tmp / "sched.json"]),
        ("'not a url'", None, ["--scheduler", "not a url"]),
    ):
        if content is not None:
            (tmp / "sched.json").write_text(content)
        out = tmp / "sched_out"
        t0 = time.monotonic()
        r = _rig("campaign", REPO / "smoke.yaml", *args, "--out", out, "--quiet", timeout=120)
        wall = time.monotonic() - t0
        ok = _one_line(r, 2) and not out.exists() and wall < 30
        results.append((f"5  campaign with scheduler {name}: one line, no directory", ok, f"{wall:.1f} s"))
    return results


def startup_signals(rng: random.Random, n: int, tmp: Path) -> list[Check]:
    """6: Ctrl-C to the process group of a --realtime --rerun save run as it starts; SIGTERM (twice, 0.15 s apart)
    to a suite whose workers start; SIGTERM to a campaign as its cluster starts (11: and kill -9 leaves no leaked
    semaphore warning)."""
    fails = []
    for i in range(n):
        out = tmp / f"rt_{i}"
        p = _popen("run", SINE, "--set", "duration_s=20", *RT_SETS, "--realtime", "--rerun", "save", "--out", out,
                   start_new_session=True)  # fmt: skip
        _wait_for(lambda out=out: (out / "record.json").exists(), 120)
        time.sleep(rng.uniform(0.0, 3.0))
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=120)
        outcome = _records(tmp).get(out.name, {}).get("outcome")
        if p.returncode != 130 or not _no_traceback(err) or outcome != "ABORTED":
            fails.append(f"run {i}: exit {p.returncode}, outcome {outcome}, {err.strip()[-200:]}")
    results = [(f"6  Ctrl-C to the process group of {n} --realtime --rerun save runs", not fails, "; ".join(fails))]
    fails = []
    for i in range(n):
        out = tmp / f"st_{i}"
        p = _popen("suite", SUITE, "--jobs", "2", "--quiet", "--rerun", "off", "--out", out)
        _wait_for(out.exists, 120)
        time.sleep(rng.uniform(0.0, 1.5))
        p.send_signal(signal.SIGTERM)
        time.sleep(0.15)
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=180)
        running = [k for k, r in _records(out).items() if r.get("outcome") in ("RUNNING", "UNREADABLE")]
        if p.returncode != 143 or not (out / "summary.json").exists() or running or not _no_traceback(err):
            fails.append(f"suite {i}: exit {p.returncode}, RUNNING {running}, {err.strip()[-200:]}")
    results.append((f"6  SIGTERM twice to {n} suites --jobs 2 as they start", not fails, "; ".join(fails)))
    fails = []
    for i in range(n):  # SIGTERM as the cluster starts, its workers load or its first runs go; then kill -9
        out = tmp / f"ct_{i}"
        p = _popen("campaign", REPO / "smoke.yaml", "--workers", "2", "--out", out)
        _wait_for(lambda out=out: (out / "campaign.json").exists(), 120)
        time.sleep(rng.uniform(0.0, 2.5))
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=180)
        if p.returncode not in (0, 143) or not (out / "summary.json").exists() or not _no_traceback(err):
            fails.append(f"campaign {i}: exit {p.returncode}, {err.strip()[-200:]}")
        out = tmp / f"ck_{i}"
        p = _popen("campaign", REPO / "smoke.yaml", "--workers", "2", "--out", out)
        _wait_for(lambda out=out: (out / "rows.jsonl").exists() and (out / "rows.jsonl").stat().st_size > 0, 120)
        p.send_signal(signal.SIGKILL)
        _, err = p.communicate(timeout=180)
        if "leaked semaphore" in err or not _no_traceback(err):
            fails.append(f"campaign {i} after kill -9: {err.strip()[-200:]}")
    results.append((f"6  SIGTERM, then kill -9, to {n} campaigns as they start", not fails, "; ".join(fails)))
    return results


def suite_interrupts(rng: random.Random, n: int, tmp: Path) -> list[Check]:
    """7: Ctrl-C to a suite at a random moment after its first run: a summary, every run that began complete, and
    no finished run reported as one that never started."""
    fails = []
    for i in range(n):
        out = tmp / f"si_{i}"
        p = _popen("suite", SUITE, "--quiet", "--rerun", "off", "--out", out)
        _wait_for(lambda out=out: any(r.get("outcome") in ("PASS", "FAIL") for r in _records(out).values()), 180)
        time.sleep(rng.uniform(0.0, 2.0))
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=180)
        try:
            summary = json.loads((out / "summary.json").read_text())
        except (OSError, ValueError) as e:
            fails.append(f"suite {i}: no summary ({e})")
            continue
        recs = _records(out)
        lost = [
            r["profile"]
            for r in summary["runs"]
            if "before the run started" in r["reason"]
            and recs.get(f"{r['profile']}_{r['controller']}", {}).get("outcome") in ("PASS", "FAIL")
        ]
        running = [k for k, r in recs.items() if r.get("outcome") == "RUNNING"]
        if p.returncode != 130 or lost or running or not _no_traceback(err):
            fails.append(f"suite {i}: exit {p.returncode}, finished runs reported unstarted {lost}, RUNNING {running}")
    return [(f"7  Ctrl-C to {n} suites at random moments", not fails, "; ".join(fails))]


def late_ticks(tmp: Path) -> list[Check]:
    """8: three 60 ms SIGSTOP stalls of a --realtime run are skipped ticks, counted, and in the lateness figures."""
    out = tmp / "stall"
    from rig.run.journal import JOURNAL_FILE

    p = _popen("run", SINE, "--set", "duration_s=6", *RT_SETS, "--realtime", "--rerun", "off", "--out", out)
    _wait_for(lambda: (out / JOURNAL_FILE).exists() and (out / JOURNAL_FILE).stat().st_size > 0, 120)  # ticking
    time.sleep(0.5)
    for _ in range(3):
        os.kill(p.pid, signal.SIGSTOP)
        time.sleep(0.06)
        os.kill(p.pid, signal.SIGCONT)
        time.sleep(0.5)
    _, err = p.communicate(timeout=120)
    loop = _records(tmp).get(out.name, {}).get("loop") or {}
    # the README's rule: a 60 ms stall is one tick about 60 ms late (from the deadline of the tick that was due) and
    # some 59 skipped and counted
    ok = loop.get("missed", 0) >= 150 and 40_000 < loop.get("late_max_us", 0) < 1_000_000
    detail = f"missed {loop.get('missed')}, late_max_us {loop.get('late_max_us')}" if loop else err.strip()[-200:]
    return [("8  three 60 ms stalls: ≥ 150 ticks skipped and counted, the stall in late_max_us", ok, detail)]


def torn_rows(tmp: Path) -> list[Check]:
    """9: rows.jsonl torn by kill -9 mid-append is valid JSON Lines after the next append."""
    from rig.batch.campaign.rows import RowLog

    log = tmp / "rows.jsonl"
    log.write_text('{"key": "a", "outcome": "PASS"}\n{"key": "b", "outc')
    rows = RowLog(log)
    rows.add({"key": "c", "outcome": "PASS"})
    rows.close()
    try:
        keys = [json.loads(x)["key"] for x in log.read_text().splitlines()]
    except ValueError as e:
        keys = [str(e)]
    return [("9  a torn rows.jsonl is valid JSON Lines after the next append", keys == ["a", "c"], str(keys))]


def faults(rng: random.Random, trials: int, tmp: Path) -> list[Check]:
    """Items 1-9 of issue 19 (item 4, loopback, is the ``listen`` group); ``trials`` signal trials of each kind."""
    tmp.mkdir(parents=True, exist_ok=True)
    out: list[Check] = []
    for check in (grid, tick0_report, full_disk, bad_addresses, late_ticks, torn_rows):
        out += check(tmp)
    out += startup_signals(rng, trials, tmp)
    out += suite_interrupts(rng, trials, tmp)
    return out
