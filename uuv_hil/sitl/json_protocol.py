"""ArduPilot SITL's JSON physics protocol, as bytes: servo packets in, sensor replies out.

Pure functions, no sockets (docs/ardupilot-sitl.md). Layouts from ArduPilot
`libraries/SITL/SIM_JSON.h` / `SIM_JSON.cpp` (`servo_packet_16`, `servo_packet_32`,
`JSON::recv_fdm`):

- servo packet, little-endian: uint16 magic (18458; 29569 with SERVO_32_ENABLE), uint16
  frame_rate (SIM_RATE_HZ), uint32 frame_count (one more per reply the firmware parsed),
  uint16 pwm[16] (or pwm[32]);
- reply: one JSON object framed as "\\n{...}\\n". ArduPilot reads a vector as
  `"key":[a,b,c]` with no space after the colon, so the reply is written compact.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

MAGIC_16, MAGIC_32 = 18458, 29569
_HEADER = struct.Struct("<HHI")
_PACKETS = {
    MAGIC_16: struct.Struct("<HHI16H"),
    MAGIC_32: struct.Struct("<HHI32H"),
}
# Reply fields (SIM_JSON.cpp keytable): timestamp (s), position (m, NED from home),
# velocity (m/s, NED), quaternion ([w, x, y, z], body -> NED), imu.gyro (rad/s, body),
# imu.accel_body (m/s^2, body specific force). The parser looks each key up by name, so
# the order is free: this one is `navigation_compiled`'s, filled without a reshuffle. The
# timestamp and position are doubles there: `%r`, the shortest text that reads back to the
# same double. The rest are floats (`sscanf("%f")`): nine significant digits name every
# float, at a third of the cost of `%r` (the reply is on the lockstep's critical path).
_REPLY = (
    '\n{"timestamp":%r,"position":[%r,%r,%r],"velocity":[%.9g,%.9g,%.9g],'
    '"quaternion":[%.9g,%.9g,%.9g,%.9g],'
    '"imu":{"gyro":[%.9g,%.9g,%.9g],"accel_body":[%.9g,%.9g,%.9g]}}\n'
)


class ProtocolError(ValueError):
    """A datagram that is not a servo packet (wrong size or magic)."""


class ServoPacket(NamedTuple):
    """One frame from the firmware: its rate, its number and the PWM (us) of every channel.

    A NamedTuple: one is made per frame, and it is the cheapest record to build."""

    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]


def parse_servo_packet(data: bytes) -> ServoPacket:
    """Decode a 16- or 32-channel servo packet; ProtocolError for anything else."""
    if len(data) < _HEADER.size:
        raise ProtocolError(f"{len(data)}-byte datagram is shorter than a servo packet header")
    magic = _HEADER.unpack_from(data)[0]
    layout = _PACKETS.get(magic)
    if layout is None:
        raise ProtocolError(f"magic {magic} is neither {MAGIC_16} nor {MAGIC_32}")
    if len(data) != layout.size:
        raise ProtocolError(f"magic {magic} packet has {len(data)} bytes, expected {layout.size}")
    values = layout.unpack(data)
    return ServoPacket(values[1], values[2], values[3:])


def encode_reply(timestamp_s: float, navigation: Sequence[float]) -> bytes:
    """The reply to one frame, compact JSON framed by newlines (what SIM_JSON.cpp parses).

    navigation: NED position (m) and velocity (m/s), quaternion [w, x, y, z], body rates
    (rad/s) and body specific force (m/s^2), 16 values in that order
    (`uuv_hil.model.compiled.navigation_compiled`), plain Python floats
    (`ndarray.tolist()`): numpy scalars would print as np.float64(...).
    """
    return (_REPLY % (timestamp_s, *navigation)).encode()
