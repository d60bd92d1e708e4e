"""Split raw MAVLink bytes into frames and read their headers, without decoding payloads.

The log keeps every frame byte for byte (so pymavlink can decode it again, or a ground
station can be fed the log); the header fields are copied out so the log can be filtered
by message without a MAVLink parser.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_STX_V1, _STX_V2 = 0xFE, 0xFD
# After the start byte: length, seq, sysid, compid, msgid (v1); length, incompat_flags,
# compat_flags, seq, sysid, compid, msgid as 16 + 8 bits (v2).
_HEADER_V1 = struct.Struct("<5B")
_HEADER_V2 = struct.Struct("<6BHB")
_CRC_LEN, _SIGNATURE_LEN, _INCOMPAT_SIGNED = 2, 13, 0x01
MSGID_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT

# MAV_SEVERITY (0 emergency .. 7 debug) -> foxglove.Log level name.
SEVERITY_LEVEL = ("fatal", "fatal", "fatal", "error", "warning", "info", "info", "debug")


class FrameHeader(NamedTuple):
    """One MAVLink frame: its bytes and the header fields the log indexes.

    A NamedTuple: the Recorder makes one per logged frame, and it is the cheapest to build.
    """

    raw: bytes
    version: int  # 1 or 2; 0 for bytes that are not a whole frame
    msgid: int
    seq: int
    sysid: int
    compid: int
    payload: bytes

    @property
    def name(self) -> str:
        if self.version == 0:
            return "BAD_DATA"
        message_type = mavlink.mavlink_map.get(self.msgid)
        return message_type.msgname if message_type else f"UNKNOWN_{self.msgid}"


def split_frames(data: bytes) -> list[FrameHeader]:
    """The frames in data, in order; anything that is not a whole frame becomes BAD_DATA."""
    frames: list[FrameHeader] = []
    i, bad_start = 0, None
    while i < len(data):
        frame = _frame_at(data, i)
        if frame is None:
            bad_start = i if bad_start is None else bad_start
            i += 1
            continue
        if bad_start is not None:
            frames.append(_bad(data[bad_start:i]))
            bad_start = None
        frames.append(frame)
        i += len(frame.raw)
    if bad_start is not None:
        frames.append(_bad(data[bad_start:]))
    return frames


def _bad(raw: bytes) -> FrameHeader:
    return FrameHeader(raw=raw, version=0, msgid=0, seq=0, sysid=0, compid=0, payload=b"")


def _frame_at(data: bytes, i: int) -> FrameHeader | None:
    """The frame starting at data[i], or None if no complete frame starts there."""
    stx = data[i]
    if stx == _STX_V1 and i + 6 <= len(data):
        length, seq, sysid, compid, msgid = _HEADER_V1.unpack_from(data, i + 1)
        header_len, version = 6, 1
    elif stx == _STX_V2 and i + 10 <= len(data):
        length, incompat, _compat, seq, sysid, compid, msgid_low, msgid_high = (
            _HEADER_V2.unpack_from(data, i + 1)
        )
        msgid = msgid_low | msgid_high << 16
        header_len, version = 10, 2
    else:
        return None
    end = i + header_len + length + _CRC_LEN
    if version == 2 and incompat & _INCOMPAT_SIGNED:
        end += _SIGNATURE_LEN
    if end > len(data):
        return None
    return FrameHeader(
        raw=bytes(data[i:end]),
        version=version,
        msgid=msgid,
        seq=seq,
        sysid=sysid,
        compid=compid,
        payload=bytes(data[i + header_len : i + header_len + length]),
    )


def statustext(frame: FrameHeader) -> tuple[str, str]:
    """(level, text) of a STATUSTEXT frame; MAVLink 2 trims trailing zero bytes."""
    payload = frame.payload.ljust(2, b"\0")
    severity = min(payload[0], len(SEVERITY_LEVEL) - 1)
    text = payload[1:51].split(b"\0", 1)[0].decode("utf-8", errors="replace")
    return SEVERITY_LEVEL[severity], text
