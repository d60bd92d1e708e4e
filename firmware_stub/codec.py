"""Every MAVLink message both sides of this project build, encoded and decoded in one place.

Numpy and pymavlink only, so the controller on the Pi, the lockstep simulator
(`uuv_hil.hil.lockstep`) and the ArduSub imitation (`uuv_hil.ardusub`) share it:
- identities: the vehicle is system 1 component 1 (ArduSub's defaults); a controller is
  system 255 (ArduSub takes pilot input only from SYSID_MYGCS = 255), component
  ONBOARD_COMPUTER; MANUAL is ArduSub custom_mode 19;
- HIL_STATE_QUATERNION: the state as float32 attitude and rates, position as lat/lon
  (1e-7 deg) about one origin on a flat earth, alt (mm), velocity (cm/s) and acceleration
  (mG) as int16, clamped;
- HIL_ACTUATOR_CONTROLS (docs/lockstep.md), both directions float32:
  thruster forces: controls[i] = U_i / max_forward_n if U_i >= 0 else U_i / max_reverse_n
  for the vehicle's n thrusters, the other controls 0; flags = LOCKSTEP;
  an ideal body wrench (thesis 5.3.3): controls[0:6] = tau / WRENCH_FULL_SCALE,
  flags = LOCKSTEP | FLAG_WRENCH (bit 1, this project's extension of the flags field);
  mode = MAV_MODE_FLAG_SAFETY_ARMED. The encoding never clips: |controls| > 1 only arises
  for `thrusters = "ideal"` runs (the thesis ignores saturation); a receiver driving real
  thrusters saturates them, as an ESC would.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator.mavcrc import mcrf4xx, x25crc

from firmware_stub.control_law import Demand
from firmware_stub.vehicle import Vehicle

Message = mavlink.MAVLink_message

VEHICLE_SYSID, VEHICLE_COMPID = 1, 1
CONTROLLER_SYSID = 255  # ArduSub accepts pilot input only from SYSID_MYGCS = 255
CONTROLLER_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
MODE_MANUAL = 19  # ArduSub custom_mode (ArduSub/mode.h)
BASE_MODE_DISARMED = (
    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
)  # 81: custom mode + stabilize + manual input, as ArduSub

EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial; flat earth is fine over a test site
HOME_LAT_LON_DEG = (36.9914, 35.3308)  # Adana, where the thesis vehicle was built
STANDARD_GRAVITY = 9.80665
MG_PER_M_S2 = 1000.0 / STANDARD_GRAVITY

N_CONTROLS = 16
FLAG_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP  # 1
FLAG_WRENCH = 2  # controls[0:6] are tau / WRENCH_FULL_SCALE, not thruster demands
WRENCH_FULL_SCALE = np.array([1e4, 1e4, 1e4, 1e4, 1e4, 1e4])  # N (X Y Z), N m (K M N)


def int16(value: float) -> int:
    """value rounded and clamped to int16 (plain ints: np.clip costs ~5 us a call)."""
    return min(max(round(value), -32768), 32767)


def int16s(values: Sequence[float], scale: float) -> list[int]:
    """`int16(v * scale)` of each value (the tick packs six): clamped only when one is out of
    range, which a tick's velocities and accelerations almost never are (a third the cost)."""
    rounded = [round(v * scale) for v in values]
    for r in rounded:
        if not -32768 <= r <= 32767:
            return [int16(r) for r in rounded]
    return rounded


def lat_lon_from_ned(
    north_m: float, east_m: float, origin: tuple[float, float] = HOME_LAT_LON_DEG
) -> tuple[float, float]:
    """Latitude and longitude (deg) of a point north_m, east_m from origin (flat earth,
    good to metres within a few km)."""
    lat0, lon0 = origin
    cos_lat = max(math.cos(math.radians(lat0)), 1e-6)
    return (
        lat0 + math.degrees(north_m / EARTH_RADIUS_M),
        lon0 + math.degrees(east_m / (EARTH_RADIUS_M * cos_lat)),
    )


def ned_from_lat_lon(
    lat_deg: float, lon_deg: float, origin: tuple[float, float]
) -> tuple[float, float]:
    """North and east (m) of lat_deg, lon_deg from origin: the inverse of `lat_lon_from_ned`."""
    lat0, lon0 = origin
    north = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return north, east


def hil_state_fields(
    time_usec: int,
    quaternion: Sequence[float],
    rates: Sequence[float],
    position_ned: Sequence[float],
    velocity_ned: Sequence[float],
    accel_m_s2: Sequence[float],
    origin: tuple[float, float] = HOME_LAT_LON_DEG,
    surface_alt_m: float = 0.0,
) -> tuple:
    """HIL_STATE_QUATERNION's payload in wire order (for `FramePacker` or the message class):
    the quaternion (scalar first) and body rates p q r, the NED position as lat/lon about
    origin and alt above the surface's altitude, the NED velocity, the body acceleration."""
    lat, lon = lat_lon_from_ned(position_ned[0], position_ned[1], origin)
    return (
        time_usec,
        *quaternion,
        *rates,  # rollspeed, pitchspeed, yawspeed
        round(lat * 1e7),
        round(lon * 1e7),
        round((surface_alt_m - position_ned[2]) * 1000),
        *int16s(velocity_ned, 100),
        0,  # ind_airspeed
        0,  # true_airspeed
        *int16s(accel_m_s2, MG_PER_M_S2),
    )


def hil_state_message(fields: tuple) -> Message:
    """The HIL_STATE_QUATERNION of `hil_state_fields`."""
    return mavlink.MAVLink_hil_state_quaternion_message(fields[0], list(fields[1:5]), *fields[5:])


def _full_scale_n(vehicle: Vehicle, thrust: list[float]) -> list[float]:
    """Each thruster's full-scale force on the side of its sign: max_forward_n or max_reverse_n."""
    curve = vehicle.thrust_curve
    return [curve.max_forward_n if u >= 0.0 else curve.max_reverse_n for u in thrust]


def demand_fields(demand: Demand, vehicle: Vehicle, time_usec: int, lockstep: bool = True) -> tuple:
    """The payload of the HIL_ACTUATOR_CONTROLS that carries a demand, in wire order
    (time_usec, flags, controls[16], mode: for `FramePacker` or `actuator_controls_message`)."""
    flags = FLAG_LOCKSTEP if lockstep else 0
    if demand.apply_wrench:
        controls = (demand.wrench / WRENCH_FULL_SCALE).tolist()
        flags |= FLAG_WRENCH
    else:
        thrust = np.asarray(demand.thrust_n, dtype=float).tolist()
        controls = [u / s for u, s in zip(thrust, _full_scale_n(vehicle, thrust), strict=True)]
    padding = (0.0,) * (N_CONTROLS - len(controls))
    return (time_usec, flags, *controls, *padding, mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def actuator_controls_message(fields: tuple) -> Message:
    """The HIL_ACTUATOR_CONTROLS of `demand_fields`."""
    return mavlink.MAVLink_hil_actuator_controls_message(
        time_usec=fields[0], controls=list(fields[2:-1]), mode=fields[-1], flags=fields[1]
    )


def encode_demand(
    demand: Demand, vehicle: Vehicle, time_usec: int, lockstep: bool = True
) -> Message:
    """The HIL_ACTUATOR_CONTROLS that carries a demand."""
    return actuator_controls_message(demand_fields(demand, vehicle, time_usec, lockstep))


def decode_controls(controls: Sequence[float], flags: int, vehicle: Vehicle) -> Demand:
    """What HIL_ACTUATOR_CONTROLS' controls and flags demand (the inverse of `encode_demand`)."""
    if flags & FLAG_WRENCH:
        wrench = np.asarray(controls[:6], dtype=float) * WRENCH_FULL_SCALE
        return Demand(wrench=wrench, thrust_n=vehicle.L_pinv @ wrench, apply_wrench=True)
    demands = [float(c) for c in controls[: vehicle.n_thrusters]]
    thrust = np.array(
        [c * s for c, s in zip(demands, _full_scale_n(vehicle, demands), strict=True)]
    )
    return Demand(wrench=vehicle.L @ thrust, thrust_n=thrust)


def decode_demand(msg: Message, vehicle: Vehicle) -> Demand:
    """What a HIL_ACTUATOR_CONTROLS demands (the inverse of `encode_demand`)."""
    return decode_controls(msg.controls, msg.flags, vehicle)


# ---------------------------------------------------------------- frames without pymavlink's parser
# pymavlink builds, packs and parses frames in Python: about 15 us a frame to pack, 25 to parse.
# The lockstep tick's frames are packed (`FramePacker`) and decoded (`decode_frames`) here in a
# few struct calls instead, to the same bytes and the same message objects
# (tests/test_frame_packer.py, tests/test_fast_decode.py); anything else goes through pymavlink.
# The controller reads a tick's payloads before it builds any message object (`decode_tick`):
# its answer needs a dozen floats, the objects cost twice what the rest of the decoding does.

_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, msgid 24 bit
_CRC = struct.Struct("<H")
_HEADER_LEN = 10  # MAVLink 2
_FRAME_MIN = _HEADER_LEN + 2  # header and CRC around an empty payload


def _checksum(data: bytes, crc_extra: bytes) -> int:
    """A frame's CRC-16/MCRF4XX over data (its header and payload) and its CRC extra, by
    pymavlink's own choice of function: fastcrc's (C) when installed, else its x25crc."""
    if mcrf4xx is None:
        return x25crc(data + crc_extra).crc
    return mcrf4xx(crc_extra, mcrf4xx(data, 0xFFFF))


def pack_message(msg: Message, encoder: mavlink.MAVLink) -> bytes:
    """msg as a frame from encoder's sender (signed if it signs), advancing its sequence
    number as `MAVLink.send` does; `msg.pack` alone leaves it where it is."""
    frame = bytes(msg.pack(encoder))
    encoder.seq = (encoder.seq + 1) % 256
    return frame


class FramePacker:
    """Frames of `message_class` from one sender; the sequence number is `encoder.seq`,
    advanced per frame as pymavlink's `MAVLink.send` does. The payload's layout, id and CRC
    extra are pymavlink's own message class's. Unsigned frames only: a signed link packs
    through pymavlink, which signs."""

    def __init__(self, message_class: type[Message], encoder: mavlink.MAVLink):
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
        return body + _CRC.pack(_checksum(body[1:], self.crc_extra))


class _Layout:
    """How pymavlink's `MAVLink.decode` builds one message class from its payload: the
    wire-order values regrouped into the constructor's arguments, arrays as lists."""

    def __init__(self, message_class: type[Message]) -> None:
        if any(kind.startswith("char") for kind in message_class.fieldtypes):
            raise ValueError(f"{message_class.msgname}: strings are decoded by pymavlink")
        lengths = message_class.lengths
        starts = [sum(lengths[:i]) for i in range(len(lengths))]
        self.message_class = message_class
        self.unpack = message_class.unpacker.unpack
        self.size = message_class.unpacker.size
        self.crc_extra = bytes([message_class.crc_extra])
        self.arguments = tuple((starts[o], lengths[o]) for o in message_class.orders)

    def values(self, payload: bytes) -> tuple:
        """The payload's values in wire order, trailing zeros trimmed (at most `size` bytes)."""
        return self.unpack(payload + bytes(self.size - len(payload)))

    def message(self, values: tuple) -> Message:
        """The message of a payload's values (`values`)."""
        return self.message_class(
            *[values[i] if n == 1 else list(values[i : i + n]) for i, n in self.arguments]
        )


# The messages of a lockstep tick, both ways (docs/lockstep.md).
_POSITION = _Layout(mavlink.MAVLink_local_position_ned_message)
_STATE = _Layout(mavlink.MAVLink_hil_state_quaternion_message)
_ACTUATORS = _Layout(mavlink.MAVLink_hil_actuator_controls_message)
_FAST = {
    layout.message_class.id: layout
    for layout in (_Layout(mavlink.MAVLink_heartbeat_message), _POSITION, _STATE, _ACTUATORS)
}

# A frame found by `_frame`: its layout, where it starts, where its CRC is, the CRC, its header
_Frame = tuple[_Layout, int, int, int, tuple]


def _frame(data: bytes, start: int) -> _Frame | None:
    """The frame at data[start:] when it is a whole unsigned MAVLink 2 frame of `_FAST`'s
    messages with a good CRC; else None."""
    end = len(data)
    if end - start < _FRAME_MIN or data[start] != mavlink.PROTOCOL_MARKER_V2:
        return None
    header = _HEADER.unpack_from(data, start)
    length, incompat, layout = header[1], header[2], _FAST.get(header[7] | header[8] << 16)
    crc_at = start + _HEADER_LEN + length
    if incompat or layout is None or length > layout.size or crc_at + 2 > end:
        return None
    (crc,) = _CRC.unpack_from(data, crc_at)
    if _checksum(data[start + 1 : crc_at], layout.crc_extra) != crc:
        return None
    return layout, start, crc_at, crc, header


def _message(data: bytes, frame: _Frame, values: tuple) -> Message:
    """The message of a frame (`_frame`) and its payload's values, as pymavlink's
    `MAVLink.decode` makes it, raw bytes and header included."""
    layout, start, crc_at, crc, header = frame
    _, length, _, compat, seq, sysid, compid, id_low, id_high = header
    msg = layout.message(values)
    msgbuf = bytearray(data[start : crc_at + 2])
    msg._msgbuf = msgbuf
    msg._payload = msgbuf[6:-2]  # sic: pymavlink's offset, a MAVLink 1 header's length
    msg._crc = crc
    msg._header = mavlink.MAVLink_header(
        id_low | id_high << 16, 0, compat, length, seq, sysid, compid
    )
    return msg


def _payload(data: bytes, frame: _Frame) -> tuple:
    """A frame's payload values in wire order."""
    return frame[0].values(data[frame[1] + _HEADER_LEN : frame[2]])


def decode_frames(data: bytes) -> list[Message] | None:
    """The frames of one datagram as pymavlink's `MAVLink.decode` makes them, when every one
    is a whole unsigned MAVLink 2 frame of a lockstep tick's messages with a good CRC;
    otherwise None, and the caller's pymavlink parser takes the datagram (BAD_DATA, signed
    frames and signing refusals, MAVLink 1, other messages, broken frames)."""
    msgs = []
    start, end = 0, len(data)
    while start < end:
        frame = _frame(data, start)
        if frame is None:
            return None
        msgs.append(_message(data, frame, _payload(data, frame)))
        start = frame[2] + 2
    return msgs or None


class LockstepTick:
    """One unsigned lockstep tick, LOCAL_POSITION_NED then HIL_STATE_QUATERNION, as the
    payloads' floats, so that the answer is computed before any pymavlink message object is
    built; `messages` builds them (`decode_frames`'s) for everything else done with a tick."""

    __slots__ = ("_data", "_frames", "_messages", "position", "state")

    def __init__(self, data: bytes, frames: tuple[_Frame, _Frame]) -> None:
        self._data, self._frames = data, frames
        self._messages: list[Message] | None = None
        # LOCAL_POSITION_NED: time_boot_ms x y z vx vy vz
        self.position = _payload(data, frames[0])
        # HIL_STATE_QUATERNION: time_usec q0..q3 rollspeed pitchspeed yawspeed lat lon alt ...
        self.state = _payload(data, frames[1])

    @property
    def time_usec(self) -> int:
        return self.state[0]

    @property
    def position_ned(self) -> tuple[float, float, float]:
        return self.position[1:4]

    @property
    def velocity_ned(self) -> tuple[float, float, float]:
        return self.position[4:7]

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """attitude_quaternion, scalar first."""
        return self.state[1:5]

    @property
    def rates(self) -> tuple[float, float, float]:
        """rollspeed, pitchspeed, yawspeed: p q r."""
        return self.state[5:8]

    def messages(self) -> list[Message]:
        """The tick's two messages, as `decode_frames` makes them (built once)."""
        if self._messages is None:
            position, state = self._frames
            self._messages = [
                _message(self._data, position, self.position),
                _message(self._data, state, self.state),
            ]
        return self._messages


def decode_tick(data: bytes, sysid: int) -> LockstepTick | None:
    """The datagram as a `LockstepTick` when it is exactly one from system sysid (both frames
    whole, unsigned, MAVLink 2, good CRCs); otherwise None (`decode_frames` may take it)."""
    position = _frame(data, 0)
    if position is None or position[0] is not _POSITION or position[4][5] != sysid:
        return None
    state = _frame(data, position[2] + 2)
    if state is None or state[0] is not _STATE or state[4][5] != sysid:
        return None
    if state[2] + 2 != len(data):
        return None
    return LockstepTick(data, (position, state))


class LockstepAnswer(NamedTuple):
    """What the simulator reads of a tick's answer, HIL_ACTUATOR_CONTROLS."""

    time_usec: int
    flags: int
    controls: tuple[float, ...]  # 16


def answer_of(msg: Message) -> LockstepAnswer:
    """The answer a HIL_ACTUATOR_CONTROLS message carries."""
    return LockstepAnswer(msg.time_usec, msg.flags, tuple(msg.controls))


def decode_answer(data: bytes) -> LockstepAnswer | None:
    """The datagram as a `LockstepAnswer` when it is exactly one whole unsigned MAVLink 2
    HIL_ACTUATOR_CONTROLS frame with a good CRC, read from its payload without building
    pymavlink's message (the simulator's side of `decode_tick`); otherwise None."""
    frame = _frame(data, 0)
    if frame is None or frame[0] is not _ACTUATORS or frame[2] + 2 != len(data):
        return None
    values = _payload(data, frame)  # wire order: time_usec, flags, controls[16], mode
    return LockstepAnswer(values[0], values[1], values[2:18])


def _parser_idle(parser: mavlink.MAVLink) -> bool:
    """Whether a pymavlink parser may leave a datagram to this module's decoders: it does
    not sign, has no callback and holds no bytes of earlier data."""
    return parser.signing.secret_key is None and parser.callback is None and not parser.buf_len()


def _received(parser: mavlink.MAVLink, data: bytes, n_frames: int) -> None:
    """The parser's counters advanced as its own parsing of data would."""
    parser.total_bytes_received += len(data)
    parser.total_packets_received += n_frames
    parser.have_prefix_error = False


def decode_datagram(parser: mavlink.MAVLink, data: bytes) -> list[Message] | None:
    """`decode_frames` on behalf of a pymavlink parser, its counters advanced as its own
    parsing would; None when the parser must parse data itself (it signs, has a callback, or
    holds bytes of earlier data, or `decode_frames` declines)."""
    if not _parser_idle(parser):
        return None
    msgs = decode_frames(data)
    if msgs is not None:
        _received(parser, data, len(msgs))
    return msgs


def decode_tick_datagram(parser: mavlink.MAVLink, data: bytes, sysid: int) -> LockstepTick | None:
    """`decode_tick` on behalf of a pymavlink parser, as `decode_datagram`."""
    if not _parser_idle(parser):
        return None
    tick = decode_tick(data, sysid)
    if tick is not None:
        _received(parser, data, 2)
    return tick
