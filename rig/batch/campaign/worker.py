"""On a Dask worker: the numba kernels loaded from the cache when it starts, one point run, one flat row returned."""

from __future__ import annotations

import os
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Optional

from rig import __version__
from rig.batch.jobs import execute, flat_row, task_row
from rig.controllers import controller_class
from rig.drivers import backend_class
from rig.profile.load import profile_from_data
from rig.record import files as records
from rig.record.schema import Outcome

_WORKER_RUNS = 0
#: what :func:`load_kernels` did in this process (empty until it ran)
_KERNELS_LOADED: dict[str, Any] = {}


_DISPATCHERS: tuple[int, list[Any]] = (-1, [])


def _dispatchers() -> list[Any]:
    """The numba dispatchers of the rig's modules and of plugin modules (outside the standard library and
    site-packages), found again only when a module was imported since (the scan takes milliseconds)."""
    global _DISPATCHERS
    if _DISPATCHERS[0] == len(sys.modules):
        return _DISPATCHERS[1]
    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:  # numba missing: nothing compiles
        return []
    import sysconfig

    skip = tuple(p for p in {sysconfig.get_paths().get(k) for k in ("stdlib", "platstdlib", "purelib", "platlib")} if p)
    seen: dict[int, Any] = {}
    for name, mod in list(sys.modules.items()):
        if mod is None:
            continue
        if not name.startswith("rig"):
            f = getattr(mod, "__file__", None)
            if not f or f.startswith(skip) or "site-packages" in f:
                continue
        for v in list(vars(mod).values()):
            if isinstance(v, CPUDispatcher):
                seen[id(v)] = v
    _DISPATCHERS = (len(sys.modules), list(seen.values()))
    return _DISPATCHERS[1]


def kernel_counts() -> tuple[int, int]:
    """(kernels loaded from the numba cache, kernels compiled) in this process so far."""
    hits = misses = 0
    for d in _dispatchers():
        hits += sum(d.stats.cache_hits.values())
        misses += sum(d.stats.cache_misses.values())
    return hits, misses


def load_kernels(controllers: list[str], backends: list[str]) -> dict[str, Any]:
    """Load (or compile, on a cold cache) the numba kernels of these controllers and backends in this process, once
    (their classes' ``warm_up``); returns what it took. Runs on every worker as it starts
    (:class:`KernelsFromCache`), so no run pays for it."""
    t0 = time.perf_counter()
    h0, m0 = kernel_counts()
    errors = []
    for c in controllers:
        try:
            controller_class(c).warm_up()
        except Exception as e:  # noqa: BLE001 - a run of it will report the same as an ERROR row
            errors.append(f"{c}: {type(e).__name__}: {e}")
    for b in backends:
        try:
            backend_class(b).warm_up()
        except Exception as e:  # noqa: BLE001
            errors.append(f"{b}: {type(e).__name__}: {e}")
    if "sim" in backends:  # the compiled lockstep loop the sim's runs take
        from rig.run.compiled import warm_up_once

        warm_up_once()
    h1, m1 = kernel_counts()
    _KERNELS_LOADED.update(
        {
            "warm_up_s": time.perf_counter() - t0,
            "loaded": h1 - h0,
            "compiled": m1 - m0,
            "errors": errors,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "rig": __version__,
        }
    )
    return dict(_KERNELS_LOADED)


def kernel_report() -> dict[str, Any]:
    """What :func:`load_kernels` did in this worker (empty if it has not run)."""
    return dict(_KERNELS_LOADED)


def _worker_name() -> str:
    if "distributed" not in sys.modules:  # a batch in this process: no Dask worker (and no import of distributed)
        return f"{socket.gethostname()}:{os.getpid()}"
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Run one point of a campaign (on a Dask worker or in-process) and return its flat row; never raises.

    The row: key, point, profile, the swept values, controller, seed, outcome and reason, every metric of the
    record, ticks, missed ticks, speed factor, wall time (s), the worker, its nth run, and the kernels compiled
    during the run (0 when the numba cache is warm and :func:`load_kernels` ran). Anything that raises becomes an
    ERROR row with its reason; ``keep`` metrics runs in a temporary directory removed afterwards.
    """
    global _WORKER_RUNS
    _WORKER_RUNS += 1
    t0 = time.perf_counter()
    row = task_row(task)
    row.update({"outcome": Outcome.ERROR, "reason": "", "worker": _worker_name(), "worker_seq": _WORKER_RUNS})
    keep = task.get("keep", "metrics")
    tmp: Optional[str] = None
    try:
        _, compiled_before = kernel_counts()
        if keep == "metrics":
            tmp = tempfile.mkdtemp(prefix="rig-campaign-")
            out = Path(tmp) / "run"
        else:
            out = Path(task["run_dir"])
        ran = execute(
            lambda: profile_from_data(task["data"], task["source"], task.get("sha256", ""), tuple(task["overrides"])),
            task["controller"], task["seed"], out, rerun="save" if keep == "all" else "off",
            announce=lambda m: None, not_started="interrupted",
            # keep metrics: the signals are never read, so they are neither encoded nor written
            run_options={**(task.get("run_options") or {}), "keep_signals": keep != "metrics"},
        )  # fmt: skip
        flat_row(row, ran)
        if ran.started:
            row["jit_compiles"] = kernel_counts()[1] - compiled_before
            if keep != "metrics":
                row["run_dir"] = str(out)
    except Exception as e:  # noqa: BLE001 - no run directory: one point must not stop the campaign
        row["outcome"], row["reason"] = Outcome.ERROR, f"{type(e).__name__}: {e}"
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    row["wall_s"] = time.perf_counter() - t0
    row["finished_utc"] = records.utc_now()
    return row
