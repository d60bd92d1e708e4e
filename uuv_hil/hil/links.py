"""Byte links between the lockstep simulator and a controller: in-process or UDP.

A link moves whole MAVLink frames. `receive(timeout_s)` returns the bytes that arrived
within timeout_s, or None when nothing did; the in-process link answers synchronously,
so for it "nothing yet" means "nothing ever" and it returns None at once.
"""

from __future__ import annotations

import socket
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.config import ConfigError
from firmware_stub.hil import CONTROLLER_COMPID, CONTROLLER_SYSID, LockstepController
from firmware_stub.link import busy_wait
from uuv_hil.transport.packer import pack_message
from uuv_hil.transport.udp import warn_if_every_interface

DEFAULT_EXTERNAL_CONNECTION = "udpin:127.0.0.1:14560"
MAX_DATAGRAM = 65535


class Link(Protocol):
    lossless: bool  # True: every frame sent is answered at once or never (in-process)

    def send(self, frame: bytes) -> None: ...
    def receive(self, timeout_s: float) -> bytes | None: ...
    def close(self) -> None: ...


def frame_parser() -> mavlink.MAVLink:
    """A MAVLink 2 parser that reports corrupt bytes as BAD_DATA instead of raising."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


class InProcessLink:
    """An in-memory pipe to a `LockstepController`: frames go in, its encoded replies come out."""

    lossless = True

    def __init__(self, controller: LockstepController) -> None:
        self.controller = controller
        self._encoder = mavlink.MAVLink(None, CONTROLLER_SYSID, CONTROLLER_COMPID)
        self._outbox: list[bytes] = []

    def send(self, frame: bytes) -> None:
        """Parse the datagram on its own (a corrupted one must not swallow the next) and
        queue the controller's replies."""
        for msg in frame_parser().parse_buffer(frame) or []:
            replies = self.controller.receive(msg)
            self._outbox += [pack_message(reply, self._encoder) for reply in replies]

    def receive(self, timeout_s: float) -> bytes | None:
        if not self._outbox:
            return None
        return self._outbox.pop(0)

    def close(self) -> None:
        self._outbox.clear()


def _udp_address(connection: str) -> tuple[str, int]:
    kind, _, rest = connection.partition(":")
    host, _, port = rest.rpartition(":")
    if kind not in ("udpin", "udp") or not host or not port.isdigit():
        raise ConfigError(
            "--mavlink", connection, "expected udpin:HOST:PORT (the simulator listens there)"
        )
    warn_if_every_interface(kind, host)
    return host, int(port)


class UdpLink:
    """Listens on udpin:HOST:PORT and answers whoever sent the last datagram.

    `receive` polls for up to busy_wait_s before it sleeps (`firmware_stub.link.busy_wait`).
    """

    lossless = False

    def __init__(
        self, connection: str = DEFAULT_EXTERNAL_CONNECTION, busy_wait_s: float = 0.0
    ) -> None:
        address = _udp_address(connection)
        self.connection = connection
        self.busy_wait_s = busy_wait_s
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.bind(address)
        except OSError as exc:
            self._socket.close()
            raise ConfigError("--mavlink", connection, f"cannot listen there ({exc})") from None
        self.peer: tuple[str, int] | None = None

    @property
    def port(self) -> int:
        return self._socket.getsockname()[1]

    def send(self, frame: bytes) -> None:
        if self.peer is not None:
            self._socket.sendto(frame, self.peer)

    def receive(self, timeout_s: float) -> bytes | None:
        busy_s = min(self.busy_wait_s, timeout_s)
        if busy_s > 0:
            self._socket.setblocking(False)
            data = busy_wait(self._receive_now, busy_s)
            if data is not None or busy_s >= timeout_s:
                return data
            timeout_s -= busy_s
        self._socket.settimeout(max(timeout_s, 1e-4))
        try:
            data, self.peer = self._socket.recvfrom(MAX_DATAGRAM)
        except TimeoutError:
            return None
        return data

    def _receive_now(self) -> bytes | None:
        """A datagram that has arrived, or None (the socket is non-blocking)."""
        try:
            data, self.peer = self._socket.recvfrom(MAX_DATAGRAM)
        except BlockingIOError:
            return None
        return data

    def close(self) -> None:
        self._socket.close()
