"""rig run --serve (rig/run/rest.py): it listens on loopback only and ends on the first SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest
from helpers import (
    ONE_S_SETS,
    rig_popen,
)

# ---------------------------------------------------------------------------------------------------------------
# 5. servers: local, and gone with the run


def _listeners(pid: int) -> list[str]:
    """Listening TCP sockets of a process: "ip:port" from /proc/net/tcp*, matched by socket inode."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:  # LISTEN
                ip, port = f[1].split(":")
                out.append(f"{ip}:{int(port, 16)}")
    return out


@pytest.mark.system(serial=True)
def test_serve_listens_on_loopback_only_and_ends_on_the_first_sigterm(short_file, tmp_path):
    p = rig_popen(
        "run",
        str(short_file),
        *ONE_S_SETS,
        "--rerun",
        "serve",
        "--out",
        str(tmp_path / "r"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        for line in p.stderr:
            if "still serving" in line:
                break
        listening = _listeners(p.pid)
        assert listening and all(x.startswith(("0100007F:", "00000000000000000000000001000000:")) for x in listening), (
            listening
        )
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0  # the run passed; the signal only ended the serving
