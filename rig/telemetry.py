"""Rerun telemetry: every signal of every tick to a live viewer and to ``run.rrd``, never from inside a tick.

The loop writes its rows into preallocated buffers and nothing else. Under ``--realtime`` those buffers live in
shared memory and a separate process (:func:`_sender_main`) reads finished rows every ~25 ms and sends them with
``send_columns`` — no Rerun call, encoding or file write in the control process, so no GIL contention with the
1 kHz loop. If the sender falls more than ``max_lag_s`` behind it drops the oldest unsent rows and counts them; it
never queues without bound. A lockstep run produces rows far faster than any viewer shows them, so its recording is
sent in a few large batches right after the loop ends, in-process. Either way ``run.rrd`` is written; a viewer
that is absent, refuses the connection or goes away does not stop, slow or fail the run — the record says so.

rerun (and its blueprint module) is imported inside the functions that use it, not at the top: it costs ~0.3 s that
``rig validate``, ``rig list`` and ``--help`` need not pay.

Modes (``--rerun``): ``off``; ``save`` (the default: ``run.rrd``); ``spawn`` (a local viewer, and save);
``connect[=URL]`` (stream to a running viewer over gRPC, and save); ``serve[=IP]`` (a gRPC server on 127.0.0.1, or
on the address given, that viewers connect to; and save); ``serve-web[=IP]`` (the same plus rerun's web viewer, which
rerun-sdk 0.41 always binds to every interface: an explicit choice, announced).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import ipaddress
import multiprocessing as mp
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np

from rig.buffers import Buffers, signal_columns
from rig.errors import InputError

RRD_FILE = "run.rrd"
APP_ID = "rig"
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
MODES = ("off", "save", "spawn", "connect", "serve", "serve-web")
SERVE_MODES = ("serve", "serve-web")
BATCH_ROWS = 5000
LIVE_WINDOW_S = 10.0

# entity -> (series names, columns, scale); one Scalars entity of several series each (units in the names)
GROUPS: tuple[tuple[str, tuple[str, ...], tuple[str, ...], float], ...] = (
    ("position_mm", ("reference", "measured", "true"), ("ref_x_m", "y_x_m", "true_x_m"), 1e3),
    ("tracking_error_s1_mm", ("measured", "true"), ("s1_mm", "true_s1_mm"), 1.0),
    ("velocity_mps", ("reference", "td_estimate", "true"), ("ref_v_mps", "ctrl_td_v_mps", "true_v_mps"), 1.0),
    (
        "pressure_kpa",
        ("pa_measured", "pb_measured", "pa_true", "pb_true"),
        ("y_pa_pa", "y_pb_pa", "true_pa_pa", "true_pb_pa"),
        1e-3,
    ),
    ("valve_command_v", ("u", "u_controller"), ("u_v", "u_ctrl_v"), 1.0),
    ("sensor_disturbance_mm", ("position",), ("dist_x_m",), 1e3),
    ("load/force_n", ("force",), ("load_force_n",), 1.0),
    ("load/spring_stiffness_n_m", ("stiffness",), ("load_stiffness_n_m",), 1.0),
    (
        "controller/theta_hat",
        ("theta1_inv_kg", "theta2_mps2", "theta3_bar_s", "theta4_bar_s"),
        ("ctrl_theta1", "ctrl_theta2", "ctrl_theta3", "ctrl_theta4"),
        1.0,
    ),
    ("controller/nn_weight_norms", ("wp_norm", "wq_norm"), ("ctrl_wp_norm", "ctrl_wq_norm"), 1.0),
    ("controller/nn_outputs", ("nnp_mps2", "nnq_bar_s"), ("ctrl_nnp_mps2", "ctrl_nnq_bar_s"), 1.0),
    ("controller/sliding", ("s1_m", "s2_mps", "s3_bar"), ("ctrl_s1_m", "ctrl_s2_mps", "ctrl_s3_bar"), 1.0),
    ("controller/virtual_control", ("p_bar", "q_bar_s"), ("ctrl_p_bar", "ctrl_q_bar_s"), 1.0),
    ("plant/temperature_k", ("ta", "tb"), ("true_ta_k", "true_tb_k"), 1.0),
    ("loop/timing_us", ("late", "work"), ("late_us", "work_us"), 1.0),
    ("loop/missed_ticks", ("cumulative",), ("missed_ticks",), 1.0),
)
EVENTS_ENTITY = "supervisor/events"
# recordings kept open after their run so that `serve` goes on serving until the user stops it (see hold_open)
_SERVING: list[Any] = []


@dataclass(frozen=True)
class Mode:
    name: str
    url: str | None = None

    @property
    def serves(self) -> bool:
        """Whether this mode runs a server that outlives the run until the user stops it."""
        return self.name in SERVE_MODES

    @classmethod
    def parse(cls, text: str) -> Mode:
        """``off``, ``save``, ``spawn``, ``connect[=URL]``, ``serve[=IP]``, ``serve-web[=IP]``; raises InputError."""
        name, _, url = str(text).partition("=")
        if name not in MODES or (url and name not in ("connect", *SERVE_MODES)):
            raise InputError(
                f"--rerun {text!r}: expected one of off, save, spawn, connect[=URL], serve[=IP], serve-web[=IP]"
            )
        if name in SERVE_MODES:
            ip = url or "127.0.0.1"
            try:
                ipaddress.ip_address(ip)
            except ValueError:
                raise InputError(f"--rerun {text!r}: expected an IP address to bind, e.g. {name}=127.0.0.1") from None
            return cls(name, ip)
        if name == "connect":
            url = url or DEFAULT_CONNECT_URL
            p = urlparse(url)
            if not p.scheme.startswith("rerun") or not p.hostname or not p.port:
                raise InputError(f"--rerun connect={url}: expected a URL like {DEFAULT_CONNECT_URL}")
        return cls(name, url or None)


def entity_groups(columns) -> list[tuple[str, list[str], list[str], float]]:
    """The groups whose columns exist in this run, with the remaining ctrl_* and true_* columns grouped too."""
    have = set(columns)
    used = set()
    out = []
    for entity, names, cols, scale in GROUPS:
        pairs = [(n, c) for n, c in zip(names, cols, strict=True) if c in have]
        if pairs:
            out.append((entity, [n for n, _ in pairs], [c for _, c in pairs], scale))
            used.update(c for _, c in pairs)
    rest_ctrl = sorted(c for c in have if c.startswith("ctrl_") and c not in used)
    if rest_ctrl:
        out.append(("controller/other_diagnostics", [c[5:] for c in rest_ctrl], rest_ctrl, 1.0))
    rest_true = sorted(c for c in have if c.startswith("true_") and c not in used)
    if rest_true:
        out.append(("plant/other_state", [c[5:] for c in rest_true], rest_true, 1.0))
    return out


def blueprint(groups_present: list[str] | None = None):
    """The shipped layout: the tracking signals large, the controller's internals and loop timing beside them."""
    import rerun.blueprint as rrb

    window = rrb.VisibleTimeRange(
        "sim_time",
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-LIVE_WINDOW_S),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )

    # legends in the top-left corner: the live data scrolls in at the right edge, where the default legend sits
    legend = rrb.PlotLegend(corner=rrb.components.Corner2D.LeftTop, visible=True)

    def ts(entity: str, name: str):
        return rrb.TimeSeriesView(origin=f"/{entity}", name=name, time_ranges=window, plot_legend=legend)

    main = rrb.Vertical(
        ts("position_mm", "Position and reference (mm)"),
        ts("tracking_error_s1_mm", "Tracking error s1 (mm)"),
        ts("pressure_kpa", "Chamber pressures (kPa)"),
        ts("valve_command_v", "Valve command (V)"),
    )
    ctrl = rrb.Vertical(
        ts("controller/theta_hat", "Adaptive estimates θ̂"),
        ts("controller/nn_weight_norms", "Network weight norms"),
        ts("controller/nn_outputs", "Network outputs"),
        ts("controller/sliding", "Sliding variables s1, s2, s3"),
    )
    side = rrb.Vertical(
        ts("loop/timing_us", "Loop: lateness and work per tick (µs)"),
        ts("loop/missed_ticks", "Loop: missed ticks"),
        rrb.TextLogView(origin=f"/{EVENTS_ENTITY}", name="Supervisor: states, trips, faults"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(main, ctrl, side, column_shares=[2, 1.5, 1.2]),
        rrb.TimePanel(timeline="sim_time"),  # open on simulated time (s), not on the tick counter
        collapse_panels=False,
    )


def save_blueprint(path: Path) -> Path:
    """Write the shipped blueprint as an ``.rbl`` file (the viewer opens it with the recording)."""
    blueprint().save(APP_ID, str(path))
    return path


# --------------------------------------------------------------------------------------------------------------------
# sending


def _recording(recording_id: str, rrd: Path, mode: Mode, announce, notes: list[str]):
    """A recording stream with the sinks of ``mode``; returns (stream, viewer address or None).

    A viewer that refuses the connection at the start gets no gRPC sink (its client would block the end of the run
    for 5 s trying): the run records to the file only, and ``notes`` says so.
    """
    import rerun as rr

    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    sinks = [rr.FileSink(str(rrd))]
    address = None
    if mode.name == "connect":
        address = mode.url
        if viewer_reachable(address, timeout_s=0.5) is False:
            notes.append(f"viewer at {address} refused the connection; recording to {rrd.name} only")
        else:
            sinks.append(rr.GrpcSink(mode.url))
    elif mode.name == "spawn":
        rr.spawn(port=9876, connect=False)
        sinks.append(rr.GrpcSink(DEFAULT_CONNECT_URL))
        address = DEFAULT_CONNECT_URL
    elif mode.serves:
        ip = mode.url or "127.0.0.1"
        port = _free_port(ip)
        sinks.append(rr.GrpcServerSink(bind_ip=ip, port=port))
        address = f"rerun+http://{ip}:{port}/proxy"
        announce(f"rerun: serving gRPC at {address}; open it with: rerun {address}")
        if mode.name == "serve-web":
            web = _free_port(ip)
            rr.serve_web_viewer(web_port=web, open_browser=False, connect_to=address)
            announce(
                f"rerun: web viewer at http://{ip}:{web}/?url={address} — rerun-sdk binds it to every interface "
                f"(0.0.0.0:{web}): anyone who can reach this machine can open it"
            )
    rec.set_sinks(*sinks, default_blueprint=blueprint())
    rec.set_log_time_enabled(False)  # the rig's own timelines only: 6–20 % smaller files
    return rec, address


def _free_port(ip: str = "127.0.0.1") -> int:
    family = socket.AF_INET6 if ":" in ip else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((ip, 0))
        return s.getsockname()[1]


def viewer_reachable(url: str | None, timeout_s: float = 0.2) -> bool | None:
    """Whether something accepts TCP connections at the viewer's address (None when there is no viewer)."""
    if not url:
        return None
    p = urlparse(url)
    try:
        with socket.create_connection((p.hostname, p.port), timeout=timeout_s):
            return True
    except OSError:
        return False


def warm_up(rec, groups) -> None:
    """Send each entity's series names once, static: the first send of an entity costs 7–20 ms."""
    import rerun as rr

    for entity, names, _, _ in groups:
        rec.log(entity, rr.SeriesLines(names=names), static=True)
    # at t = 0, not static: static text on the events entity would shadow every event logged after it
    _at(rec, 0.0)
    rec.log(EVENTS_ENTITY, rr.TextLog("telemetry ready", level="DEBUG"))


def _at(rec, t_s: float) -> None:
    rec.set_time("sim_time", duration=float(t_s))
    rec.set_time("tick", sequence=int(round(float(t_s) * 1000)))


def send_rows(
    rec, cols: dict[str, np.ndarray], timing: dict[str, np.ndarray], groups, period_s: float, row0: int
) -> int:
    """Send one batch of rows as columns; returns the number of samples sent."""
    import rerun as rr

    ticks = cols["tick"]
    if len(ticks) == 0:
        return 0
    data = dict(cols)
    data.update({"late_us": timing["late_us"], "work_us": timing["work_us"]})
    data["missed_ticks"] = (ticks - (row0 + np.arange(len(ticks)))).astype(np.float64)
    indexes = [rr.TimeColumn("tick", sequence=ticks), rr.TimeColumn("sim_time", duration=ticks * period_s)]
    n = 0
    for entity, _, columns, scale in groups:
        arr = np.column_stack([data[c] for c in columns]).astype(np.float64) * scale
        rec.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=arr))
        n += arr.size
    return n


def send_events(rec, events: list[dict]) -> None:
    import rerun as rr

    for ev in events:
        level = "ERROR" if ev["state"] == "fault" else "INFO"
        t = ev.get("t_s")
        _at(rec, 0.0 if t is None else float(t))  # before the loop: at t = 0 (untimed rows would be static)
        rec.log(EVENTS_ENTITY, rr.TextLog(f"[{ev['state']}] {ev['message']}", level=level))


@dataclass
class TelemetryReport:
    mode: str
    rrd: str | None = None
    live: bool = False
    viewer: str | None = None
    samples_sent: int = 0
    rows_sent: int = 0
    rows_dropped: int = 0
    batches: int = 0
    max_batch_ms: float = 0.0
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def write_recording(
    rrd: Path,
    mode: Mode,
    recording_id: str,
    buf,
    rows: int,
    columns_fn,
    period_s: float,
    events: list[dict],
    announce,
    report: TelemetryReport | None = None,
) -> TelemetryReport:
    """Send a finished run's rows in large batches from this process (lockstep runs, and the fallback)."""
    report = report or TelemetryReport(mode.name)
    t0 = time.perf_counter()
    rec, address = _recording(recording_id, rrd, mode, announce, report.notes)
    report.viewer = address
    groups = None
    for a in range(0, rows, BATCH_ROWS):
        b = min(rows, a + BATCH_ROWS)
        cols, timing = columns_fn(a, b)
        groups = groups or entity_groups(list(cols) + ["late_us", "work_us", "missed_ticks"])
        if a == 0:
            warm_up(rec, groups)
        tb = time.perf_counter()
        report.samples_sent += send_rows(rec, cols, timing, groups, period_s, a)
        report.max_batch_ms = max(report.max_batch_ms, (time.perf_counter() - tb) * 1e3)
        report.batches += 1
        report.rows_sent = b
    send_events(rec, events)
    rec.flush(timeout_sec=10.0)
    if mode.serves:
        _SERVING.append(rec)  # the gRPC server and web viewer live as long as the stream
    else:
        rec.disconnect()
    report.rrd = rrd.name
    report.notes.append(f"sent after the loop in {time.perf_counter() - t0:.2f} s (lockstep)")
    return report


# --------------------------------------------------------------------------------------------------------------------
# the live sender process (real time)

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Ask Linux to send SIGTERM to this process when its parent dies (prctl PR_SET_PDEATHSIG); no-op elsewhere."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _sender_main(cfg: dict, ready_q, result_q, events_q, stop_evt, final_rows, release_evt) -> None:
    """The sender process: attach the shared buffers, warm up, then send finished rows every ~25 ms."""
    report = TelemetryReport(cfg["mode"], live=True)
    buf = None
    # The rig process owns this one: a Ctrl-C at the terminal is the rig's to handle (it tells this process when to
    # stop), and if the rig dies outright the kernel ends this process too, so that no server outlives it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    try:
        cpus = os.sched_getaffinity(0)
        if len(cpus) > 1:  # keep off the CPU the real-time loop pins itself to (the last one)
            os.sched_setaffinity(0, cpus - {max(cpus)})
    except (AttributeError, OSError):
        pass
    try:
        mode = Mode(cfg["mode"], cfg["url"])
        buf = Buffers.attach(cfg["shm"], cfg["n"], cfg["n_diag"], cfg["n_truth"])
        refs, dist, load = cfg["refs"], cfg["dist"], cfg["load"]

        def columns_fn(a, b):
            return signal_columns(buf, a, b, cfg["period_s"], refs, dist, cfg["diag_names"], cfg["truth_names"], load)

        if cfg.get("debug_fail"):
            raise RuntimeError("debug_fail: the sender was told to fail at start")
        rec, address = _recording(
            cfg["recording_id"], Path(cfg["rrd"]), mode, lambda m: ready_q.put(("note", m)), report.notes
        )
        report.viewer = address
        probe = columns_fn(0, 0)[0]
        groups = entity_groups(list(probe) + ["late_us", "work_us", "missed_ticks"])
        warm_up(rec, groups)
        rec.flush(timeout_sec=5.0)
        reachable = viewer_reachable(address)
        ready_q.put(("ready", None))
        max_lag = int(cfg["max_lag_s"] / cfg["period_s"])
        sent = 0
        last_probe = time.monotonic()
        while True:
            done = stop_evt.is_set()
            avail = final_rows.value if done else buf.finished_rows(sent)
            if not done and avail - sent > max_lag:
                skip = avail - sent - max_lag
                report.rows_dropped += skip
                sent += skip
            while sent < avail:
                b = min(avail, sent + BATCH_ROWS)
                cols, timing = columns_fn(sent, b)
                tb = time.perf_counter()
                report.samples_sent += send_rows(rec, cols, timing, groups, cfg["period_s"], sent)
                dt = time.perf_counter() - tb
                report.max_batch_ms = max(report.max_batch_ms, dt * 1e3)
                report.batches += 1
                report.rows_sent += b - sent
                sent = b
                if cfg.get("debug_batch_delay_s"):
                    time.sleep(cfg["debug_batch_delay_s"])
                if not done:
                    break  # one batch per wake-up while live; catch up at the end
            if done and sent >= avail:
                break
            if address and time.monotonic() - last_probe > 1.0:
                last_probe = time.monotonic()
                now = viewer_reachable(address)
                if now != reachable:
                    report.notes.append(f"viewer at {address} {'came back' if now else 'went away'} at row {sent}")
                    reachable = now
            time.sleep(cfg["interval_s"])
        events = []
        while True:
            try:
                events.append(events_q.get_nowait())
            except queue.Empty:
                break
        send_events(rec, events)
        rec.flush(timeout_sec=10.0)
        report.rrd = Path(cfg["rrd"]).name
        if mode.serves:
            result_q.put(report.as_dict())
            report = None
            release_evt.wait()  # keep serving until the rig is told to stop
        rec.disconnect()
    except BaseException as e:  # noqa: BLE001 - reported to the supervisor, which falls back
        report.notes.append(f"sender failed: {type(e).__name__}: {e}")
        report.notes.append(traceback.format_exc(limit=3))
        try:
            ready_q.put(("failed", repr(e)))
        except Exception:  # noqa: BLE001
            pass
    finally:
        if buf is not None:
            buf.release()
        if report is not None:
            result_q.put(report.as_dict())


class LiveSender:
    """Owns the sender process of a real-time run."""

    def __init__(
        self,
        rrd: Path,
        mode: Mode,
        recording_id: str,
        buf,
        refs,
        dist,
        period_s: float,
        diag_names,
        truth_names,
        load=None,
        max_lag_s: float = 1.0,
        interval_s: float = 0.025,
        debug_batch_delay_s: float = 0.0,
        debug_fail: bool = False,
    ) -> None:
        ctx = mp.get_context("spawn")
        self.ready_q, self.result_q, self.events_q = ctx.Queue(), ctx.Queue(), ctx.Queue()
        self.stop_evt = ctx.Event()
        self.release_evt = ctx.Event()
        self.final_rows = ctx.Value("q", 0)
        self.serving = mode.serves
        cfg = {
            "shm": buf.shm.name,
            "n": len(buf.tick),
            "n_diag": buf.diag.shape[1],
            "n_truth": 0 if buf.truth is None else buf.truth.shape[1],
            "refs": refs,
            "dist": dist,
            "load": load,
            "period_s": period_s,
            "diag_names": tuple(diag_names),
            "truth_names": tuple(truth_names),
            "mode": mode.name,
            "url": mode.url,
            "rrd": str(rrd),
            "recording_id": recording_id,
            "max_lag_s": max_lag_s,
            "interval_s": interval_s,
            "debug_batch_delay_s": debug_batch_delay_s,
            "debug_fail": debug_fail,
        }
        self.proc = ctx.Process(
            target=_sender_main,
            name="rig-telemetry",
            daemon=True,
            args=(cfg, self.ready_q, self.result_q, self.events_q, self.stop_evt, self.final_rows, self.release_evt),
        )
        self.notes: list[str] = []

    def start(self, timeout_s: float = 30.0, announce=None) -> bool:
        """Start the process and wait until every entity is warmed up; False if it did not get ready."""
        self.proc.start()
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                kind, msg = self.ready_q.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                break
            if kind == "note" and announce:
                announce(msg)
            elif kind == "ready":
                return True
            elif kind == "failed":
                self.notes.append(f"telemetry sender failed to start: {msg}")
                return False
        self.notes.append(f"telemetry sender not ready after {timeout_s:g} s")
        return False

    def event(self, ev: dict) -> None:
        try:
            self.events_q.put_nowait(ev)
        except Exception:  # noqa: BLE001 - events are telemetry, never a reason to fail the run
            pass

    def finish(self, rows: int, timeout_s: float = 120.0) -> dict | None:
        """Tell the sender the run has ended with ``rows`` rows; wait for it to send the rest and report."""
        self.final_rows.value = rows
        self.stop_evt.set()
        try:
            report = self.result_q.get(timeout=timeout_s)
        except queue.Empty:
            report = None
        if self.serving and report is not None and self.proc.is_alive():
            _SERVING.append(self)  # goes on serving until hold_open() returns
            return report
        self.disconnect()
        return report

    def disconnect(self, timeout_s: float = 3.0) -> None:
        """Stop the sender process (it stops serving): asked, then terminated, then killed."""
        self.release_evt.set()
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(1.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(1.0)


def stop_serving() -> None:
    """End every server a ``serve`` run left open (idempotent)."""
    while _SERVING:
        _SERVING.pop().disconnect()


def hold_open(announce=print) -> None:
    """For ``--rerun serve``: keep serving the finished recording until the first Ctrl-C or SIGTERM, then stop."""
    if not _SERVING:
        return
    stop = threading.Event()
    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        announce("rerun: the run has ended; still serving its recording — Ctrl-C (or SIGTERM) stops")
        stop.wait()
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        stop_serving()


def view_command(run_dirs: list[Path]) -> list[str]:
    """The command that opens the recordings of ``run_dirs`` in one viewer; raises InputError if one is missing."""
    files = []
    for d in run_dirs:
        p = Path(d)
        rrd = p if p.suffix == ".rrd" else p / RRD_FILE
        if not rrd.is_file():
            raise InputError(f"{d}: no {RRD_FILE} (was the run made with --rerun off?)")
        files.append(str(rrd))
    return [sys.executable, "-m", "rerun", *files]


def open_viewer(run_dirs: list[Path]) -> int:
    """Open the viewer on the recordings (it needs a display); returns its exit status."""
    cmd = view_command(run_dirs)
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY") and sys.platform.startswith("linux"):
        raise InputError(
            "rig view: no display here (DISPLAY is not set); copy the .rrd files to a machine with one, "
            f"or run: {' '.join(cmd)}"
        )
    return subprocess.call(cmd)


def read_rrd(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """Scalar entities of a saved recording, read back with Rerun's own reader: entity -> tick, sim_time_s, values.

    Rows of one entity are concatenated over its chunks and sorted by tick.
    """
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, list]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        chunks = RrdReader(str(path)).stream().to_chunks()
    for c in chunks:
        batch = c.to_record_batch()
        names = batch.schema.names
        if "Scalars:scalars" not in names or "tick" not in names:
            continue
        e = out.setdefault(c.entity_path.lstrip("/"), {"tick": [], "sim_time_s": [], "values": []})
        e["tick"].append(batch.column("tick").to_numpy())
        st = batch.column("sim_time").cast("int64").to_numpy() / 1e9
        e["sim_time_s"].append(st)
        e["values"].append(np.array(batch.column("Scalars:scalars").to_pylist(), dtype=np.float64))
    res = {}
    for entity, e in out.items():
        tick = np.concatenate(e["tick"])
        order = np.argsort(tick, kind="stable")
        res[entity] = {
            "tick": tick[order],
            "sim_time_s": np.concatenate(e["sim_time_s"])[order],
            "values": np.concatenate(e["values"])[order],
        }
    return res
