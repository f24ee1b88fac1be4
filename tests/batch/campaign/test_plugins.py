"""The campaign's Dask worker plugins (rig/batch/campaign/plugins.py): kernels loaded at a worker's start, Ctrl-C left
to the campaign."""

from __future__ import annotations

import pickle
import signal

from rig.batch.campaign import plugins


def test_kernels_from_cache_loads_the_named_kernels_on_setup(monkeypatch):
    seen = []
    monkeypatch.setattr(plugins, "load_kernels", lambda c, b: seen.append((c, b)))
    p = pickle.loads(pickle.dumps(plugins.KernelsFromCache(["arnnc"], ["sim"])))  # as Dask ships it to a worker
    p.setup(worker=None)
    assert seen == [(["arnnc"], ["sim"])] and p.name == "rig-load-kernels"


def test_ignore_interrupt_leaves_ctrl_c_to_the_campaign():
    before = signal.getsignal(signal.SIGINT)
    try:
        plugins.IgnoreInterrupt().setup(worker=None)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
