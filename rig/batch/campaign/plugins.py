"""The Dask worker plugins of a campaign's embedded or outside cluster: kernels loaded before a worker's first run,
and Ctrl-C left to the campaign. A module of their own, imported where a cluster starts: distributed is imported
by nothing a batch run in one process needs."""

from __future__ import annotations

from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from rig.batch.campaign.worker import load_kernels


class KernelsFromCache(WorkerPlugin):
    """A Dask worker plugin: :func:`load_kernels` on every worker when it starts or joins, before its first run."""

    name = "rig-load-kernels"

    def __init__(self, controllers: list[str], backends: list[str]) -> None:
        self.controllers = list(controllers)
        self.backends = list(backends)

    def setup(self, worker: Any) -> None:
        load_kernels(self.controllers, self.backends)


class IgnoreInterrupt(WorkerPlugin):
    """The embedded cluster's workers ignore SIGINT: Ctrl-C at the terminal reaches the whole process group, and the
    campaign (not each worker) decides what stops; it cancels the queue and closes the cluster itself."""

    name = "rig-ignore-sigint"

    def setup(self, worker: Any) -> None:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
