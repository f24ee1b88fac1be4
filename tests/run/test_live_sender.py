"""The live sender of a real-time run (rig/run/live_sender.py): the finished rows it sends — one batch per wake-up
while the loop runs, the oldest dropped and counted beyond its lag, every row up to the run's last at the end — the
viewer it notes going away and coming back, the events it flushes, and the process: ready, failed at its start, or
finished with its report. The recording is replaced where what is sent is the subject."""

from __future__ import annotations

import queue
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import shared_buffers

from rig.record.schema import Event
from rig.run import live_sender
from rig.run.buffers import Buffers
from rig.run.layout import SignalLayout
from rig.run.live_sender import TIMING_SERIES, LiveSender
from rig.run.telemetry import Mode, TelemetryReport


class Rec:
    """A recording that remembers its flushes."""

    def __init__(self):
        self.flushes = 0

    def flush(self, timeout_sec):
        self.flushes += 1


def _stream(tmp_path, n_ticks: int, finished: int, **cfg):
    layout = SignalLayout(period_s=1e-3, refs=np.zeros((n_ticks, 4)), dist_x_m=np.zeros(n_ticks), diagnostic_names=())
    buf = Buffers.allocate(layout)
    buf.tick[:finished] = np.arange(finished)
    buf.work_ns[:finished] = 1000  # a row is finished once its work is non-zero
    cfg = {"max_lag_s": 1.0, "interval_s": 0.0, "rrd": str(tmp_path / "run.rrd"), **cfg}
    s = live_sender._Stream(cfg, buf, layout, TelemetryReport("save", live=True))
    s.rec = Rec()
    return s


@pytest.fixture
def sent(monkeypatch):
    """send_rows replaced: what each batch sent (its first row and its ticks), and the wake-ups between batches;
    ``sent.after`` runs after each batch (e.g. to end the run)."""
    log = SimpleNamespace(batches=[], events=[], after=lambda: None)

    def send_rows(rec, cols, timing, groups, period_s, row0):
        log.batches.append((row0, cols["tick"].tolist()))
        log.events.append(("send", row0))
        assert set(timing) >= {"late_us", "work_us"}
        log.after()
        return 10 * len(cols["tick"])

    monkeypatch.setattr(live_sender, "send_rows", send_rows)
    monkeypatch.setattr(
        live_sender,
        "time",
        SimpleNamespace(
            sleep=lambda s: log.events.append(("sleep",)), monotonic=time.monotonic, perf_counter=time.perf_counter
        ),
    )
    return log


def test_the_entities_cover_the_layouts_columns_and_the_loops_timing(tmp_path):
    s = _stream(tmp_path, 10, 0)
    columns = {c for _, _, cols, _ in s.groups for c in cols}
    assert set(TIMING_SERIES) <= columns and {"y_x_m", "u_v", "s1_mm"} <= columns


def test_at_the_end_every_row_up_to_the_runs_last_is_sent_in_batches(tmp_path, sent, monkeypatch):
    monkeypatch.setattr(live_sender, "BATCH_ROWS", 5)
    s = _stream(tmp_path, 20, 12)
    stop = threading.Event()
    stop.set()
    s.follow(stop, SimpleNamespace(value=12))
    assert sent.batches == [(0, [0, 1, 2, 3, 4]), (5, [5, 6, 7, 8, 9]), (10, [10, 11])]
    r = s.report
    assert (r.rows_sent, r.rows_dropped, r.batches, r.samples_sent) == (12, 0, 3, 120) and s.sent == 12


def test_while_the_loop_runs_one_batch_is_sent_per_wake_up(tmp_path, sent, monkeypatch):
    monkeypatch.setattr(live_sender, "BATCH_ROWS", 5)
    s = _stream(tmp_path, 20, 12)
    stop = threading.Event()
    sent.after = lambda: len(sent.batches) == 3 and stop.set()  # the run ends after the third batch
    s.follow(stop, SimpleNamespace(value=12))
    assert sent.events == [("send", 0), ("sleep",), ("send", 5), ("sleep",), ("send", 10), ("sleep",)]
    assert s.report.rows_sent == 12 and s.report.rows_dropped == 0


def test_a_sender_behind_by_more_than_its_lag_drops_the_oldest_rows_and_counts_them(tmp_path, sent):
    s = _stream(tmp_path, 200, 100, max_lag_s=0.01)  # 10 rows of lag at 1 ms
    stop = threading.Event()
    sent.after = stop.set
    s.follow(stop, SimpleNamespace(value=100))
    assert sent.batches == [(90, list(range(90, 100)))]  # the newest rows: a live view shows now, not the past
    assert (s.report.rows_dropped, s.report.rows_sent) == (90, 10)  # every row sent or counted


def test_rows_the_loop_has_not_finished_are_not_sent_while_it_runs(tmp_path, sent):
    s = _stream(tmp_path, 20, 4)
    stop = threading.Event()
    sent.after = stop.set
    s.follow(stop, SimpleNamespace(value=4))
    assert sent.batches == [(0, [0, 1, 2, 3])]


def test_a_viewer_going_away_and_coming_back_is_noted_once_a_second_at_most(tmp_path, monkeypatch):
    s = _stream(tmp_path, 10, 0)
    s.address, s.reachable, s.sent = "rerun+http://127.0.0.1:9/proxy", True, 40
    answers = iter([False, True])
    monkeypatch.setattr(live_sender, "viewer_reachable", lambda url: next(answers))
    s.last_probe_s = time.monotonic() - 2
    s._probe_viewer()
    s._probe_viewer()  # within the second: not asked again
    s.sent, s.last_probe_s = 75, time.monotonic() - 2
    s._probe_viewer()
    assert s.report.notes == [
        "viewer at rerun+http://127.0.0.1:9/proxy went away at row 40",
        "viewer at rerun+http://127.0.0.1:9/proxy came back at row 75",
    ]
    s.address = None  # no viewer (save): never probed
    s.last_probe_s = time.monotonic() - 2
    s._probe_viewer()
    assert len(s.report.notes) == 2


def test_opening_notes_what_the_recording_said_primes_every_entity_and_asks_for_the_viewer(tmp_path, monkeypatch):
    s = _stream(tmp_path, 10, 0, recording_id="r1", mode="connect", url="rerun+http://127.0.0.1:9876/proxy")
    rec, primed = Rec(), []

    def open_recording(recording_id, rrd, mode, announce, notes):
        assert (recording_id, rrd.name, mode) == ("r1", "run.rrd", Mode("connect", "rerun+http://127.0.0.1:9876/proxy"))
        announce("rerun: connecting")
        return rec, mode.url

    monkeypatch.setattr(live_sender, "open_recording", open_recording)
    monkeypatch.setattr(live_sender, "prime_recording", lambda r, groups: primed.append((r, groups)))
    monkeypatch.setattr(live_sender, "viewer_reachable", lambda url: url is not None)
    ready = queue.Queue()
    s.open(ready)
    assert ready.get_nowait() == ("note", "rerun: connecting")
    assert primed == [(rec, s.groups)] and rec.flushes == 1  # primed and flushed before the first row
    assert s.report.viewer == "rerun+http://127.0.0.1:9876/proxy" and s.reachable is True


def test_closing_sends_the_supervisors_events_in_order_and_flushes_into_the_file(tmp_path, monkeypatch):
    s = _stream(tmp_path, 10, 0)
    got = []
    monkeypatch.setattr(live_sender, "send_events", lambda rec, events: got.extend(events))
    events = queue.Queue()
    for state in ("armed", "running", "safe-stop"):
        events.put(Event(state=state, message=state, t_s=None))
    s.close(events)
    assert [e.state for e in got] == ["armed", "running", "safe-stop"] and events.empty()
    assert s.rec.flushes == 1 and s.report.rrd == "run.rrd"


@pytest.mark.system
def test_a_sender_that_fails_at_its_start_says_so_and_reports(tmp_path):
    with shared_buffers() as (buf, layout):
        sender = LiveSender(tmp_path / "run.rrd", Mode("save"), "r", buf, layout, debug_fail=True)
        assert sender.start(timeout_s=120) is False
        assert sender.notes == [
            "telemetry sender failed to start: RuntimeError('debug_fail: the sender was told to fail at start')"
        ]
        report = sender.finish(0, timeout_s=60)
    assert report["notes"][0] == "sender failed: RuntimeError: debug_fail: the sender was told to fail at start"
    assert not sender.proc.is_alive()


@pytest.mark.system
def test_a_sender_sends_every_finished_row_into_the_file_and_reports(tmp_path):
    with shared_buffers(n_ticks=10) as (buf, layout):
        sender = LiveSender(tmp_path / "run.rrd", Mode("save"), "r", buf, layout, interval_s=0.005)
        notes = []
        assert sender.start(timeout_s=120, announce=notes.append), sender.notes
        sender.event(Event(state="running", message="loop started", t_s=0.0))
        buf.tick[:10] = np.arange(10)
        buf.work_ns[:10] = 1000
        report = sender.finish(10, timeout_s=120)
    assert report is not None and not sender.proc.is_alive()
    assert (report["mode"], report["live"], report["rrd"]) == ("save", True, "run.rrd")
    assert report["rows_sent"] == 10 and report["rows_dropped"] == 0 and report["samples_sent"] > 0
    assert (tmp_path / "run.rrd").stat().st_size > 0
