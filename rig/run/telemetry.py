"""Rerun telemetry: every signal of every tick to a live viewer and to ``run.rrd``, never from inside a tick.

The loop writes its rows into preallocated buffers and nothing else. Under ``--realtime`` those buffers live in
shared memory and a separate process (:mod:`rig.run.live_sender`) reads finished rows every ~25 ms and sends them with
``send_columns`` — no Rerun call, encoding or file write in the control process, so no GIL contention with the
1 kHz loop. If the sender falls more than ``max_lag_s`` behind it drops the oldest unsent rows and counts them; it
never queues without bound. A lockstep run produces rows far faster than any viewer shows them, so its recording is
sent in a few large batches right after the loop ends, in-process. Either way ``run.rrd`` is written; a viewer
that is absent, refuses the connection or goes away does not stop, slow or fail the run — the record says so.

rerun (and its blueprint module) is imported inside the functions that use it, not at the top: it costs ~0.3 s that
``rig validate``, ``rig list`` and ``--help`` need not pay.

Modes (``--rerun``): ``off``; ``save`` (the default: ``run.rrd``); ``spawn`` (a local viewer bound to 127.0.0.1, and
save);
``connect[=URL]`` (stream to a running viewer over gRPC, and save); ``serve[=IP]`` (a gRPC server on 127.0.0.1, or
on the address given, that viewers connect to; and save); ``serve-web[=IP]`` (the same plus rerun's web viewer, which
rerun-sdk 0.41 always binds to every interface: an explicit choice, announced).
"""

from __future__ import annotations

import ipaddress
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np

from rig.core.errors import InputError
from rig.core.suggest import did_you_mean
from rig.record.schema import Event

# rerun-sdk's Rust side logs to stderr on its own, in colour, past the rig's one line: on a full disk its file sink
# says "Dropping data in MemorySink" beside the rig's own report of the failed write. Its sink messages are kept to
# errors unless the user sets RUST_LOG; read when rerun is first imported (lazily, below), inherited by children.
os.environ.setdefault("RUST_LOG", "warn,re_sdk::log_sink=error")

RRD_FILE = "run.rrd"
APP_ID = "rig"
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
#: where a viewer the rig starts (--rerun spawn, rig view) listens: loopback only, and rerun's usual port
VIEWER_BIND_IP = "127.0.0.1"
VIEWER_PORT = 9876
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
# recordings (and live senders) kept open after their run so that `serve` goes on serving until the user stops it
_SERVING: list[Any] = []


def keep_serving(stream: Any) -> None:
    """Keep ``stream`` (a recording or a live sender, anything with ``disconnect()``) open after its run, until
    :func:`stop_serving` (``rig.run.viewer.hold_open``)."""
    _SERVING.append(stream)


def is_serving() -> bool:
    """Whether a finished run left a server open."""
    return bool(_SERVING)


def stop_serving() -> None:
    """End every server a ``serve`` run left open (idempotent)."""
    while _SERVING:
        _SERVING.pop().disconnect()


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
                + did_you_mean(name, MODES)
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
    used: set[str] = set()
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


def open_recording(recording_id: str, rrd: Path, mode: Mode, announce, notes: list[str]):
    """A recording stream with the sinks of ``mode``; returns (stream, viewer address or None).

    A viewer that refuses the connection at the start gets no gRPC sink (its client would block the end of the run
    for 5 s trying): the run records to the file only, and ``notes`` says so.
    """
    import rerun as rr

    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    sinks: list[rr.sinks.LogSinkLike] = [rr.FileSink(str(rrd))]
    address = None
    if mode.name == "connect":
        address = mode.url
        if viewer_reachable(address, timeout_s=0.5) is False:
            notes.append(f"viewer at {address} refused the connection; recording to {rrd.name} only")
        else:
            sinks.append(rr.GrpcSink(mode.url))
    elif mode.name == "spawn":
        address = spawn_viewer()
        if address is None:
            notes.append(f"the viewer did not start listening (no display?); recording to {rrd.name} only")
        else:
            sinks.append(rr.GrpcSink(address))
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


def viewer_command(*args: str) -> list[str]:
    """The command that starts a Rerun viewer (``python -m rerun``) bound to loopback, with ``args`` (files, a
    port): rerun's own default is every interface (``--bind 0.0.0.0``)."""
    return [sys.executable, "-m", "rerun", "--bind", VIEWER_BIND_IP, *args]


def spawn_viewer(port: int = VIEWER_PORT, timeout_s: float = 10.0) -> str | None:
    """A local viewer listening on 127.0.0.1:``port`` — one already there, or one started now, detached as
    ``rr.spawn`` starts it (it outlives the run) but bound to loopback: ``rr.spawn`` takes no bind address and its
    viewer listens on every interface. Returns the viewer's URL, or None if none listened within ``timeout_s``."""
    url = f"rerun+http://{VIEWER_BIND_IP}:{port}/proxy"
    if viewer_reachable(url):
        return url
    subprocess.Popen(
        viewer_command("--port", str(port)),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # detached: a Ctrl-C to the rig does not close the viewer someone is looking at
        env={**os.environ, "RERUN_APP_ONLY": "true"},  # what rr.spawn tells its viewer: an app, no analytics prompt
    )
    deadline = time.monotonic() + timeout_s
    while not viewer_reachable(url):
        if time.monotonic() > deadline:
            return None
        time.sleep(0.05)
    return url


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


def prime_recording(rec, groups) -> None:
    """Send each entity's series names once, static, before the first rows: the first send of an entity costs
    7–20 ms, which a live sender must not spend while the loop runs."""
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


def send_events(rec, events: list[Event]) -> None:
    """The supervisor's events as text at their time (s) on the run's timeline; faults as errors."""
    import rerun as rr

    for ev in events:
        level = "ERROR" if ev.state == "fault" else "INFO"
        _at(rec, 0.0 if ev.t_s is None else float(ev.t_s))  # before the loop: at t = 0 (untimed rows would be static)
        rec.log(EVENTS_ENTITY, rr.TextLog(f"[{ev.state}] {ev.message}", level=level))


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
    rows: int,
    columns_fn,
    period_s: float,
    events: list[Event],
    announce,
    report: TelemetryReport | None = None,
) -> TelemetryReport:
    """Send a finished run's rows in large batches from this process (lockstep runs, and the fallback)."""
    report = report or TelemetryReport(mode.name)
    t0 = time.perf_counter()
    rec, address = open_recording(recording_id, rrd, mode, announce, report.notes)
    report.viewer = address
    groups = None
    for a in range(0, rows, BATCH_ROWS):
        b = min(rows, a + BATCH_ROWS)
        cols, timing = columns_fn(a, b)
        groups = groups or entity_groups(list(cols) + ["late_us", "work_us", "missed_ticks"])
        if a == 0:
            prime_recording(rec, groups)
        tb = time.perf_counter()
        report.samples_sent += send_rows(rec, cols, timing, groups, period_s, a)
        report.max_batch_ms = max(report.max_batch_ms, (time.perf_counter() - tb) * 1e3)
        report.batches += 1
        report.rows_sent = b
    send_events(rec, events)
    rec.flush(timeout_sec=10.0)
    if mode.serves:
        keep_serving(rec)  # the gRPC server and web viewer live as long as the stream
    else:
        rec.disconnect()
    report.rrd = rrd.name
    report.notes.append(f"sent after the loop in {time.perf_counter() - t0:.2f} s (lockstep)")
    return report
