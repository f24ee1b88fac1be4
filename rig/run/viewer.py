"""Viewers and servers: ``rig view``, serving until Ctrl-C, and reading a ``run.rrd`` back."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import numpy as np

from rig.core.errors import InputError
from rig.run.telemetry import RRD_FILE, is_serving, stop_serving, viewer_command


def hold_open(announce=print) -> None:
    """For ``--rerun serve``: keep serving the finished recording until the first Ctrl-C or SIGTERM, then stop."""
    if not is_serving():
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
    """The command that opens the recordings of ``run_dirs`` in one viewer, its server bound to 127.0.0.1; raises
    InputError if one is missing."""
    files = []
    for d in run_dirs:
        p = Path(d)
        rrd = p if p.suffix == ".rrd" else p / RRD_FILE
        if not rrd.is_file():
            raise InputError(f"{d}: no {RRD_FILE} (was the run made with --rerun off?)")
        files.append(str(rrd))
    return viewer_command(*files)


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
