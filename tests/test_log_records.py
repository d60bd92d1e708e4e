"""The records serialised by hand (`encoding.state_record`, `frame_records`,
`thruster_record`, `controller_record`, `mavlink_records`) are byte for byte what upb's
SerializeToString makes of the messages the Recorder used to fill (built here as it did)."""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.message import Message
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.signing import SigningKey, key_from_passphrase, new_signing, sign
from firmware_stub.vehicle import Vehicle, load_vehicle
from tests.conftest import VEHICLES
from uuv_hil.model.dynamics import ForceTerms
from uuv_hil.model.plant import VehicleState
from uuv_hil.recording import schemas
from uuv_hil.recording.encoding import (
    controller_record,
    frame_records,
    log_stamp,
    mavlink_records,
    state_message,
    state_record,
    thruster_record,
)
from uuv_hil.recording.mavlink_frames import FrameHeader, split_frames

NAN_BITS = (0x7FF8_0000_0000_0001, 0xFFF8_0000_0000_0000, 0x7FF0_0000_0000_0001)  # payloads
SPECIAL = (0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, -5e-324, 2.2e-308)
SPECIAL += tuple(struct.unpack("<d", struct.pack("<Q", bits))[0] for bits in NAN_BITS)
VARINT_EDGES = (0, 1, 127, 128, 255, 16383, 16384)


def _doubles(rng: np.random.Generator, n: int) -> np.ndarray:
    """n doubles of every magnitude, often one proto3 treats specially (0.0 is left out,
    -0.0 is not), a subnormal or a non-finite one (NaNs with payloads too)."""
    values = rng.normal(0.0, 1.0, n) * 10.0 ** rng.integers(-8, 9, n)
    special = rng.random(n) < 0.25
    values[special] = [SPECIAL[i] for i in rng.integers(0, len(SPECIAL), int(special.sum()))]
    return values


def _state(rng: np.random.Generator, thrusters: int = 4) -> VehicleState:
    forces = _doubles(rng, 30).reshape(5, 6)  # rows of one array, as the plant hands them on
    commanded = _doubles(rng, thrusters)
    return VehicleState(
        time_s=float(_doubles(rng, 1)[0]),
        eta=_doubles(rng, 6),
        nu=_doubles(rng, 6),
        nu_dot=_doubles(rng, 6),
        quaternion=_doubles(rng, 4),
        thrust_commanded_n=commanded,
        # as often as not the same forces (no thruster lag), the log's shortcut
        thrust_actual_n=commanded.copy() if rng.random() < 0.5 else _doubles(rng, thrusters),
        forces=ForceTerms(*forces),
        current_ned_m_s=_doubles(rng, 3),
    )


def test_state_records_are_upbs_bytes() -> None:
    rng = np.random.default_rng(31)
    for _ in range(3000):
        state = _state(rng)
        assert state_record(state) == state_message(state).SerializeToString()


def test_other_sizes_fall_back_to_protobufs_layout() -> None:
    state = _state(np.random.default_rng(32))
    for changed in (
        dataclasses.replace(state, eta=state.eta[:5]),
        dataclasses.replace(state, quaternion=np.concatenate([state.quaternion, [1.0, 2.0]])),
        dataclasses.replace(state, current_ned_m_s=np.zeros(0)),
        # as many doubles as the model's, laid out otherwise
        dataclasses.replace(state, eta=np.zeros(7), current_ned_m_s=np.ones(2)),
    ):
        assert state_record(changed) == state_message(changed).SerializeToString()


def frame_messages(state: VehicleState) -> tuple[FrameTransform, PoseInFrame]:
    """/tf and /vehicle/pose as the Recorder built them: nested scalars set in place."""
    tf = FrameTransform(parent_frame_id=schemas.FRAME_WORLD, child_frame_id=schemas.FRAME_BODY)
    pose = PoseInFrame(frame_id=schemas.FRAME_WORLD)
    stamp, pose_stamp = tf.timestamp, pose.timestamp
    p, pose_p = tf.translation, pose.pose.position
    q, pose_q = tf.rotation, pose.pose.orientation
    stamp.seconds, stamp.nanos = pose_stamp.seconds, pose_stamp.nanos = log_stamp(state.time_s)
    p.x, p.y, p.z = pose_p.x, pose_p.y, pose_p.z = state.eta[:3].tolist()
    q.w, q.x, q.y, q.z = pose_q.w, pose_q.x, pose_q.y, pose_q.z = state.quaternion.tolist()
    return tf, pose


def _upb_frames(state: VehicleState) -> tuple[bytes, bytes]:
    tf, pose = frame_messages(state)
    return tf.SerializeToString(), pose.SerializeToString()


def test_frame_records_are_upbs_bytes() -> None:
    """Zeros (left out), -0.0 (kept), all-zero vectors (an empty nested message, still
    written), times before the log epoch (a negative int64 stamp) and on the second."""
    rng = np.random.default_rng(33)
    times = (0.0, -0.0, 1.0, -1.0, 1e-9, -5e8, -946_684_800.0, -946_684_801.5, 3e9)
    for i in range(4000):
        state = _state(rng)
        time_s = state.time_s if math.isfinite(state.time_s) else times[i % len(times)]
        state = dataclasses.replace(state, time_s=time_s)
        if i % 7 == 0:
            state = dataclasses.replace(state, eta=np.zeros(6), quaternion=-np.zeros(4))
        assert frame_records(state) == _upb_frames(state)
    # A longer eta gives its first three; an unloggable time, eta or quaternion fails alike.
    state = dataclasses.replace(_state(rng), time_s=2.5)
    longer = dataclasses.replace(state, eta=np.ones(9))
    assert frame_records(longer) == _upb_frames(longer)
    for bad in (
        dataclasses.replace(state, time_s=math.nan),
        dataclasses.replace(state, eta=np.ones(2)),
        dataclasses.replace(state, quaternion=np.ones(3)),
    ):
        with pytest.raises(ValueError):
            _upb_frames(bad)
        with pytest.raises(ValueError):
            frame_records(bad)


def thruster_outputs(
    state: VehicleState, vehicle: Vehicle | None, pwm_us: np.ndarray | None
) -> Message:
    """/vehicle/thrusters as the Recorder built it (numpy's inverse of the thrust curve)."""
    message = schemas.ThrusterOutputsMsg(time_s=state.time_s)
    commanded, actual = state.thrust_commanded_n.tolist(), state.thrust_actual_n.tolist()
    message.commanded_n.extend(commanded)
    message.actual_n.extend(actual)
    pwm_commanded = None if pwm_us is None else np.asarray(pwm_us, dtype=float).tolist()
    if vehicle is not None:
        curve = vehicle.thrust_curve
        pwm_actual = curve.pwm(state.thrust_actual_n).tolist()
        message.pwm_actual_us.extend(pwm_actual)
        if pwm_commanded is None:
            same = commanded == actual
            pwm_commanded = pwm_actual if same else curve.pwm(state.thrust_commanded_n).tolist()
    if pwm_commanded is not None:
        message.pwm_commanded_us.extend(pwm_commanded)
    return message


def test_thruster_records_are_upbs_bytes() -> None:
    """Every vehicle's curve and none; 0 .. 17 thrusters (16 doubles need a two-byte
    length); commanded PWM given (floats or ints, any length) or not."""
    rng = np.random.default_rng(34)
    vehicles = [None, *(load_vehicle(path) for path in sorted(VEHICLES.glob("*.toml")))]
    for i in range(4000):
        n = (0, 1, 4, 6, 8, 15, 16, 17)[i % 8]
        state, vehicle = _state(rng, n), vehicles[i % len(vehicles)]
        pwm_us = None
        if i % 3 == 1:
            pwm_us = _doubles(rng, n)
        elif i % 3 == 2:
            pwm_us = rng.integers(1100, 1901, int(rng.integers(0, 9)))
        expected = thruster_outputs(state, vehicle, pwm_us).SerializeToString()
        assert thruster_record(state, vehicle, pwm_us) == expected


def controller_message(time_s: float, *vectors: Sequence[float] | np.ndarray) -> Message:
    """/controller/state as the Recorder built it (reference eta, error eta, wrench)."""
    reference_eta, error_eta, wrench = vectors
    message = schemas.ControllerStateMsg(time_s=time_s)
    message.reference_eta.extend(np.asarray(reference_eta, dtype=float).tolist())
    message.error_eta.extend(np.asarray(error_eta, dtype=float).tolist())
    message.wrench.extend(np.asarray(wrench, dtype=float).tolist())
    return message


def test_controller_records_are_upbs_bytes() -> None:
    """Vectors of 0 .. 17 doubles, as arrays, lists of floats or lists of ints."""
    rng = np.random.default_rng(35)
    for i in range(4000):
        time_s = float(_doubles(rng, 1)[0])
        vectors = [_doubles(rng, (6, 0, 1, 3, 16, 17)[(i + k) % 6]) for k in range(3)]
        if i % 4 == 1:
            vectors = [v.tolist() for v in vectors]
        elif i % 4 == 2:
            vectors = [rng.integers(-1000, 1000, len(v)).tolist() for v in vectors]
        expected = controller_message(time_s, *vectors).SerializeToString()
        assert controller_record(time_s, *vectors) == expected


def _frame_message(
    message: Message, time_s: float, direction: str, endpoint: int, frame: FrameHeader
) -> bytes:
    """A /mavlink/* record as the Recorder made it: one message filled in place per frame."""
    message.time_s, message.direction, message.endpoint = time_s, direction, endpoint
    message.raw, message.msgid, message.name = frame.raw, frame.msgid, frame.name
    message.sysid, message.compid, message.seq = frame.sysid, frame.compid, frame.seq
    message.mavlink_version = frame.version
    return message.SerializeToString()


def _raw_frame(rng: np.random.Generator, version: int, msgid: int, signed: bool) -> bytes:
    """A frame's bytes by hand (any msgid, header byte and payload length; the CRC and
    signature are noise: the log does not check them)."""
    seq, sysid, compid = (int(rng.choice(VARINT_EDGES[:5])) for _ in range(3))
    payload = rng.bytes(int(rng.integers(0, 256)))
    tail = rng.bytes(2 + (13 if signed else 0))
    if version == 1:
        return bytes((0xFE, len(payload), seq, sysid, compid, msgid & 0xFF)) + payload + tail
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), int(signed), 0, seq, sysid, compid,
                       msgid & 0xFFFF, msgid >> 16)  # fmt: skip
    return head + payload + tail


def _pymavlink_frames() -> list[bytes]:
    """Real frames: MAVLink 1 and 2, signed, and the ones the log turns into events."""
    frames = []
    encoder = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for version in (1, 2):
        for message in (
            mavlink.MAVLink_heartbeat_message(12, 3, 209, 19, 4, 3),
            mavlink.MAVLink_statustext_message(4, b"Leak detected", 0, 0),
            mavlink.MAVLink_hil_actuator_controls_message(7, [0.5] * 16, 1, 0),
            mavlink.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 0),  # trailing zeros trimmed
        ):
            frames.append(bytes(message.pack(encoder, force_mavlink1=version == 1)))
    signed = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sign(signed, new_signing(SigningKey(Path("k"), key_from_passphrase("k"))))
    frames.append(bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(signed)))
    return frames


def test_mavlink_records_are_upbs_bytes() -> None:
    """Datagrams of real and hand-made frames (msgids past 127, known to the dialect or not,
    every varint edge of the header fields), bytes that are no frame, both directions,
    endpoints 0 and more."""
    rng = np.random.default_rng(36)
    real = _pymavlink_frames()
    assert {frame.version for frame in split_frames(b"".join(real))} == {1, 2}
    known = (mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS, max(mavlink.mavlink_map))
    msgids = (*VARINT_EDGES, 2**24 - 1, *known)  # 16384 .. 2**24 - 1: three bytes
    endpoints = (*VARINT_EDGES, 2**32 - 1)
    message = schemas.MavlinkFrameMsg()
    for i in range(3000):
        parts = [real[k] for k in rng.integers(0, len(real), int(rng.integers(0, 3)))]
        for _ in range(int(rng.integers(0, 3))):
            version, signed = int(rng.integers(1, 3)), bool(rng.random() < 0.3)
            msgid = int(rng.choice(msgids)) if rng.random() < 0.7 else int(rng.integers(0, 2**24))
            parts.append(_raw_frame(rng, version, msgid if version == 2 else msgid & 0xFF, signed))
        if i % 5 == 0:  # no frame: one byte, 128 bytes (two-byte length), 16384 (three)
            parts.insert(int(rng.integers(0, len(parts) + 1)), b"\x00" * (1, 128, 16384)[i % 3])
        frames = split_frames(b"".join(parts))
        time_s = float(_doubles(rng, 1)[0])
        direction = ("to_vehicle", "from_vehicle")[i % 2]
        endpoint = endpoints[i % len(endpoints)]
        expected = [_frame_message(message, time_s, direction, endpoint, f) for f in frames]
        assert mavlink_records(time_s, direction, endpoint, frames) == expected
