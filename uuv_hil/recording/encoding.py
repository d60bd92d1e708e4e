"""The protobuf messages of a run log, built from the run's values (no file, no lock).

Repeated fields are extended and nested scalars set in place: several times cheaper than
constructor dicts or CopyFrom, and a lockstep tick logs four of these.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.message import Message

from firmware_stub.vehicle import Vehicle
from uuv_hil.model.plant import VehicleState
from uuv_hil.recording import schemas

LOG_LEVELS = {"debug": Log.DEBUG, "info": Log.INFO, "warning": Log.WARNING}
LOG_LEVELS |= {"warn": Log.WARNING, "error": Log.ERROR, "fatal": Log.FATAL}
# Rotation world_enu -> world (NED): 180 degrees about (1, 1, 0)/sqrt(2), as x y z w.
_ENU_FROM_NED_XYZW = (0.5**0.5, 0.5**0.5, 0.0, 0.0)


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


def _varint(n: int) -> bytes:
    """Base-128 varint of a non-negative int (protobuf wire format)."""
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _key(message_type: Any, name: str, nbytes: int | None = None) -> bytes:
    """A field's key: a double's (nbytes None), or a length-delimited field's (packed
    doubles, a message) and then its length."""
    number = message_type.DESCRIPTOR.fields_by_name[name].number
    if nbytes is None:
        return _varint(number << 3 | 1)
    return _varint(number << 3 | 2) + _varint(nbytes)


# /vehicle/state is logged on a lockstep run's every tick. With the model's sizes (eta, nu,
# nu_dot 6, the quaternion 4, five 6-vectors of forces, the current 3) its bytes are its
# values' bytes between fixed keys: half of what `state_message` and upb's SerializeToString
# cost (tests/test_log_records.py holds them to upb's: zeros, -0.0, NaN).
_STATE, _FORCES = schemas.VehicleStateMsg, type(schemas.VehicleStateMsg().forces)
_DOUBLE = struct.Struct("<d")
_ZERO_DOUBLE = bytes(8)  # proto3 leaves a double out when its bits are all zero (not -0.0)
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
    time_s, depth_m = _DOUBLE.pack(state.time_s), _DOUBLE.pack(state.depth_m)
    thrust, damping, restoring, coriolis, current_inertia = _TERMS
    return b"".join(
        (
            b"" if time_s == _ZERO_DOUBLE else _STATE_TIME + time_s,
            _ETA, data[0:48], _NU, data[48:96], _NU_DOT, data[96:144],
            _QUATERNION, data[144:176],
            b"" if depth_m == _ZERO_DOUBLE else _STATE_DEPTH + depth_m,
            _FORCES_KEY, thrust, data[176:224], damping, data[224:272],
            restoring, data[272:320], coriolis, data[320:368],
            current_inertia, data[368:416],
            _CURRENT, data[416:440],
        )
    )  # fmt: skip


def frame_messages(state: VehicleState) -> tuple[FrameTransform, PoseInFrame]:
    """/tf (world -> base_link) and /vehicle/pose: the same stamp, position and attitude.

    The scalar fields of the nested messages are set directly: several times cheaper than
    constructor dicts or CopyFrom.
    """
    tf = FrameTransform(parent_frame_id=schemas.FRAME_WORLD, child_frame_id=schemas.FRAME_BODY)
    pose = PoseInFrame(frame_id=schemas.FRAME_WORLD)
    stamp, pose_stamp = tf.timestamp, pose.timestamp
    p, pose_p = tf.translation, pose.pose.position
    q, pose_q = tf.rotation, pose.pose.orientation
    stamp.seconds, stamp.nanos = pose_stamp.seconds, pose_stamp.nanos = log_stamp(state.time_s)
    p.x, p.y, p.z = pose_p.x, pose_p.y, pose_p.z = state.eta[:3].tolist()
    q.w, q.x, q.y, q.z = pose_q.w, pose_q.x, pose_q.y, pose_q.z = state.quaternion.tolist()
    return tf, pose


def log_stamp(time_s: float) -> tuple[int, int]:
    """(seconds, nanos) of the log time of time_s, for a message's timestamp field."""
    return divmod(schemas.log_time_ns(time_s), 1_000_000_000)


def summary_record(summary: dict) -> dict[str, str]:
    """Strings as they are, everything else as JSON (so `checks` stays structured)."""
    return {
        str(k): v if isinstance(v, str) else json.dumps(v, default=str) for k, v in summary.items()
    }


def thruster_outputs(
    state: VehicleState, vehicle: Vehicle | None, pwm_us: np.ndarray | None
) -> Message:
    """/vehicle/thrusters. The commanded PWM is the caller's when given (it has usually
    computed it already), so the thrust curve is inverted only for the actual forces."""
    message = schemas.ThrusterOutputsMsg(time_s=state.time_s)
    commanded, actual = state.thrust_commanded_n.tolist(), state.thrust_actual_n.tolist()
    message.commanded_n.extend(commanded)
    message.actual_n.extend(actual)
    pwm_commanded = None if pwm_us is None else np.asarray(pwm_us, dtype=float).tolist()
    if vehicle is not None:
        curve = vehicle.thrust_curve
        pwm_actual = curve.pwm(state.thrust_actual_n).tolist()
        message.pwm_actual_us.extend(pwm_actual)
        if pwm_commanded is None:  # the same as the actual's when no lag holds them apart
            same = commanded == actual
            pwm_commanded = pwm_actual if same else curve.pwm(state.thrust_commanded_n).tolist()
    if pwm_commanded is not None:
        message.pwm_commanded_us.extend(pwm_commanded)
    return message


def controller_message(
    time_s: float,
    reference_eta: Sequence[float] | np.ndarray,
    error_eta: Sequence[float] | np.ndarray,
    wrench: Sequence[float] | np.ndarray,
) -> Message:
    """/controller/state: reference eta, error eta and demanded body wrench."""
    message = schemas.ControllerStateMsg(time_s=time_s)
    message.reference_eta.extend(np.asarray(reference_eta, dtype=float).tolist())
    message.error_eta.extend(np.asarray(error_eta, dtype=float).tolist())
    message.wrench.extend(np.asarray(wrench, dtype=float).tolist())
    return message


def log_message(time_s: float, level: str, text: str, source: str) -> Log:
    """/events: a foxglove Log at the log time of time_s; level debug .. fatal."""
    if level.lower() not in LOG_LEVELS:
        raise ValueError(f"level must be one of {', '.join(LOG_LEVELS)}, got {level!r}")
    message = Log(level=LOG_LEVELS[level.lower()], message=text, name=source)
    message.timestamp.seconds, message.timestamp.nanos = log_stamp(time_s)
    return message
