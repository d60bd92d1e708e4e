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
        return MESSAGE_NAMES.get(self.msgid) or f"UNKNOWN_{self.msgid}"


MESSAGE_NAMES = {msgid: message_type.msgname for msgid, message_type in mavlink.mavlink_map.items()}


def split_frames(data: bytes) -> list[FrameHeader]:
    """The frames in data, in order; anything that is not a whole frame becomes BAD_DATA."""
    data = bytes(data)  # slices of bytes are bytes: each frame's raw and payload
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
    payload = data[i + header_len : i + header_len + length]
    return FrameHeader(data[i:end], version, msgid, seq, sysid, compid, payload)


def statustext(frame: FrameHeader) -> tuple[str, str]:
    """(level, text) of a STATUSTEXT frame; MAVLink 2 trims trailing zero bytes."""
    payload = frame.payload.ljust(2, b"\0")
    severity = min(payload[0], len(SEVERITY_LEVEL) - 1)
    text = payload[1:51].split(b"\0", 1)[0].decode("utf-8", errors="replace")
    return SEVERITY_LEVEL[severity], text


MSGID_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
# HEARTBEAT payload in wire order: custom_mode u32, type, autopilot, base_mode,
# system_status, mavlink_version (u8 each); MAVLink 2 trims trailing zero bytes.
_HEARTBEAT = struct.Struct("<I5B")
_SUB_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 7: "CIRCLE"}
_SUB_MODES |= {9: "SURFACE", 16: "POSHOLD", 19: "MANUAL", 20: "MOTOR_DETECT"}  # ArduSub
_STATE_NAMES = {e: v.name.removeprefix("MAV_STATE_") for e, v in mavlink.enums["MAV_STATE"].items()}
# The MAV_STATEs ArduPilot reports while a failsafe is active.
_FAILSAFE_STATES = {
    _STATE_NAMES[mavlink.MAV_STATE_CRITICAL],
    _STATE_NAMES[mavlink.MAV_STATE_EMERGENCY],
}


class VehicleStatus(NamedTuple):
    armed: bool
    mode: str
    state: str


def heartbeat_status(frame: FrameHeader) -> VehicleStatus:
    """Armed flag, flight mode (ArduSub names) and MAV_STATE of a HEARTBEAT frame."""
    custom_mode, _, _, base_mode, status, _ = _HEARTBEAT.unpack(
        frame.payload[: _HEARTBEAT.size].ljust(_HEARTBEAT.size, b"\0")
    )
    return VehicleStatus(
        armed=bool(base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
        mode=_SUB_MODES.get(custom_mode, f"mode {custom_mode}"),
        state=_STATE_NAMES.get(status, f"state {status}"),
    )


class FrameEvents:
    """The events a log shows for MAVLink frames: every STATUSTEXT, and each change of a
    vehicle's arming, flight mode or system state (MAV_STATE: CRITICAL and EMERGENCY are
    failsafes) as its HEARTBEATs from the vehicle report it.

    A STATUSTEXT sent to several links at one instant (`uuv-hil sim` serves a ground
    station and a companion computer) is one event, not one per link.

    One per log (it remembers the last HEARTBEAT and STATUSTEXT of each sysid/compid); the
    Recorder and the live viewer both use it, so the log and the live view list the same
    events.
    """

    MSGIDS = frozenset((MSGID_STATUSTEXT, MSGID_HEARTBEAT))  # the only frames that are events

    def __init__(self) -> None:
        self._status: dict[tuple[int, int], VehicleStatus] = {}
        self._text: dict[tuple[int, int], tuple[float, bytes]] = {}

    def events(
        self, frame: FrameHeader, direction: str, time_s: float
    ) -> list[tuple[str, str, str]]:
        """(level, text, source) for frame, sent at time_s; [] for frames that are no event."""
        if not frame.version:
            return []
        if frame.msgid == MSGID_STATUSTEXT:
            key, sent = (frame.sysid, frame.compid), (time_s, frame.payload)
            if self._text.get(key) == sent:
                return []
            self._text[key] = sent
            level, text = statustext(frame)
            return [(level, text, f"STATUSTEXT {frame.sysid}/{frame.compid} {direction}")]
        if frame.msgid != MSGID_HEARTBEAT or direction != "from_vehicle":
            return []
        status = heartbeat_status(frame)
        before = self._status.get((frame.sysid, frame.compid))
        self._status[(frame.sysid, frame.compid)] = status
        if before == status:
            return []
        level = _status_level(before, status)
        source = f"HEARTBEAT {frame.sysid}/{frame.compid} {direction}"
        return [(level, _status_text(before, status), source)]


def _status_level(before: VehicleStatus | None, now: VehicleStatus) -> str:
    """error when the vehicle enters a failsafe state; info for every other change (a mode
    change during a failsafe too)."""
    entered = before is None or before.state != now.state
    return "error" if entered and now.state in _FAILSAFE_STATES else "info"


def _status_text(before: VehicleStatus | None, now: VehicleStatus) -> str:
    """'armed', 'mode MANUAL -> ALT_HOLD', ... (all three fields for the first HEARTBEAT)."""
    if before is None:
        armed = "armed" if now.armed else "disarmed"
        return f"vehicle {armed}, mode {now.mode}, state {now.state}"
    changes = []
    if before.armed != now.armed:
        changes.append("armed" if now.armed else "disarmed")
    if before.mode != now.mode:
        changes.append(f"mode {before.mode} -> {now.mode}")
    if before.state != now.state:
        changes.append(f"state {before.state} -> {now.state}")
    return ", ".join(changes)
