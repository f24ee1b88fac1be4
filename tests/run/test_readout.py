"""The live readout process (rig/run/readout.py): it ends when the rig dies."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from helpers import running

ORPHAN = """
import os, sys
import numpy as np
from rig.run.buffers import Buffers
from rig.run.layout import SignalLayout
from rig.run.readout import Readout
if __name__ == "__main__":
    layout = SignalLayout(period_s=1e-3, refs=np.zeros((100, 4)), dist_x_m=np.zeros(100), diagnostic_names=(),
                          truth_names=(), load=None)
    buf = Buffers.allocate(layout, shared=True)
    r = Readout.start(buf, layout, path=os.devnull, tty=False, wait=True, timeout_s=240)
    open(sys.argv[1], "w").write(str(r.proc.pid))
    os._exit(9)  # as kill -9 of the rig: nothing of its own is cleaned up
"""


@pytest.mark.system(serial=True)
def test_the_readout_process_ends_when_the_rig_dies(tmp_path):
    script = tmp_path / "rig_dies.py"
    script.write_text(ORPHAN)
    # no pipes: an orphan holding them would keep the test waiting instead of failing it
    subprocess.run([sys.executable, script, tmp_path / "pid"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   timeout=300)  # fmt: skip
    pid = int((tmp_path / "pid").read_text())
    end = time.monotonic() + 60
    while running(pid) and time.monotonic() < end:  # the kernel's SIGTERM (PR_SET_PDEATHSIG)
        time.sleep(0.05)
    alive = running(pid)
    if alive:
        import os
        import signal

        os.kill(pid, signal.SIGKILL)
    # it hung for ever: its SIGTERM handler set an Event that waited for the handler's own thread to wake
    assert not alive, "the readout process outlived the rig"
