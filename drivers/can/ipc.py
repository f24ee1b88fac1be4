"""``rig_ipc``: a python-can interface between two processes of this machine, for a DAQ emulator in a process of its
own (``emulator: process``, ``rig daq-emulator -i rig_ipc``).

python-can's ``virtual`` bus lives in one process, and a machine without ``AF_CAN`` (most containers and CI) has no
vcan; UDP multicast would leave the machine. This is a two-node bus over a Unix ``SOCK_SEQPACKET`` socket in
Linux's abstract namespace (no file, nothing on the network; gone with the processes): the first node on a channel
listens, the second connects, and each frame one sends the other receives, stamped with the wall-clock time it was
sent (as the virtual bus stamps it). A third node is refused in one line naming the channel. Registered as a
python-can interface by the package's ``can.interface`` entry point, so ``can.Bus(interface="rig_ipc",
channel="demo")`` opens it.
"""

from __future__ import annotations

import errno
import select
import socket
import struct
import time
from typing import Any

import can

#: timestamp (s, wall clock), arbitration id, flags, dlc; then the data
_HEAD = struct.Struct("<dIBB")
_EXTENDED, _ERROR, _REMOTE, _FD, _BRS = 1, 2, 4, 8, 16
_MAX_FRAME = _HEAD.size + 64
#: what a listening node sends a node it takes, and one it refuses (shorter than any frame)
_HELLO, _REFUSED = b"H", b"R"


def address(channel: str) -> bytes:
    """The abstract socket address of ``channel`` (a leading NUL: no file)."""
    return b"\0rig-can-ipc/" + channel.encode()


def encode(msg: can.Message, timestamp_s: float) -> bytes:
    flags = (
        (_EXTENDED if msg.is_extended_id else 0)
        | (_ERROR if msg.is_error_frame else 0)
        | (_REMOTE if msg.is_remote_frame else 0)
        | (_FD if msg.is_fd else 0)
        | (_BRS if msg.bitrate_switch else 0)
    )
    return _HEAD.pack(timestamp_s, msg.arbitration_id, flags, msg.dlc) + bytes(msg.data)


def decode(frame: bytes, channel: str) -> can.Message:
    """The message a frame of :func:`encode` carries; raises can.CanOperationError for a frame that is not one."""
    if len(frame) < _HEAD.size:
        raise can.CanOperationError(f"rig_ipc/{channel}: a frame of {len(frame)} bytes, expected at least {_HEAD.size}")
    ts, arb, flags, dlc = _HEAD.unpack_from(frame)
    return can.Message(
        timestamp=ts, arbitration_id=arb, is_extended_id=bool(flags & _EXTENDED), is_error_frame=bool(flags & _ERROR),
        is_remote_frame=bool(flags & _REMOTE), is_fd=bool(flags & _FD), bitrate_switch=bool(flags & _BRS), dlc=dlc,
        data=frame[_HEAD.size:], channel=channel, is_rx=True,
    )  # fmt: skip


class IpcBus(can.BusABC):
    """One node of a two-node bus on ``channel`` (a name of up to 100 characters). ``role``: ``"listen"`` (be the
    first node, else raise), ``"connect"`` (join a listening node, waiting up to ``connect_timeout_s`` for it), or
    None (listen if nobody does, else connect). Raises can.CanInitializationError naming the channel."""

    def __init__(
        self, channel: Any = None, role: str | None = None, connect_timeout_s: float = 5.0, **kwargs: Any
    ) -> None:
        if not isinstance(channel, str) or not channel or len(channel) > 100:
            raise can.CanInitializationError(f"rig_ipc: channel {channel!r}: expected a name of 1 to 100 characters")
        if role not in (None, "listen", "connect"):
            raise can.CanInitializationError(f"rig_ipc/{channel}: role {role!r}: expected listen, connect or none")
        self.channel_info = f"rig_ipc/{channel}"
        self._channel = channel
        self._listener: socket.socket | None = None
        self._peer: socket.socket | None = None
        self._greeted = True
        if role != "connect" and self._try_listen():
            pass
        elif role == "listen":
            raise can.CanInitializationError(f"rig_ipc/{channel}: another process already has this channel")
        else:
            self._connect(connect_timeout_s)
        super().__init__(channel=channel, **kwargs)

    def _try_listen(self) -> bool:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            s.bind(address(self._channel))
        except OSError as e:
            s.close()
            if e.errno == errno.EADDRINUSE:
                return False
            raise can.CanInitializationError(f"rig_ipc/{self._channel}: cannot listen: {e.strerror}") from e
        s.listen(1)
        self._listener = s
        return True

    def _connect(self, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while True:
            s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            try:
                s.connect(address(self._channel))
            except OSError as e:
                s.close()
                if e.errno not in (errno.ECONNREFUSED, errno.ENOENT) or time.monotonic() >= end:
                    raise can.CanInitializationError(
                        f"rig_ipc/{self._channel}: no node listens on this channel ({e.strerror}); start the other "
                        f"side first (rig daq-emulator -i rig_ipc -c {self._channel})"
                    ) from e
                time.sleep(0.01)  # the listening node is still starting: a deadline bounds the retries
                continue
            break
        self._peer = s
        self._greeted = False  # the listening node's hello comes once it has taken this node (when it next reads)

    def _accept(self, timeout_s: float | None) -> bool:
        """Take a node that connected (within ``timeout_s``) as the other one, or refuse it when there is one."""
        assert self._listener is not None
        ready, _, _ = select.select([self._listener], [], [], timeout_s)
        if not ready:
            return False
        peer, _ = self._listener.accept()
        if self._peer is not None:  # a third node
            try:
                peer.send(_REFUSED)
            finally:
                peer.close()
            return True
        peer.send(_HELLO)
        self._peer = peer
        return True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` to the other node; with none connected yet (a listening node), it is lost, as a frame on a
        bus with no other node is. Raises can.CanOperationError when the other node has gone."""
        if self._peer is None and self._listener is not None:
            self._accept(0.0)
        if self._peer is None:
            return
        try:
            self._peer.send(encode(msg, time.time()))
        except OSError as e:
            raise can.CanOperationError(f"rig_ipc/{self._channel}: send failed: {e.strerror}") from e

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        end = None if timeout is None else time.monotonic() + timeout
        while self._peer is None:
            if self._listener is None:
                return None, False
            remaining = None if end is None else max(0.0, end - time.monotonic())
            if not self._accept(remaining) and remaining is not None and remaining <= 0:
                return None, False
        while True:
            remaining = None if end is None else max(0.0, end - time.monotonic())
            watch = [self._peer] if self._listener is None else [self._peer, self._listener]
            ready, _, _ = select.select(watch, [], [], remaining)
            if self._listener is not None and self._listener in ready:
                self._accept(0.0)  # a third node knocking: refused
                if self._peer not in ready and (end is None or time.monotonic() < end):
                    continue
            if self._peer not in ready:
                return None, False
            try:
                frame = self._peer.recv(_MAX_FRAME)
            except ConnectionResetError:  # the listening node closed before it took this one
                frame = b""
            except OSError as e:
                raise can.CanOperationError(f"rig_ipc/{self._channel}: receive failed: {e.strerror}") from e
            if not self._greeted and frame:
                if frame == _REFUSED:
                    raise can.CanOperationError(
                        f"rig_ipc/{self._channel}: cannot join the bus: it has its two nodes already"
                    )
                self._greeted = frame == _HELLO
                if self._greeted:
                    continue
            if not frame:
                raise can.CanOperationError(f"rig_ipc/{self._channel}: the other node left the bus")
            return decode(frame, self._channel), False

    def fileno(self) -> int:
        sock = self._peer or self._listener
        return sock.fileno() if sock else -1

    def shutdown(self) -> None:
        super().shutdown()
        for s in (self._peer, self._listener):
            if s is not None:
                s.close()
        self._peer = self._listener = None
