"""In-process link for tests: the test plays the client, datagrams wait in two queues."""

from __future__ import annotations

from collections import deque

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from uuv_hil.transport.frames import FrameHook, FrameLink


class MemoryLink(FrameLink):
    """A datagram link whose other end is this object's client_* methods."""

    def __init__(
        self,
        link_id: int = 0,
        on_frame: FrameHook | None = None,
        client_sysid: int = 255,
        client_compid: int = 190,
    ) -> None:
        super().__init__(link_id, on_frame, datagrams=True)
        self.client = mavlink.MAVLink(None, client_sysid, client_compid)
        self.client.robust_parsing = True
        self._to_vehicle: deque[bytes] = deque()
        self._from_vehicle: deque[bytes] = deque()

    def _read(self) -> bytes:
        return self._to_vehicle.popleft() if self._to_vehicle else b""

    def _write(self, raw: bytes) -> None:
        self._from_vehicle.append(raw)

    def client_send(self, msg: mavlink.MAVLink_message) -> None:
        """Send a message as the client (packed with the client's sysid/compid)."""
        self.client_send_raw(bytes(msg.pack(self.client)))
        self.client.seq = (self.client.seq + 1) % 256

    def client_send_raw(self, raw: bytes) -> None:
        """Send arbitrary bytes as one datagram (for malformed-frame tests)."""
        self._to_vehicle.append(raw)

    def client_receive(self) -> list[mavlink.MAVLink_message]:
        """Everything the vehicle sent since the last call, decoded."""
        messages = []
        while self._from_vehicle:
            messages += self.client.parse_buffer(self._from_vehicle.popleft()) or []
        return messages
