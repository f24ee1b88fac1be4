"""What the tests share: the rig's command line as a user runs it, a short profile, and backends and controllers
for fault paths. Tests import it as ``helpers`` (pytest puts tests/ on the path); the rig processes a test starts
find it too (``PYTHONPATH`` in :func:`rig_env`), so ``helpers:RecordingSim`` names a plugin backend anywhere."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import can
import numpy as np
import pytest
import yaml

from rig.controllers.baseline import BaselineController
from rig.core.errors import BackendIOError
from rig.drivers.sim import SimBackend
from rig.profile.load import load_profile_text

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
#: the installed console script, as a user runs it (not ``python -m rig``, which would put the working directory
#: on sys.path)
RIG = Path(sys.executable).with_name("rig")

SHORT_PROFILE = """
schema_version: 1
name: short
description: a 3 s 0.5 Hz sinusoid for quick tests
duration_s: 3
seed: 7
reference: {kind: sinusoid, amplitude_m: 0.05, frequency_hz: 0.5}
metrics: {window_s: 1}
criteria:
  s1rms_mm: {max: 50}
"""

#: a readings study's toy case (format with ``name`` and ``payload``, kg): 2 s, judged on its last second
STUDY_CASE = """
schema_version: 1
name: {name}
duration_s: 2
seed: 1
reference: {{kind: sinusoid, amplitude_m: 0.05, frequency_hz: 0.5}}
plant: {{payload_kg: {payload}}}
metrics: {{window_s: 1}}
"""

#: ``rig`` arguments of a 1 s run judged on its last half second
ONE_S_SETS = ["--set", "duration_s=1", "--set", "metrics.window_s=0.5"]
#: ``--set`` words of a 2 s run judged on its last second
QUICK = ["duration_s=2", "metrics.window_s=1"]

#: safety margins for real-time runs whose subject is not the loop's timing (telemetry, journals, kill -9,
#: channels): a loaded 2-core machine stalls a process for hundreds of ms at a time, and the bench's defaults
#: (10 ms late, 100 missed ticks) or even 0.5 s / 400 ticks then end the run ERROR before it shows what the test is
#: about; nor would the timing budget's strict defaults (one period, no missed tick). The loop's own timing is tested
#: with its own budgets (test_realtime.py, the fake clock of
#: test_adversarial.py), and a run that misses ticks is still judged on the rows it has.
RT_MARGINS = [
    "safety.max_late_s=5",
    "safety.max_missed_ticks=1000000",
    "timing_budget.late_max_us=5000000",
    "timing_budget.missed_ticks=1000000",
]
#: the same as ``rig`` arguments
RT_MARGIN_ARGS = [w for s in RT_MARGINS for w in ("--set", s)]


@contextlib.contextmanager
def shared_buffers(n_ticks: int = 10):
    """A run's shared buffers and layout (a 1 ms period, a reference at rest) for a helper process to attach to;
    unlinked afterwards."""
    from rig.run.buffers import Buffers
    from rig.run.layout import SignalLayout

    layout = SignalLayout(period_s=1e-3, refs=np.zeros((n_ticks, 4)), dist_x_m=np.zeros(n_ticks), diagnostic_names=())
    buf = Buffers.allocate(layout, shared=True)
    try:
        yield buf, layout
    finally:
        buf.release(unlink=True)


def one_line(r, status: int) -> str:
    """The one stderr line of a command (:func:`rig`) that exited ``status``, with no traceback."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == status, r.stdout + r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def make_profile(text: str = SHORT_PROFILE, overrides=()):
    return load_profile_text(text, "test.yaml", overrides)


class RecordingSim(SimBackend):
    """The sim backend, remembering every command written, optionally failing on a given tick."""

    name = "recording-sim"
    fail_on_tick: int | None = None
    instances: list[RecordingSim] = []

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.writes: list[float] = []
        RecordingSim.instances.append(self)

    def _read(self, tick):
        if self.fail_on_tick is not None and tick == self.fail_on_tick:
            raise BackendIOError(f"{self.name}: simulated read failure at tick {tick}")
        return super()._read(tick)

    def _write(self, u_v):
        self.writes.append(float(u_v))
        super()._write(u_v)


#: the recording backend by its plugin path, as a user would name an outside backend
RECORDING = "helpers:RecordingSim"


class NoInjectSim(RecordingSim):
    """A backend that cannot inject sensor disturbances itself: the loop adds them in software."""

    name = "no-inject-sim"
    injects_sensor_disturbance = False


class FaultyController(BaselineController):
    """The baseline, until ``fault_tick``: then a NaN, a Ctrl-C or an exception (``fault``)."""

    name = "faulty"
    fault_tick = 500
    fault = "nan"

    def step(self, t_s, meas, ref):
        if round(t_s / self.period_s) == self.fault_tick:
            if self.fault == "nan":
                return float("nan")
            if self.fault == "interrupt":
                raise KeyboardInterrupt
            raise ZeroDivisionError("controller bug")
        return super().step(t_s, meas, ref)


def open_loop(plant, u_v: np.ndarray, period_s: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """The sim's measurements and true state (len(u_v) × 3, × 9) under the valve commands ``u_v`` (V), seed 0, from
    rest at x = 0: the exact recording identification works on."""
    n = len(u_v)
    b = SimBackend(plant, period_s, n, seed=0, x0_m=0.0)
    y, truth = np.zeros((n, 3)), np.zeros((n, 9))
    with b:
        b.open()
        b.arm()
        for k in range(n):
            y[k] = b.read(k)
            truth[k] = b.truth()
            b.write(float(u_v[k]))
    return y, truth


def read_signals(run_dir: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(Path(run_dir) / "signals.parquet")
    return {k: t.column(k).to_numpy() for k in t.column_names}


def rig_env(env: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a rig process started by a test: this one, tests/ importable (plugins such as
    ``helpers:RecordingSim``, ``broken_plugins:...``), plus ``env``."""
    path = os.pathsep.join(p for p in (str(TESTS), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, **(env or {})}


class _Captured:
    """fd 1 and 2 sent to a file for the length of an in-process command: what its child processes (the journal,
    a pool's workers) and C code write there is part of what a user would see."""

    def __enter__(self):
        import tempfile

        sys.stdout.flush(), sys.stderr.flush()
        self.file = tempfile.TemporaryFile(mode="w+b")
        self.saved = [os.dup(1), os.dup(2)]
        for fd in (1, 2):
            os.dup2(self.file.fileno(), fd)
        return self

    def __exit__(self, *exc):
        for fd, saved in zip((1, 2), self.saved, strict=True):
            os.dup2(saved, fd)
            os.close(saved)
        self.file.seek(0)
        self.text = self.file.read().decode(errors="replace")
        self.file.close()


#: environment variables read as the interpreter or a library starts, which an in-process command cannot be given
_READ_AT_START = ("NUMBA_", "PYTHON", "RUST_LOG", "OMP_", "MPLBACKEND")


def rig(
    *args,
    cwd: Path | str = REPO,
    env: dict[str, str] | None = None,
    input: str | None = None,
    timeout: float | None = None,
    stdin: int | None = None,
):
    """``rig ARGS`` run to completion in this process through :func:`rig.cli.main`, as the console script runs it
    but without the ~2 s of a new interpreter and its imports: a CompletedProcess (``returncode``, text ``stdout``
    and ``stderr``). ``cwd`` and ``env`` hold for the call only; ``input`` is its stdin (empty, not a terminal, by
    default). What a process of its own would keep apart is put back afterwards: the signal handlers, the working
    directory, the environment, the CPU affinity, the unraisable hook. Where a process boundary is the subject
    (signals, kill -9, stdin a terminal, what the interpreter reads at start-up) use :func:`rig_process`."""
    import io
    import signal

    from rig.cli import main

    if stdin not in (None, subprocess.DEVNULL):
        raise TypeError("rig(): a stdin other than DEVNULL needs a process: use rig_process")
    at_start = sorted(k for k in env or () if k.startswith(_READ_AT_START))
    if at_start:  # set now, they would change nothing and the test would pass without its subject
        raise TypeError(f"rig(): {at_start} are read as an interpreter starts: use rig_process")
    argv = [str(a) for a in args]
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    old_cwd, old_env, old_stdin = os.getcwd(), dict(os.environ), sys.stdin
    old_affinity, old_hook = os.sched_getaffinity(0), sys.unraisablehook
    out, err = io.StringIO(), io.StringIO()
    os.environ.update(rig_env(env))
    os.chdir(cwd)
    sys.stdin = io.StringIO(input or "")
    try:
        with _Captured() as fds, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = main(argv)
            except SystemExit as e:  # argparse's usage errors (2), --help and --version (0)
                status = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        sys.stdin = old_stdin
        os.chdir(old_cwd)
        os.environ.clear()
        os.environ.update(old_env)
        os.sched_setaffinity(0, old_affinity)
        sys.unraisablehook = old_hook
        for s, h in handlers.items():
            signal.signal(s, h)
    return subprocess.CompletedProcess(["rig", *argv], status, out.getvalue(), err.getvalue() + fds.text)


def rig_process(*args, cwd: Path | str = REPO, env: dict[str, str] | None = None, timeout: float = 300, **kw):
    """Run the ``rig`` console script with ARGS to completion in a process of its own; returns the CompletedProcess
    (text stdout and stderr)."""
    return subprocess.run(
        [str(RIG), *map(str, args)], cwd=cwd, env=rig_env(env), capture_output=True, text=True, timeout=timeout, **kw
    )


def rig_popen(*args, cwd: Path | str = REPO, env: dict[str, str] | None = None, **kw) -> subprocess.Popen:
    """Start ``rig ARGS`` (stdout and stderr piped, text; faulthandler on, so a hung process can be made to say
    where every thread was with SIGABRT)."""
    kw.setdefault("stdout", subprocess.PIPE)
    kw.setdefault("stderr", subprocess.PIPE)
    return subprocess.Popen(
        [str(RIG), *map(str, args)], cwd=cwd, env=rig_env({"PYTHONFAULTHANDLER": "1", **(env or {})}), text=True, **kw
    )


#: exit status of :func:`on_readonly_dir`'s shell when the read-only mount could not be made
_NO_MOUNT = 97


def on_readonly_dir(ro_dir: Path, argv: list, cwd: Path | str = REPO, timeout: float = 300):
    """Run ``argv`` to completion with ``ro_dir`` (and what is in it) read-only: bind-mounted onto itself and
    remounted read-only in a user and mount namespace of the process's own, so that it refuses root too, as a
    read-only file system does (chmod does not: root ignores permission bits). Returns the CompletedProcess (text
    stdout and stderr); skips the test where the namespaces are not permitted (no ``unshare``, a sandbox)."""
    import pytest

    script = f'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" || exit {_NO_MOUNT}; exec "$@"'
    cmd = ["unshare", "--map-root-user", "--mount", "sh", "-c", script, str(ro_dir), *map(str, argv)]
    try:
        r = subprocess.run(cmd, cwd=cwd, env=rig_env(), capture_output=True, text=True, timeout=timeout)
    except FileNotFoundError:
        pytest.skip("no unshare here: cannot make a read-only directory that root cannot write")
    if r.returncode == _NO_MOUNT or (r.returncode == 1 and "unshare:" in r.stderr):
        pytest.skip(f"no user and mount namespaces here ({r.stderr.strip()}): cannot make a read-only directory")
    return r


#: ``python -c`` it, with a JSON list of argument lists: each ``rig.cli.main(ARGS)`` in this one process, printing
#: a JSON list of [exit status, stderr] (a process boundary only where :func:`on_readonly_dir` needs one)
MAIN_EACH = """
import contextlib, io, json, sys
from rig.cli import main
out = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            status = main(argv)
        except SystemExit as e:  # argparse's usage errors
            status = e.code
    out.append([status, err.getvalue()])
print(json.dumps(out))
"""


def case_file(tmp_path, name: str, sets: dict) -> Path:
    """The paper case ``name`` cut to 1 s, with ``sets`` merged into its sections, as a file in ``tmp_path``."""
    data = yaml.safe_load((REPO / "profiles" / "paper" / f"{name}.yaml").read_text())
    data.update(duration_s=1, metrics={"window_s": 0.5})
    for key, value in sets.items():
        data.setdefault(key, {}).update(value)
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def echo_job(i: int) -> dict:
    """A pool job that returns at once (its row: ``{"i": i}``)."""
    return {"i": i}


def wait_for_file_job(path: str, deadline_s: float = 600.0) -> dict:
    """A pool job that waits (in the pool's run state) until ``path`` exists, ``deadline_s`` at most: a worker the
    rig failed to end must not spin on for ever after its test."""
    import time

    from rig.batch import pool

    end = time.monotonic() + deadline_s
    with pool.in_job():
        while not Path(path).exists() and time.monotonic() < end:
            time.sleep(0.02)
    return {"path": path}


def running(pid: int) -> bool:
    """Whether process ``pid`` runs (exists and is not a zombie); False once it is gone, read in one go (a process
    reaped between a check and a read of /proc is gone, not an error)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class Capture:
    """``candump -L CHANNEL`` into a file while a block runs; it is listening before the block starts (a marker
    frame it wrote proves it)."""

    MARKER = can.Message(arbitration_id=0x7A5, data=b"rigmark!", is_extended_id=False)

    def __init__(self, channel: str, path: Path) -> None:
        self.channel, self.path = channel, path

    def __enter__(self) -> Capture:
        self.out = open(self.path, "w")
        self.proc = subprocess.Popen(["candump", "-L", self.channel], stdout=self.out, stderr=subprocess.PIPE)
        with can.Bus(interface="socketcan", channel=self.channel) as bus:
            while "7A5#" not in self.path.read_text():
                bus.send(self.MARKER)
                if self.proc.poll() is not None:
                    pytest.fail(f"candump ended: {self.proc.stderr.read()}")
                threading.Event().wait(0.05)  # candump writes as it receives: wait for the marker to show
        return self

    def __exit__(self, *exc) -> None:
        self.proc.send_signal(signal.SIGINT)
        self.proc.wait(30)
        self.out.close()

    def frames(self) -> list[tuple[int, bytes]]:
        """(id, data) of every frame captured but the markers, in order."""
        out = []
        for line in self.path.read_text().splitlines():
            parts = line.split()
            if len(parts) >= 3 and "#" in parts[2]:
                ident, data = parts[2].split("#", 1)
                if ident != "7A5":
                    out.append((int(ident, 16), bytes.fromhex(data)))
        return out
