"""MAVLink over a `Link`: parse incoming datagrams, pack outgoing messages, call the hook.

Bad input never raises: bad-CRC, unknown-id and truncated frames come out as
MAVLink_bad_data / MAVLink_unknown messages, which the vehicle counts (SYS_STATUS
errors_comm) and drops. Every raw frame in and out passes `on_frame(direction, raw,
time_s)` with direction "to_vehicle" or "from_vehicle", so a logger can record both.

With an `InputBudget`, one `poll` takes in at most `frames` messages and reads datagrams
only while fewer than `bytes` have been read; a datagram longer than `bytes` (no GCS sends
one: a MAVLink frame is at most 280 bytes) is cut there and the rest dropped, counted in
`dropped_bytes`. Messages over the frame budget wait for the next poll, in order. What
waits in the socket meanwhile is the kernel's to drop, so a flood costs the loop a bounded
amount of work per tick instead of all of it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import VEHICLE_COMPID, VEHICLE_SYSID, pack_message
from firmware_stub.signing import SigningKey, new_signing, sign
from uuv_hil.transport.link import Link, frame_parser

FrameHook = Callable[[str, bytes, float], None]
TO_VEHICLE, FROM_VEHICLE = "to_vehicle", "from_vehicle"


@dataclass(frozen=True)
class InputBudget:
    """What one poll of a link takes in at most: messages, and bytes of datagrams read."""

    frames: int
    bytes: int


def _raw(msg: mavlink.MAVLink_message) -> bytes:
    if isinstance(msg, mavlink.MAVLink_bad_data):
        return bytes(msg.data)
    return bytes(msg.get_msgbuf())


class FrameLink:
    """The vehicle's MAVLink on one link: messages out of its datagrams, frames into them.

    Datagram links parse each datagram on its own, so a truncated frame is dropped with
    its datagram instead of swallowing the next one; stream links (TCP) keep one parser.
    """

    def __init__(
        self,
        link: Link,
        link_id: int = 0,
        on_frame: FrameHook | None = None,
        datagrams: bool = True,
        budget: InputBudget | None = None,
    ) -> None:
        self.link = link
        self.link_id = link_id
        self.on_frame = on_frame
        self.datagrams = datagrams
        self.budget = budget
        self.dropped_bytes = 0  # of datagrams cut at the budget
        self._waiting: deque[mavlink.MAVLink_message] = deque()
        self._packer = mavlink.MAVLink(None, VEHICLE_SYSID, VEHICLE_COMPID)
        self._stream_parser = frame_parser()
        self._signing: mavlink.MAVLinkSigning | None = None

    def sign_frames(self, key: SigningKey, streams: dict | None = None) -> None:
        """MAVLink 2 signing: sign every frame sent; unsigned or wrongly signed frames come
        out of `poll` as BAD_DATA whose reason is `firmware_stub.signing.SIGNATURE_REFUSED`.
        streams: the last timestamp per signing stream, shared with the vehicle's other
        links (`uuv_hil.signing.SigningStreams`), so a frame taken on one is a replay on all."""
        self._signing = new_signing(key, self.link_id)
        if streams is not None:
            self._signing.stream_timestamps = streams
        sign(self._packer, self._signing)
        sign(self._stream_parser, self._signing)

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """The messages waiting on the link, bad frames included (as BAD_DATA/UNKNOWN):
        all of them, or with a budget at most its frames (the rest wait for the next poll)."""
        if self.budget is None:
            messages: list[mavlink.MAVLink_message] = []
            while (raw := self.link.receive(0.0)) is not None:
                messages += self._parse(bytes(raw), now_s)
            return messages
        read = 0
        while len(self._waiting) < self.budget.frames and read < self.budget.bytes:
            if (raw := self.link.receive(0.0)) is None:
                break
            read += len(raw)
            cut = len(raw) > self.budget.bytes and self.datagrams
            if cut:
                self.dropped_bytes += len(raw) - self.budget.bytes
                raw = raw[: self.budget.bytes]
            self._waiting += self._parse(bytes(raw), now_s, cut)
        n = min(self.budget.frames, len(self._waiting))
        return [self._waiting.popleft() for _ in range(n)]

    def _parse(self, raw: bytes, now_s: float, cut: bool = False) -> list[mavlink.MAVLink_message]:
        """The frames of raw; cut: raw is the head of a longer datagram, so the frame at its
        end is not one the sender truncated (it is dropped, counted in dropped_bytes)."""
        parser = frame_parser(self._signing) if self.datagrams else self._stream_parser
        try:
            frames = parser.parse_buffer(raw) or []
        except Exception as exc:  # pymavlink can raise on hostile input; never stop the sim
            frames = [mavlink.MAVLink_bad_data(bytearray(raw), f"parser error: {exc}")]
        if cut:
            self.dropped_bytes += parser.buf_len()
        elif self.datagrams and parser.buf_len() > 0:
            leftover = bytearray(raw[len(raw) - parser.buf_len() :])
            frames.append(mavlink.MAVLink_bad_data(leftover, "truncated frame"))
        if self.on_frame:
            for frame in frames:
                self.on_frame(TO_VEHICLE, _raw(frame), now_s)
        return frames

    def send(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """Pack as MAVLink 2 from the vehicle (system 1, component 1) and send it."""
        raw = pack_message(msg, self._packer)
        self.link.send(raw)
        if self.on_frame:
            self.on_frame(FROM_VEHICLE, raw, now_s)

    def close(self) -> None:
        self.link.close()
