"""The Dask cluster: an embedded LocalCluster on 127.0.0.1, or an existing scheduler."""

from __future__ import annotations

import contextlib
import gc
import json
import logging
import os
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from rig.batch.campaign.worker import kernel_report
from rig.core.errors import Aborted, InputError, RigError
from rig.run.interrupts import Held, held


@dataclass
class ClusterInfo:
    kind: str  # "local" or "scheduler"
    address: str
    dashboard: Optional[str]
    workers: int


#: the schemes of a Dask scheduler address (distributed.comm); an address without one is tcp://
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def scheduler_address(scheduler: Optional[str], scheduler_file: Optional[Path], connect_timeout_s: float) -> str:
    """The address of the scheduler named by ``--scheduler`` or in ``--scheduler-file`` (the JSON that ``dask
    scheduler --scheduler-file`` writes), checked before anything is written: its form, and that something accepts
    a connection there (refused: at once; no answer: after ``connect_timeout_s``). Raises InputError (one line)."""
    if scheduler_file is not None:
        what = f"--scheduler-file {scheduler_file}"
        address = _address_in_file(Path(scheduler_file), what)
    else:
        assert scheduler is not None
        what, address = f"--scheduler {scheduler}", scheduler.strip()
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    host, _, port_text = rest.rpartition(":")
    host = host.strip("[]")
    if scheme not in SCHEDULER_SCHEMES or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise InputError(f"{what}: expected a Dask scheduler address such as tcp://HOST:8786, got {address!r}"[:300])
    try:
        with socket.create_connection((host, int(port_text)), timeout=connect_timeout_s):
            pass
    except OSError as e:
        raise InputError(f"{what}: no Dask scheduler answers at {address} ({e.strerror or e})") from None
    return f"{scheme}://{rest}"


def _address_in_file(path: Path, what: str) -> str:
    if not path.is_file():
        raise InputError(f"{what}: no such file")
    try:
        data = json.loads(path.read_text(encoding="utf-8")[: 1 << 20])
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"{what}: not a Dask scheduler file ({type(e).__name__}: {e})"[:300]) from None
    address = data.get("address") if isinstance(data, dict) else None
    if not isinstance(address, str) or not address.strip():
        raise InputError(f"{what}: not a Dask scheduler file (no address; `dask scheduler --scheduler-file` writes it)")
    return address.strip()


#: asyncio too: a comm future that distributed's scheduler leaves unretrieved when an interrupt closes it is logged
#: "Future exception was never retrieved" with its traceback (CommClosedError) when it is collected
_NOISY = ("distributed", "tornado", "asyncio")


def quiet_distributed() -> dict[str, int]:
    """Silence distributed's (and tornado's) loggers in this process; returns their levels, for
    :func:`restore_logging` once the cluster is closed."""
    levels = {name: logging.getLogger(name).level for name in _NOISY}
    for name in _NOISY:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    return levels


def settle_teardown(levels: dict[str, int]) -> None:
    """After an interrupted cluster's teardown: what it left unretrieved is collected while its loggers are still
    quiet (collected later, at the interpreter's exit, it printed a traceback after the command's last line), then
    the loggers are as they were."""
    gc.collect()
    restore_logging(levels)


def restore_logging(levels: dict[str, int]) -> None:
    for name, level in levels.items():
        logging.getLogger(name).setLevel(level)


#: the warning multiprocessing's resource tracker prints when it unlinks the semaphores of a process that was killed
_TRACKER_WARNING = "ignore::UserWarning:multiprocessing.resource_tracker"


def quiet_resource_tracker() -> None:
    """Start multiprocessing's resource tracker (the embedded cluster's worker processes share it) with its leak
    warning off. After kill -9 of the campaign, the tracker still unlinks the semaphores of the workers' queues and
    locks — nothing stays in /dev/shm — but says "There appear to be 12 leaked semaphore objects" on the way, and that
    is the only trace a killed campaign would leave on the terminal. The filter reaches the tracker through its
    environment (it is a fresh interpreter); the variable is put back at once."""
    from multiprocessing import resource_tracker

    old = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join(w for w in (old, _TRACKER_WARNING) if w)
    try:
        resource_tracker.ensure_running()
    finally:
        if old is None:
            del os.environ["PYTHONWARNINGS"]
        else:
            os.environ["PYTHONWARNINGS"] = old


@contextlib.contextmanager
def open_client(
    workers: Optional[int] = None,
    scheduler: Optional[str] = None,
    scheduler_file: Optional[Path] = None,
    connect_timeout_s: float = 10.0,
    wait_workers_s: float = 10.0,
) -> Iterator[tuple[Any, ClusterInfo]]:
    """A Dask client: an embedded LocalCluster (processes, one thread each, ``workers`` of them, default one per
    core; scheduler, workers and dashboard on 127.0.0.1) or the scheduler at ``scheduler`` / in
    ``scheduler_file``. Raises :class:`InputError` when the scheduler cannot be reached or has no worker."""
    from distributed import Client, LocalCluster

    cluster = None
    starting = Held()
    if scheduler or scheduler_file:
        what = f"--scheduler {scheduler}" if scheduler else f"--scheduler-file {scheduler_file}"
        # checked first (form and a connection): a Client made on a bad address stalls 20 s and then its __del__
        # prints a traceback
        address = scheduler_address(scheduler, scheduler_file, connect_timeout_s)
        try:
            client = Client(address=address, timeout=f"{connect_timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"{what}: cannot connect to a Dask scheduler: {e}") from None
        try:
            client.wait_for_workers(1, timeout=wait_workers_s)
        except (TimeoutError, OSError):
            client.close()
            raise InputError(f"{what}: the scheduler has no worker after {wait_workers_s:g} s") from None
        assert client.scheduler is not None, "a Client that connected has its scheduler's RPC"
        info = ClusterInfo("scheduler", str(client.scheduler.address), client.dashboard_link, 0)
    else:
        n = workers or os.cpu_count() or 1
        quiet_resource_tracker()
        # a signal while the cluster starts is noted and acted on once it is up: raised half-way through its start
        # it left a cluster nothing could close, and distributed's teardown printed "AssertionError: Status.init"
        with held() as starting:
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                # CRITICAL, not ERROR: what the embedded cluster logs at ERROR is its own teardown racing an interrupt
                # (a worker's heartbeat to a closing scheduler, a broadcast to a closing worker); a run's failure
                # comes back as its ERROR row and a lost worker as the lost rows, each with its reason
                silence_logs=logging.CRITICAL,
            )
            client = Client(cluster, set_as_default=False)
        info = ClusterInfo("local", str(cluster.scheduler_address), client.dashboard_link, n)
    levels: dict[str, int] = {}
    try:
        starting.raise_first()
        info.workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        yield client, info
    except BaseException:
        # an interrupt (or an error) tears down comms in flight: what distributed then logs of them (a broadcast to a
        # closing worker, a gather cancelled) is noise beside the one line the rig prints of the cause
        levels = quiet_distributed()
        raise
    finally:
        with held() as closing:  # a Ctrl-C must not cut the teardown short (workers left, the same traceback)
            with contextlib.suppress(Exception):
                client.close(timeout=10)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=10)
        if levels:  # the teardown is over: the process logs as it did (a later campaign in it, a test)
            settle_teardown(levels)
        # acted on once the cluster is closed: a SIGTERM while a finished campaign closed it was noted and dropped,
        # and the campaign exited 1 with a summary that said it was not interrupted (signal_harness, seed 28)
        closing.raise_first()


def prepare_workers(
    client: Any, controllers: list[str], backends: list[str], local: bool = False
) -> list[dict[str, Any]]:
    """Register :class:`KernelsFromCache` (every worker, now and as it joins; and :class:`IgnoreInterrupt` on the
    embedded cluster's) and return what loading the kernels took on each worker."""
    from rig.batch.campaign.plugins import IgnoreInterrupt, KernelsFromCache

    try:
        if local:
            client.register_plugin(IgnoreInterrupt(), name=IgnoreInterrupt.name)
        client.register_plugin(KernelsFromCache(controllers, backends), name=KernelsFromCache.name)
        reports = client.run(kernel_report)
    except Aborted:  # Ctrl-C or SIGTERM while the workers load: an interrupt, not a worker that cannot run the rig
        raise
    except Exception as e:  # noqa: BLE001 - e.g. a worker without the rig installed
        raise RigError(f"the Dask workers cannot run the rig: {type(e).__name__}: {e}") from None
    return [{"worker": w, **r} for w, r in sorted(reports.items())]


def describe_workers(reports: list[dict[str, Any]]) -> str:
    compiled = sum(r.get("compiled", 0) for r in reports)
    loaded = max((r.get("loaded", 0) for r in reports), default=0)
    slowest = max((r.get("warm_up_s", 0.0) for r in reports), default=0.0)
    errs = [e for r in reports for e in r.get("errors", [])]
    if compiled:
        how = f"{compiled} kernel compilations (cold numba cache; it is warm from now on)"
    else:
        how = f"kernels from the numba cache, none compiled ({loaded} loaded)"
    return f"{len(reports)} workers warmed up in ≤ {slowest:.2f} s: {how}" + (
        f"; warm-up errors: {'; '.join(errs)}" if errs else ""
    )


#: what the embedded LocalCluster costs before its first run here (s, wall: start, workers' imports and kernels,
#: teardown; 3.4 s measured on a 2-vCPU VM), and what a run costs in one process: a tick of the per-run path on the
#: compiled loop (3.2 µs baseline, 4.1 µs ARNNC: rig bench --campaign-cpu, the same VM) and a run's own plan,
#: metrics and record (~30 ms)
CLUSTER_START_S = 3.5
TICK_COST_S = 4.5e-6
RUN_COST_S = 0.03


def _compiled_lockstep(task: dict[str, Any]) -> bool:
    """Whether a task's run is a lockstep sim run of a built-in controller, the run whose cost the estimate knows
    (the compiled loop's): a real-time run, a CAN or plug-in backend or controller, a station or --loop python
    costs what it costs, and such a batch keeps its cluster."""
    from rig.controllers import BUILTIN

    ro = task.get("run_options") or {}
    if ro.get("realtime") or ro.get("station") or ro.get("backend_options") or ro.get("loop_engine") == "python":
        return False
    backend = ro.get("backend") or ((task.get("data") or {}).get("backend") or {}).get("name") or "sim"
    return backend == "sim" and task.get("controller") in BUILTIN


def in_process_note(tasks: list[dict[str, Any]], workers: Optional[int], scheduler: Any, cores: int) -> str | None:
    """Why ``tasks`` run one after another in this process (one line), or None when they go to Dask.

    Unless a cluster is asked for (``--workers``, ``--scheduler``), a batch smaller than what an embedded cluster
    pays for itself with runs here: one of ``cores`` workers saves ``1 − 1/cores`` of the runs' time, against its
    :data:`CLUSTER_START_S`. Each task's ``ticks`` is its run's length (0 when unknown); only a batch of lockstep
    sim runs of built-in controllers (:func:`_compiled_lockstep`) is estimated at all."""
    if workers is not None or scheduler or cores < 1 or not all(_compiled_lockstep(t) for t in tasks):
        return None
    est_s = sum(int(t.get("ticks") or 0) * TICK_COST_S + RUN_COST_S for t in tasks)
    pays_s = CLUSTER_START_S * cores / (cores - 1) if cores > 1 else float("inf")
    if est_s >= pays_s:
        return None
    above = f"above ~{pays_s:.0f} s of runs" if cores > 1 else "never, on one core"
    return (
        f"{len(tasks)} run{'s' if len(tasks) != 1 else ''}, about {est_s:.1f} s of work: in this process (a "
        f"LocalCluster of {cores} workers pays for its ~{CLUSTER_START_S:g} s start {above}; --workers N for one)"
    )
