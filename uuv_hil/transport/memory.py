"""In-process links: a pipe to a controller object, and a client end for tests.

`InProcessLink` is lossless: it answers each datagram synchronously with the responder's
replies. `MemoryLink` is a datagram link whose other end is its `client_*` methods, for
driving a vehicle's `FrameLink` from a test without sockets.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import CONTROLLER_COMPID, CONTROLLER_SYSID, pack_message
from uuv_hil.transport.link import frame_parser

Message = mavlink.MAVLink_message


class Responder(Protocol):
    """A transport-free MAVLink peer (`firmware_stub.hil.LockstepController`)."""

    def receive(self, msg: Message) -> list[Message]: ...


class InProcessLink:
    """An in-memory pipe to a responder: datagrams go in, its encoded replies come out."""

    lossless = True

    def __init__(
        self,
        controller: Responder,
        sysid: int = CONTROLLER_SYSID,
        compid: int = CONTROLLER_COMPID,
    ) -> None:
        self.controller = controller
        self._encoder = mavlink.MAVLink(None, sysid, compid)
        self._outbox: deque[bytes] = deque()

    def send(self, datagram: bytes) -> None:
        """Parse the datagram on its own (a corrupted one must not swallow the next) and
        queue the controller's replies."""
        for msg in frame_parser().parse_buffer(datagram) or []:
            replies = self.controller.receive(msg)
            self._outbox += [pack_message(reply, self._encoder) for reply in replies]

    def receive(self, timeout_s: float) -> bytes | None:
        return self._outbox.popleft() if self._outbox else None

    def close(self) -> None:
        self._outbox.clear()


class MemoryLink:
    """A datagram link whose other end is this object's client_* methods."""

    lossless = False

    def __init__(self, client_sysid: int = 255, client_compid: int = 190) -> None:
        self.client = mavlink.MAVLink(None, client_sysid, client_compid)
        self.client.robust_parsing = True
        self._to_vehicle: deque[bytes] = deque()
        self._from_vehicle: deque[bytes] = deque()

    def send(self, datagram: bytes) -> None:
        self._from_vehicle.append(datagram)

    def receive(self, timeout_s: float) -> bytes | None:
        return self._to_vehicle.popleft() if self._to_vehicle else None

    def close(self) -> None:
        """Nothing to release."""

    def client_send(self, msg: Message) -> None:
        """Send a message as the client (packed with the client's sysid/compid)."""
        self.client_send_raw(pack_message(msg, self.client))

    def client_send_raw(self, raw: bytes) -> None:
        """Send arbitrary bytes as one datagram (for malformed-frame tests)."""
        self._to_vehicle.append(raw)

    def client_receive(self) -> list[Message]:
        """Everything the vehicle sent since the last call, decoded."""
        messages = []
        while self._from_vehicle:
            messages += self.client.parse_buffer(self._from_vehicle.popleft()) or []
        return messages
