"""Nothing lost, nobody let in: each defect an adversarial run found on the earlier main, as a test that failed there.

Exit statuses: 2 bad input (always before a run directory exists), 3 an error or an abort (one line, and a complete
record when a run directory exists), never 1 (a criterion failed) for a bug.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from helpers import REPO, RT_MARGIN_ARGS, RT_MARGINS, SHORT_PROFILE, make_profile, read_signals, rig, rig_popen

from rig.cli import main
from rig.core.errors import InputError
from rig.record import files as records
from rig.run import plan as run_plan
from rig.run import supervisor, writers
from rig.run.journal import JOURNAL_FILE, read_journal
from rig.run.plan import RunRequest
from rig.run.supervisor import run

SHORT_SETS = ["--set", "duration_s=1", "--set", "metrics.window_s=0.5"]


@pytest.fixture
def short_file(tmp_path):
    p = tmp_path / "short.yaml"
    p.write_text(SHORT_PROFILE)
    return p


def _one_line(r, status):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == status, r.stdout + r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


# ---------------------------------------------------------------------------------------------------------------
# 1. no traceback, no exit 1 for a bug


def test_a_bug_is_exit_3_and_one_line_never_exit_1(monkeypatch, capsys):
    def broken(a):
        raise TypeError("something the rig did not expect")

    import rig.cli.catalog as catalog

    monkeypatch.setattr(catalog, "cmd_list", broken)
    assert main(["list"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "rig: internal error: TypeError: something the rig did not expect (a bug in the rig; please "
        "report it with the command line)"
    ]


@pytest.mark.parametrize(
    "sets, field",
    [
        (["metrics.convergence_window_s=1e308"], "metrics.convergence_window_s"),
        (["reference.frequency_hz=1e-308"], "reference.frequency_hz"),
    ],
)
def test_values_that_overflowed_the_metrics_are_refused_up_front(short_file, tmp_path, sets, field):
    r = rig(
        "run", str(short_file), "--rerun", "off", "--out", str(tmp_path / "r"), *[x for s in sets for x in ("--set", s)]
    )
    assert field in _one_line(r, 2)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (["--payload-kg", "-5"], "payload_kg"),
        (["--duration-s", "nan"], "--duration-s"),
        (["--duration-s", "-1"], "--duration-s"),
        (["--seed", "-1"], "--seed"),
        (["--x0-m", "nan"], "x0_m"),
        (["--x0-m", "5"], "x0_m"),
    ],
)
def test_daq_emulator_arguments_are_checked(args, words):
    assert words in _one_line(rig("daq-emulator", "-i", "virtual", "-c", "x", *args), 2)


def test_a_bus_the_emulator_cannot_open_is_one_line_naming_it():
    # no such interface on any machine (and no AF_CAN at all on some): a backend failure, exit 3, never a traceback;
    # with AF_CAN, python-can logs why itself: that goes into the one line, not before it
    r = rig("daq-emulator", "-i", "socketcan", "-c", "rig-nosuchcan0", "--duration-s", "1")
    assert "socketcan/rig-nosuchcan0: cannot open the bus" in _one_line(r, 3)
    assert "internal error" not in r.stderr
    # a name the kernel cannot hold (16 characters; Linux's limit is 15) is bad input, before anything opens
    r = rig("daq-emulator", "-i", "socketcan", "-c", "rig-no-such-can0", "--duration-s", "1")
    assert "16 characters; a Linux interface name has at most 15" in _one_line(r, 2)


def test_bench_refuses_an_infinite_peer():
    assert "--peer-s" in _one_line(rig("bench", "--peer-s", "inf"), 2)


def test_suite_refuses_a_junit_directory_before_running_anything(tmp_path):
    (tmp_path / "j").mkdir()
    r = rig(
        "suite",
        str(REPO / "profiles" / "paper" / "suite.yaml"),
        "--junit",
        str(tmp_path / "j"),
        "--out",
        str(tmp_path / "s"),
    )
    assert "is a directory" in _one_line(r, 2)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize(
    "content, words",
    [
        ("{not json", "not valid JSON"),
        ("{}", "no profile.loaded"),
        ("[1, 2]", "expected a JSON object, got list"),
    ],
)
def test_replay_of_a_damaged_record_is_one_line(tmp_path, content, words):
    d = tmp_path / "run"
    d.mkdir()
    (d / "record.json").write_text(content)
    (d / "bus.log").write_text("")
    assert words in _one_line(rig("replay", str(d)), 2)


def test_an_out_that_cannot_exist_is_bad_input_and_creates_nothing(short_file, tmp_path):
    (tmp_path / "afile").write_text("x")
    assert "is a file" in _one_line(rig("run", str(short_file), "--out", str(tmp_path / "afile" / "sub")), 2)
    assert "--out /proc/self/x:" in _one_line(rig("run", str(short_file), "--out", "/proc/self/x"), 2)


# ---------------------------------------------------------------------------------------------------------------
# 2. nothing lost after the loop


def test_a_full_disk_while_writing_ends_error_with_a_complete_record(short_profile, tmp_path, monkeypatch):
    def no_space(path, columns, metadata=None):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(records, "write_parquet", no_space)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.outcome == "ERROR" and res.exit_status == 3
    assert res.reason.startswith("could not write SignalsWriter: OSError: [Errno 28] No space left on device")
    assert "the run itself ended PASS" in res.reason
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["outcome"] == "ERROR" and rec["finish_errors"][0]["stage"] == "write SignalsWriter"
    assert rec["metrics"]["s1rms_mm"] is not None  # what could be computed is kept


def test_a_backend_hook_that_raises_after_the_run_still_leaves_a_complete_record(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off", backend="broken_plugins:BadMeasurements"))
    assert res.outcome == "ERROR" and "plugin bug in measurements()" in res.reason
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["outcome"] == "ERROR" and rec["finish_errors"][0]["stage"] == "the backend's measurements"
    assert (tmp_path / "r" / "signals.parquet").exists() and rec["metrics"]["s1rms_mm"] is not None


def test_a_disk_that_fills_during_the_run_still_takes_the_final_record(short_profile, tmp_path, monkeypatch):
    """The RUNNING record keeps room for the final one: when nothing new can be written, it goes over it in place."""
    real = records.write_text
    calls = []

    def full_after_start(path, text):
        calls.append(Path(path).name)
        if len(calls) > 1:  # the RUNNING record went out; then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, text)

    monkeypatch.setattr(records, "write_text", full_after_start)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off", controller="arc"))
    assert res.outcome == "ERROR" and "No space left on device" in res.reason
    on_disk = json.loads((tmp_path / "r" / "record.json").read_text())  # trailing padding is JSON whitespace
    assert on_disk["outcome"] == "ERROR" and on_disk["ended_utc"] and on_disk["metrics"]["s1rms_mm"] is not None
    assert (tmp_path / "r" / "record.json").stat().st_size == records.RECORD_RESERVE_BYTES


def test_a_failure_computing_the_metrics_is_an_error_record_not_a_running_one(short_profile, tmp_path, monkeypatch):
    def broken(*a, **kw):
        raise OverflowError("cannot convert float infinity to integer")

    monkeypatch.setattr(supervisor, "compute_metrics", broken)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.outcome == "ERROR" and "compute the metrics: OverflowError" in res.reason
    assert json.loads((tmp_path / "r" / "record.json").read_text())["outcome"] == "ERROR"
    assert (tmp_path / "r" / "signals.parquet").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_the_record_is_written_is_held_until_it_is_complete(short_profile, tmp_path, monkeypatch, sig):
    real = writers.SignalsWriter.finish

    def interrupted(self, ctx):
        os.kill(os.getpid(), sig)  # arrives in the middle of writing the record's files
        return real(self, ctx)

    monkeypatch.setattr(writers.SignalsWriter, "finish", interrupted)
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.held_signals == [signal.Signals(sig).name]
    assert res.outcome == "PASS"  # the loop had finished: the run is complete, and says so
    assert res.exit_status == 128 + sig  # and the command says it was stopped (130, 143): the stated answer
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert rec["outcome"] == "PASS" and "signals.parquet" in rec["artifacts"]
    assert len(read_signals(tmp_path / "r")["tick"]) == 3001
    assert not list((tmp_path / "r").glob(".*.tmp"))


def _shm_files(pids) -> set[str]:
    """The /dev/shm files (POSIX semaphores and shared memory) the processes have mapped or open."""
    out = set()
    for pid in pids:
        try:
            out.update(
                line.split()[-1] for line in Path(f"/proc/{pid}/maps").read_text().splitlines() if "/dev/shm/" in line
            )
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    out.add(target)
        except OSError:
            pass
    return out


def test_sigterm_to_a_suite_with_workers_leaves_no_process_and_no_shared_memory(tmp_path):
    p = rig_popen(
        "suite",
        str(REPO / "profiles" / "paper" / "suite.yaml"),
        "--jobs",
        "2",
        "--quiet",
        "--rerun",
        "off",
        "--out",
        str(tmp_path / "s"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        end = time.monotonic() + 120
        while not list((tmp_path / "s").glob("*/record.json")) and time.monotonic() < end:
            time.sleep(0.05)  # until the first run is under way
        kids = [
            int(x)
            for x in subprocess.run(
                ["ps", "-o", "pid=", "--ppid", str(p.pid)], capture_output=True, text=True
            ).stdout.split()
        ]
        assert kids, "the suite started no worker"
        shm = _shm_files([p.pid, *kids])
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143  # stopped by SIGTERM, as a shell reports it
    end = time.monotonic() + 10
    while (
        any(Path(f"/proc/{k}").exists() and "Z" not in Path(f"/proc/{k}/stat").read_text().split()[2] for k in kids)
        and time.monotonic() < end
    ):
        time.sleep(0.05)
    alive = [k for k in kids if Path(f"/proc/{k}").exists() and Path(f"/proc/{k}/stat").read_text().split()[2] != "Z"]
    assert not alive, f"workers outlived the suite: {alive}"
    assert shm and not [f for f in shm if Path(f).exists()], shm  # the suite's semaphores are gone with it
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["interrupted"]
    for rec in (tmp_path / "s").glob("*/record.json"):
        assert json.loads(rec.read_text())["outcome"] != "RUNNING", rec


# ---------------------------------------------------------------------------------------------------------------
# 6. a run directory is not reused by accident


def test_an_earlier_run_is_not_overwritten_unless_asked(short_file, tmp_path):
    can = ["-i", "virtual", "-c", "reuse-test", "--emulator"]
    assert (
        rig("run", str(short_file), *SHORT_SETS, "--rerun", "off", "--out", str(tmp_path / "r"), *can).returncode == 0
    )
    assert (tmp_path / "r" / "bus.log").exists()
    r = rig("run", str(short_file), *SHORT_SETS, "--rerun", "off", "--out", str(tmp_path / "r"), "--controller", "arc")
    assert "holds an earlier run (outcome PASS" in _one_line(r, 2) and "--overwrite" in r.stderr
    (tmp_path / "r" / "notes.txt").write_text("mine")
    r = rig(
        "run",
        str(short_file),
        *SHORT_SETS,
        "--rerun",
        "off",
        "--out",
        str(tmp_path / "r"),
        "--controller",
        "arc",
        "--overwrite",
    )
    assert r.returncode == 0, r.stderr
    rec = json.loads((tmp_path / "r" / "record.json").read_text())
    assert "bus.log" not in rec["artifacts"] and not (tmp_path / "r" / "bus.log").exists()
    assert (tmp_path / "r" / "controller_state.json").exists()  # this run's own (arc learns)
    assert (tmp_path / "r" / "notes.txt").read_text() == "mine"  # files that are not the rig's stay


def test_a_live_run_is_never_replaced_even_with_overwrite(short_file, tmp_path):
    from rig.run.journal import process_identity

    live = tmp_path / "live"
    live.mkdir()
    # a RUNNING record naming a process that is alive: this test's own
    record = {"outcome": "RUNNING", "process": process_identity(), "artifacts": ["signals.parquet"]}
    (live / "record.json").write_text(json.dumps(record))
    (live / "signals.parquet").write_text("the live run's")
    for extra in ([], ["--overwrite"]):
        r = rig("run", str(short_file), *SHORT_SETS, "--rerun", "off", "--out", str(live), *extra)
        assert "a run is still going there" in _one_line(r, 2), extra
    assert json.loads((live / "record.json").read_text()) == record
    assert (live / "signals.parquet").read_text() == "the live run's"


# ---------------------------------------------------------------------------------------------------------------
# 10. input hygiene


def test_a_device_or_a_huge_file_is_not_read_as_a_profile(tmp_path):
    t0 = time.monotonic()
    assert "not a regular file" in _one_line(rig("validate", "/dev/zero"), 2)
    big = tmp_path / "big.yaml"
    big.write_text("a: " + "x" * (2 << 20))
    assert "larger than 1 MB" in _one_line(rig("validate", str(big)), 2)
    assert time.monotonic() - t0 < 120


def test_error_lines_name_a_value_without_echoing_it_whole(short_file):
    line = _one_line(rig("validate", str(short_file), "--set", "name=" + "a" * 100_000), 2)
    assert "name" in line and len(line) < 400


@pytest.mark.parametrize("value", ["true", '"1.5"', "1:20", "0x28", "010", "1_0"])
def test_loose_coercions_are_refused(short_file, value):
    assert "duration_s" in _one_line(rig("validate", str(short_file), "--set", f"duration_s={value}"), 2)


def test_a_run_that_would_not_fit_in_memory_or_on_disk_is_refused_up_front(short_profile, tmp_path, monkeypatch):
    monkeypatch.setattr(run_plan, "available_memory_bytes", lambda: 10_000_000)
    big = make_profile(SHORT_PROFILE, ["duration_s=600"])
    with pytest.raises(InputError, match=r"need about \d+ MB of memory, 10 MB is available"):
        run(RunRequest(big, out_dir=tmp_path / "m"))
    monkeypatch.setattr(run_plan, "available_memory_bytes", lambda: None)

    class Tiny:
        free = 1_000_000

    monkeypatch.setattr(run_plan.shutil, "disk_usage", lambda p: Tiny)
    with pytest.raises(InputError, match=r"writes up to \d+ MB, 1 MB is free"):
        run(RunRequest(big, out_dir=tmp_path / "d"))
    assert not (tmp_path / "m").exists() and not (tmp_path / "d").exists()


def test_an_empty_controller_name_and_ignored_gains_are_refused(short_file):
    assert "--controller: an empty name" in _one_line(rig("run", str(short_file), "--controller", ""), 2)
    r = rig("run", str(short_file), "--set", "controller.params.arc.k2=500")
    assert "this run uses controller baseline, so these parameters would be ignored" in _one_line(r, 2)


# ---------------------------------------------------------------------------------------------------------------
# 12. the safe command is in the record and beside the signals


def test_the_safe_command_that_ended_the_run_is_recorded(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    assert res.record["safe_stop"] == {"command_v": 5.0, "sent": True, "after_tick": 3000, "device_applies_v": 5.0}
    meta = pq.read_schema(tmp_path / "r" / "signals.parquet").metadata
    assert meta[b"rig.safe_command_v"] == b"5.0" and meta[b"rig.safe_command_after_tick"] == b"3000"


# ---------------------------------------------------------------------------------------------------------------
# 5. servers: local, and gone with the run


def _listeners(pid: int) -> list[str]:
    """Listening TCP sockets of a process: "ip:port" from /proc/net/tcp*, matched by socket inode."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:  # LISTEN
                ip, port = f[1].split(":")
                out.append(f"{ip}:{int(port, 16)}")
    return out


def test_serve_listens_on_loopback_only_and_ends_on_the_first_sigterm(short_file, tmp_path):
    p = rig_popen(
        "run",
        str(short_file),
        *SHORT_SETS,
        "--rerun",
        "serve",
        "--out",
        str(tmp_path / "r"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        for line in p.stderr:
            if "still serving" in line:
                break
        listening = _listeners(p.pid)
        assert listening and all(x.startswith(("0100007F:", "00000000000000000000000001000000:")) for x in listening), (
            listening
        )
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0  # the run passed; the signal only ended the serving


# ---------------------------------------------------------------------------------------------------------------
# crash safety: kill -9, then recover


def test_kill_9_during_a_realtime_run_keeps_the_journal_and_recover_completes_the_record(short_file, tmp_path):
    out = tmp_path / "r"
    p = rig_popen(
        "run",
        str(short_file),
        "--set",
        "duration_s=60",
        *RT_MARGIN_ARGS,
        "--realtime",
        "--rerun",
        "off",
        "--out",
        str(out),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    seen = 0
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end:
            if (out / JOURNAL_FILE).exists():
                seen = len(read_journal(out / JOURNAL_FILE)[0].get("tick", ()))
                if seen >= 1000:  # a second of the run is on disk
                    break
            time.sleep(0.1)
        assert seen >= 1000, "the journal did not grow"
        live = rig("recover", str(out))  # a live run is not taken for a dead one
        assert live.returncode == 2 and "the run is still going" in live.stderr, live.stdout + live.stderr
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert json.loads((out / "record.json").read_text())["outcome"] == "RUNNING"
    r = rig("recover", str(out))
    assert r.returncode == 0 and "ABORTED" in r.stdout, r.stdout + r.stderr
    rec = json.loads((out / "record.json").read_text())
    assert rec["outcome"] == "ABORTED" and "recovered from the journal" in rec["outcome_reason"]
    ticks = read_signals(out)["tick"]
    assert len(ticks) >= seen and ticks[0] == 0
    assert not (out / JOURNAL_FILE).exists()
    assert "nothing to recover" in rig("recover", str(out)).stdout


def test_the_journal_is_on_disk_before_the_loop_starts_and_the_record_says_what_bound_it_held(tmp_path):
    """Under load the journal stayed 0 bytes 4-16 s into a real-time run: its first batch paid pyarrow's one-time
    costs (issue 28 item 11). Its schema now reaches the disk before the rig is told it is ready, and what it held
    (the longest gaps between its appends and its fsyncs) goes into the record beside what it promises."""
    from helpers import shared_buffers

    from rig.run.journal import Journal

    path = tmp_path / JOURNAL_FILE
    with shared_buffers(n_ticks=10) as (buf, layout):
        j = Journal.start(path, buf, layout)
        try:
            assert path.stat().st_size > 0  # no row is finished yet: before, the file was empty until one was
            cols, _ = read_journal(path)
            assert len(cols.get("tick", ())) == 0
        finally:
            held = j.stop(0)
    assert set(held) == {"max_append_gap_s", "max_fsync_gap_s"} and all(v >= 0 for v in held.values())
    prof = make_profile(SHORT_PROFILE, ["duration_s=1.5", "metrics.window_s=1", *RT_MARGINS])
    res = run(RunRequest(prof, realtime=True, out_dir=tmp_path / "r", rerun="off", announce=lambda m: None))
    journal = res.record["journal"]
    assert journal["interval_s"] == 0.25 and journal["fsync_every_s"] == 2.0
    assert journal["max_append_gap_s"] > 0 and journal["max_fsync_gap_s"] >= 0
