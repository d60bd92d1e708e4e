"""MAVLink 2 frames of one message type packed in a few struct calls, for the lockstep tick.

pymavlink builds a message object and packs it in Python (about 15 us a frame); a lockstep
tick sends two frames, and every microsecond of the tick is the run's. `FramePacker` takes
the payload's layout, id and CRC extra from pymavlink's own message class and writes the
same bytes (tests/test_frame_packer.py holds it byte-identical to `MAVLink_message.pack`).
Unsigned frames only: a signed link packs through pymavlink, which signs.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator.mavcrc import x25crc

_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, msgid 24 bit
_CRC = struct.Struct("<H")


def pack_message(msg: mavlink.MAVLink_message, encoder: mavlink.MAVLink) -> bytes:
    """msg as a frame from encoder's sender (signed if it signs), advancing its sequence
    number as `MAVLink.send` does; `msg.pack` alone leaves it where it is."""
    frame = bytes(msg.pack(encoder))
    encoder.seq = (encoder.seq + 1) % 256
    return frame


class FramePacker:
    """Frames of `message_class` from one sender; the sequence number is `encoder.seq`,
    advanced per frame as pymavlink's `MAVLink.send` does."""

    def __init__(self, message_class: type[mavlink.MAVLink_message], encoder: mavlink.MAVLink):
        if encoder.signing.sign_outgoing:
            raise ValueError("FramePacker writes unsigned frames; pack signed ones with pymavlink")
        self.payload = message_class.unpacker
        self.msgid = message_class.id
        self.crc_extra = bytes([message_class.crc_extra])
        self.encoder = encoder

    def pack(self, *values: float) -> bytes:
        """One frame from the payload values in wire order (pymavlink's `ordered_fieldnames`,
        arrays flattened), trailing zero bytes trimmed as MAVLink 2 requires."""
        payload = self.payload.pack(*values).rstrip(b"\0") or b"\0"
        encoder = self.encoder
        header = _HEADER.pack(
            mavlink.PROTOCOL_MARKER_V2,
            len(payload),
            0,
            0,
            encoder.seq,
            encoder.srcSystem,
            encoder.srcComponent,
            self.msgid & 0xFFFF,
            self.msgid >> 16,
        )
        encoder.seq = (encoder.seq + 1) % 256
        body = header + payload
        return body + _CRC.pack(x25crc(body[1:] + self.crc_extra).crc)
