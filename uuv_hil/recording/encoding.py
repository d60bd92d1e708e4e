"""The protobuf records of a run log, built from the run's values (no file, no lock).

A lockstep simulator logs a state (four topics), the controller and two MAVLink datagrams
on its every tick, so those records are serialised here by hand: their fields' keys come
from the schemas' descriptors, their values' bytes go between them, and proto3's rules are
kept (a scalar whose bits are all zero and an empty vector are left out; a nested message
once set is written even when empty). That costs a third to a half of filling the upb
message and calling SerializeToString, and gives the same bytes (tests/test_log_records.py
holds every record to upb's). The rarer records are upb messages.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.message import Message

from firmware_stub.vehicle import Vehicle
from uuv_hil.model.plant import VehicleState
from uuv_hil.recording import schemas
from uuv_hil.recording.mavlink_frames import MESSAGE_NAMES, FrameHeader

LOG_LEVELS = {"debug": Log.DEBUG, "info": Log.INFO, "warning": Log.WARNING}
LOG_LEVELS |= {"warn": Log.WARNING, "error": Log.ERROR, "fatal": Log.FATAL}
# Rotation world_enu -> world (NED): 180 degrees about (1, 1, 0)/sqrt(2), as x y z w.
_ENU_FROM_NED_XYZW = (0.5**0.5, 0.5**0.5, 0.0, 0.0)
_DOUBLE = struct.Struct("<d")
_ZERO_DOUBLE = bytes(8)  # proto3 leaves a double out when its bits are all zero (not -0.0)


def static_world_tf() -> FrameTransform:
    """/tf world_enu -> world (NED), logged once at the start so viewers place NED data."""
    return FrameTransform(
        parent_frame_id=schemas.FRAME_WORLD_ENU,
        child_frame_id=schemas.FRAME_WORLD,
        rotation=dict(zip("xyzw", _ENU_FROM_NED_XYZW, strict=True)),
    )


def state_message(state: VehicleState) -> Message:
    """/vehicle/state. Repeated fields are extended in place: cheaper than constructor dicts."""
    message = schemas.VehicleStateMsg(time_s=state.time_s, depth_m=state.depth_m)
    message.eta.extend(state.eta.tolist())
    message.nu.extend(state.nu.tolist())
    message.nu_dot.extend(state.nu_dot.tolist())
    message.quaternion.extend(state.quaternion.tolist())
    forces, terms = state.forces, message.forces
    terms.thrust.extend(forces.thrust.tolist())
    terms.damping.extend(forces.damping.tolist())
    terms.restoring.extend(forces.restoring.tolist())
    terms.coriolis.extend(forces.coriolis.tolist())
    terms.current_inertia.extend(forces.current_inertia.tolist())
    message.current_ned_m_s.extend(state.current_ned_m_s.tolist())
    return message


_I64, _LEN, _VARINT = 1, 2, 0  # wire types: a double, length-delimited, a varint
_BYTE = tuple(bytes((n,)) for n in range(0x80))  # the one-byte varints


def _varint(n: int) -> bytes:
    """Base-128 varint of an int below 2**64 (a negative int64 is taken modulo 2**64, as
    protobuf writes it)."""
    if 0 <= n < 0x80:
        return _BYTE[n]
    n &= 0xFFFF_FFFF_FFFF_FFFF
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _tag(message_type: Any, name: str, wire_type: int) -> bytes:
    """A field's tag: its number (from the schema) and wire type."""
    return _varint(message_type.DESCRIPTOR.fields_by_name[name].number << 3 | wire_type)


def _key(message_type: Any, name: str, nbytes: int | None = None) -> bytes:
    """A field's key: a double's (nbytes None), or a length-delimited field's (packed
    doubles, a message) and then its length."""
    if nbytes is None:
        return _tag(message_type, name, _I64)
    return _tag(message_type, name, _LEN) + _varint(nbytes)


def _double(key: bytes, value: float) -> bytes:
    """A double field; proto3 leaves it out when its bits are all zero (not -0.0's)."""
    data = _DOUBLE.pack(value)
    return b"" if data == _ZERO_DOUBLE else key + data


def _packed(key: bytes, data: bytes) -> bytes:
    """Packed doubles, a string or bytes: left out when empty (proto3)."""
    return key + _varint(len(data)) + data if data else b""


def _f8(values: Iterable[float] | np.ndarray) -> bytes:
    """The doubles' little-endian bytes: a repeated double field's packed payload."""
    return np.asarray(values, dtype="<f8").tobytes()


def _f8_list(values: list[float]) -> bytes:
    """`_f8` of a list of floats, without numpy's cost of making an array of it."""
    return struct.pack(f"<{len(values)}d", *values)


def _uint(key: bytes, value: int) -> bytes:
    """An integer field; left out when 0 (proto3)."""
    return key + _varint(value) if value else b""


# /vehicle/state is logged on a lockstep run's every tick. With the model's sizes (eta, nu,
# nu_dot 6, the quaternion 4, five 6-vectors of forces, the current 3) its bytes are its
# values' bytes between fixed keys: half of what `state_message` and upb's SerializeToString
# cost (tests/test_log_records.py holds them to upb's: zeros, -0.0, NaN).
_STATE, _FORCES = schemas.VehicleStateMsg, type(schemas.VehicleStateMsg().forces)
_STATE_TIME, _STATE_DEPTH = _key(_STATE, "time_s"), _key(_STATE, "depth_m")
_ETA, _NU, _NU_DOT = (_key(_STATE, name, 48) for name in ("eta", "nu", "nu_dot"))
_QUATERNION, _CURRENT = _key(_STATE, "quaternion", 32), _key(_STATE, "current_ned_m_s", 24)
_TERMS = [_key(_FORCES, name, 48) for name in _FORCES.DESCRIPTOR.fields_by_name]
_FORCES_KEY = _key(_STATE, "forces", sum(len(key) + 48 for key in _TERMS))
_STATE_SIZES = (6, 6, 6, 4, *(6,) * len(_TERMS), 3)


def state_record(state: VehicleState) -> bytes:
    """/vehicle/state, serialised: `state_message`'s bytes."""
    vectors = (state.eta, state.nu, state.nu_dot, state.quaternion, *state.forces)
    vectors += (state.current_ned_m_s,)
    if tuple(map(len, vectors)) != _STATE_SIZES:
        return state_message(state).SerializeToString()  # not the model's sizes
    data = np.concatenate(vectors, dtype="<f8").tobytes()
    thrust, damping, restoring, coriolis, current_inertia = _TERMS
    return b"".join(
        (
            _double(_STATE_TIME, state.time_s),
            _ETA, data[0:48], _NU, data[48:96], _NU_DOT, data[96:144],
            _QUATERNION, data[144:176],
            _double(_STATE_DEPTH, state.depth_m),
            _FORCES_KEY, thrust, data[176:224], damping, data[224:272],
            restoring, data[272:320], coriolis, data[320:368],
            current_inertia, data[368:416],
            _CURRENT, data[416:440],
        )
    )  # fmt: skip


# /tf (world -> base_link) and /vehicle/pose share a stamp, a position and an attitude.
_TIMESTAMP, _VECTOR3, _QUATERNION_MSG = (
    type(getattr(FrameTransform(), name)) for name in ("timestamp", "translation", "rotation")
)
_SECONDS, _NANOS = (_tag(_TIMESTAMP, name, _VARINT) for name in ("seconds", "nanos"))
# A Vector3's and a Quaternion's double fields (x y z, x y z w) have one-byte tags.
_X, _Y, _Z = (_tag(_VECTOR3, name, _I64)[0] for name in "xyz")
_QX, _QY, _QZ, _QW = (_tag(_QUATERNION_MSG, name, _I64)[0] for name in "xyzw")
_VECTOR3_FIELDS, _QUATERNION_FIELDS = struct.Struct("<BdBdBd"), struct.Struct("<BdBdBdBd")
# Each field with all its double's bits zero, which proto3 leaves out (see _without_zeros).
_VECTOR3_ZEROS, _QUATERNION_ZEROS = (
    tuple(_BYTE[tag] + _ZERO_DOUBLE for tag in tags)
    for tags in ((_X, _Y, _Z), (_QX, _QY, _QZ, _QW))
)
_TF_STAMP, _POSE_STAMP = (_tag(kind, "timestamp", _LEN) for kind in (FrameTransform, PoseInFrame))
_TF_FRAMES = _packed(_tag(FrameTransform, "parent_frame_id", _LEN), schemas.FRAME_WORLD.encode())
_TF_FRAMES += _packed(_tag(FrameTransform, "child_frame_id", _LEN), schemas.FRAME_BODY.encode())
_TRANSLATION, _ROTATION = (_tag(FrameTransform, name, _LEN) for name in ("translation", "rotation"))
_POSE_FRAME = _packed(_tag(PoseInFrame, "frame_id", _LEN), schemas.FRAME_WORLD.encode())
_POSE = _tag(PoseInFrame, "pose", _LEN)
_POSITION, _ORIENTATION = (
    _tag(type(PoseInFrame().pose), name, _LEN) for name in ("position", "orientation")
)
_POSE_KEYS = len(_POSITION) + len(_ORIENTATION) + 2  # and their one-byte lengths


def _without_zeros(fields: bytes, zeros: tuple[bytes, ...]) -> bytes:
    """Tag-and-double fields (9 bytes each, tags not 0) without those that are a tag and
    +0.0's eight zero bytes (proto3 leaves them out; -0.0 stays). Such bytes can only be
    found where a field starts: anywhere else their eight zeros would take in the next
    field's tag, or run past the end."""
    for zero in zeros:
        fields = fields.replace(zero, b"")
    return fields


@lru_cache(maxsize=1024)
def _stamp_field(key: bytes, value: int) -> bytes:
    """`_uint`, remembered: a run's stamps share their seconds, and on a fixed step their
    nanos come round again every second."""
    return _uint(key, value)


def frame_records(state: VehicleState) -> tuple[bytes, bytes]:
    """/tf (world -> base_link) and /vehicle/pose, serialised: the same stamp, position and
    attitude (a foxglove FrameTransform and PoseInFrame with every nested message set).

    Every nested message is under 128 bytes (a stamp 17 at most, a pose 67): its length
    is one byte.
    """
    x, y, z = state.eta[:3].tolist()
    w, qx, qy, qz = state.quaternion.tolist()
    position = _VECTOR3_FIELDS.pack(_X, x, _Y, y, _Z, z)
    if 0.0 in (x, y, z):
        position = _without_zeros(position, _VECTOR3_ZEROS)
    attitude = _QUATERNION_FIELDS.pack(_QX, qx, _QY, qy, _QZ, qz, _QW, w)
    if 0.0 in (qx, qy, qz, w):
        attitude = _without_zeros(attitude, _QUATERNION_ZEROS)
    seconds, nanos = log_stamp(state.time_s)
    stamp = _stamp_field(_SECONDS, seconds) + _stamp_field(_NANOS, nanos)
    stamp_n, position_n, attitude_n = _BYTE[len(stamp)], _BYTE[len(position)], _BYTE[len(attitude)]
    pose = (_POSITION, position_n, position, _ORIENTATION, attitude_n, attitude)
    pose_n = _BYTE[_POSE_KEYS + len(position) + len(attitude)]
    tf = (_TF_STAMP, stamp_n, stamp, _TF_FRAMES, _TRANSLATION, position_n, position)
    return b"".join((*tf, _ROTATION, attitude_n, attitude)), b"".join(
        (_POSE_STAMP, stamp_n, stamp, _POSE_FRAME, _POSE, pose_n, *pose)
    )


def log_stamp(time_s: float) -> tuple[int, int]:
    """(seconds, nanos) of the log time of time_s, for a message's timestamp field."""
    return divmod(schemas.log_time_ns(time_s), 1_000_000_000)


def summary_record(summary: dict) -> dict[str, str]:
    """Strings as they are, everything else as JSON (so `checks` stays structured)."""
    return {
        str(k): v if isinstance(v, str) else json.dumps(v, default=str) for k, v in summary.items()
    }


_THRUSTERS, _CONTROLLER = schemas.ThrusterOutputsMsg, schemas.ControllerStateMsg
_THRUSTERS_TIME, _CONTROLLER_TIME = _key(_THRUSTERS, "time_s"), _key(_CONTROLLER, "time_s")
_COMMANDED, _ACTUAL, _PWM_COMMANDED, _PWM_ACTUAL = (
    _tag(_THRUSTERS, name, _LEN)
    for name in ("commanded_n", "actual_n", "pwm_commanded_us", "pwm_actual_us")
)
_REFERENCE, _ERROR, _WRENCH = (
    _tag(_CONTROLLER, name, _LEN) for name in ("reference_eta", "error_eta", "wrench")
)


def thruster_record(
    state: VehicleState, vehicle: Vehicle | None, pwm_us: np.ndarray | None
) -> bytes:
    """/vehicle/thrusters, serialised: commanded and actual forces, and their PWM when the
    vehicle's thrust curve is known. The commanded PWM is the caller's when given (it has
    usually computed it already), so the curve is inverted only for the actual forces."""
    pwm_commanded = b"" if pwm_us is None else _f8(pwm_us)
    pwm_actual = b""
    if vehicle is not None:
        curve = vehicle.thrust_curve
        commanded, actual = state.thrust_commanded_n.tolist(), state.thrust_actual_n.tolist()
        pwm_actual = _f8_list(curve.pwm_values(actual))
        if pwm_us is None:  # the same as the actual's when no lag holds them apart
            same = commanded == actual
            pwm_commanded = pwm_actual if same else _f8_list(curve.pwm_values(commanded))
    return b"".join(
        (
            _double(_THRUSTERS_TIME, state.time_s),
            _packed(_COMMANDED, _f8(state.thrust_commanded_n)),
            _packed(_ACTUAL, _f8(state.thrust_actual_n)),
            _packed(_PWM_COMMANDED, pwm_commanded),
            _packed(_PWM_ACTUAL, pwm_actual),
        )
    )


def controller_record(
    time_s: float,
    reference_eta: Sequence[float] | np.ndarray,
    error_eta: Sequence[float] | np.ndarray,
    wrench: Sequence[float] | np.ndarray,
) -> bytes:
    """/controller/state, serialised: reference eta, error eta and demanded body wrench."""
    return b"".join(
        (
            _double(_CONTROLLER_TIME, time_s),
            _packed(_REFERENCE, _f8(reference_eta)),
            _packed(_ERROR, _f8(error_eta)),
            _packed(_WRENCH, _f8(wrench)),
        )
    )


# /mavlink/*: one record per frame. A frame's header fields are bytes (seq, sysid, compid;
# the version 0 .. 2), so their fields are looked up; so are a known message's id and name,
# and the direction.
_FRAME = schemas.MavlinkFrameMsg
_FRAME_TIME = _key(_FRAME, "time_s")
_RAW, _NAME, _DIRECTION = (_tag(_FRAME, name, _LEN) for name in ("raw", "name", "direction"))
_MSGID, _ENDPOINT = _tag(_FRAME, "msgid", _VARINT), _tag(_FRAME, "endpoint", _VARINT)
_SEQ, _SYSID, _COMPID, _VERSION = (
    tuple(_uint(_tag(_FRAME, name, _VARINT), value) for value in range(256))
    for name in ("seq", "sysid", "compid", "mavlink_version")
)
_DIRECTIONS = {name: _packed(_DIRECTION, name.encode()) for name in schemas.TOPIC_MAVLINK}
_KNOWN_IDS = {
    msgid: _uint(_MSGID, msgid) + _packed(_NAME, name.encode())
    for msgid, name in MESSAGE_NAMES.items()
}


def mavlink_records(
    time_s: float, direction: str, endpoint: int, frames: Iterable[FrameHeader]
) -> list[bytes]:
    """/mavlink/* records (MavlinkFrame), serialised, of frames sent one way at time_s on
    one endpoint (the link's index): each frame's bytes and header fields."""
    stamp = _double(_FRAME_TIME, time_s)
    direction_field = _DIRECTIONS.get(direction) or _packed(_DIRECTION, direction.encode())
    endpoint_field = _uint(_ENDPOINT, endpoint)
    records = []
    for frame in frames:
        version = frame.version
        ids = _KNOWN_IDS.get(frame.msgid) if version else None
        if ids is None:  # not a whole frame, or an id the dialect does not know
            ids = _uint(_MSGID, frame.msgid) + _packed(_NAME, frame.name.encode())
        records.append(
            b"".join(
                (
                    stamp,
                    _packed(_RAW, frame.raw),
                    ids,
                    _SYSID[frame.sysid],
                    _COMPID[frame.compid],
                    _SEQ[frame.seq],
                    direction_field,
                    _VERSION[version],
                    endpoint_field,
                )
            )
        )
    return records


def log_message(time_s: float, level: str, text: str, source: str) -> Log:
    """/events: a foxglove Log at the log time of time_s; level debug .. fatal."""
    if level.lower() not in LOG_LEVELS:
        raise ValueError(f"level must be one of {', '.join(LOG_LEVELS)}, got {level!r}")
    message = Log(level=LOG_LEVELS[level.lower()], message=text, name=source)
    message.timestamp.seconds, message.timestamp.nanos = log_stamp(time_s)
    return message
