"""The lockstep tick's fast frames are byte for byte what pymavlink packs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub import codec
from firmware_stub.codec import FramePacker, pack_message
from firmware_stub.signing import SigningKey, key_from_passphrase, new_signing, sign
from firmware_stub.vehicle import load_vehicle
from tests.conftest import VEHICLES
from uuv_hil.hil.lockstep import TickPacker, state_messages
from uuv_hil.model.plant import Motion, Plant
from uuv_hil.transport.link import frame_parser


def _random_plants(n: int, kinematics: str = "full"):
    """A tumbling, drifting thesis vehicle (seeded), yielded at n + 1 random instants, at
    rest first (all-zero fields, trailing zeros trimmed)."""
    rng = np.random.default_rng(3)
    plant = Plant(load_vehicle(VEHICLES / "thesis_uuv.toml"), dt_s=1e-3, kinematics=kinematics)
    yield plant
    for _ in range(n):
        plant.x[:3] = rng.normal(0.0, 50.0, 3)
        q = rng.normal(size=4)
        plant.x[3:7] = q / np.linalg.norm(q) if kinematics == "full" else (*q[:3], 0.0)
        plant.x[7:13] = rng.normal(0.0, [2, 2, 2, 3, 3, 3])
        plant.command_thrust(rng.uniform(-40, 40, 4))
        plant.advance(rng.choice([0.0, 1e-3]))  # a fresh force-terms evaluation or the step's
        yield plant


def _random_states(n: int) -> list:
    return [Motion.of(plant.state()) for plant in _random_plants(n)]


@pytest.mark.parametrize("kinematics", ["full", "thesis"])
def test_the_motion_a_tick_sends_is_the_snapshots(kinematics: str) -> None:
    """`Plant.motion` (sent before the snapshot is built) is the snapshot's, bit for bit."""
    for plant in _random_plants(200, kinematics):
        motion = plant.motion()
        assert motion == Motion.of(plant.state())
        assert all(type(v) is float for part in motion[1:] for v in part)


def test_tick_frames_are_pymavlinks_bytes_with_advancing_sequence() -> None:
    fast, reference = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 1, 1)
    packer = TickPacker(fast)
    for i, state in enumerate(_random_states(300)):
        time_usec = 20_000 * i + 7
        expected = [pack_message(m, reference) for m in state_messages(state, time_usec)]
        assert packer.pack(state, time_usec) == expected
    assert fast.seq == reference.seq == (2 * 301) % 256


@pytest.mark.parametrize(
    "message",
    [
        mavlink.MAVLink_local_position_ned_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        mavlink.MAVLink_local_position_ned_message(2**32 - 1, -1e30, 3.5, 0.0, 0.0, 0.0, 0.0),
        mavlink.MAVLink_hil_actuator_controls_message(2**63, [0.5] + [0.0] * 15, 128, 1),
    ],
)
def test_frame_packer_matches_pymavlink_and_parses(message) -> None:
    fast, reference = mavlink.MAVLink(None, 7, 191), mavlink.MAVLink(None, 7, 191)
    fast.seq = reference.seq = 255  # wraps to 0
    values = message.unpacker.unpack(message.unpacker.pack(*_wire_values(message)))
    frame = FramePacker(type(message), fast).pack(*values)
    assert frame == pack_message(message, reference) and fast.seq == 0
    (parsed,) = frame_parser().parse_buffer(frame)
    assert parsed.get_type() == message.get_type()


def _wire_values(message) -> list:
    values = []
    for name in message.ordered_fieldnames:
        value = getattr(message, name)
        values += value if isinstance(value, list) else [value]
    return values


def test_signed_links_pack_through_pymavlink() -> None:
    encoder = mavlink.MAVLink(None, 1, 1)
    sign(encoder, new_signing(SigningKey(Path("test.key"), key_from_passphrase("test"))))
    with pytest.raises(ValueError, match="unsigned"):
        FramePacker(mavlink.MAVLink_local_position_ned_message, encoder)
    frames = TickPacker(encoder).pack(_random_states(1)[1], 20_000)
    assert all(f[2] & mavlink.MAVLINK_IFLAG_SIGNED for f in frames)


@pytest.mark.parametrize("fastcrc", [True, False])
def test_frame_checksums_with_and_without_fastcrc(fastcrc: bool, monkeypatch) -> None:
    """pymavlink computes CRCs with fastcrc when installed, else in Python: both agree."""
    if not fastcrc:
        monkeypatch.setattr(codec, "mcrf4xx", None)
    elif codec.mcrf4xx is None:
        pytest.skip("fastcrc is not installed")
    message = mavlink.MAVLink_hil_actuator_controls_message(
        20_000, [0.5, -0.25] + [0.0] * 14, 128, 1
    )
    fast, reference = mavlink.MAVLink(None, 255, 191), mavlink.MAVLink(None, 255, 191)
    frame = FramePacker(type(message), fast).pack(*_wire_values(message))
    assert frame == pack_message(message, reference)
    (decoded,) = codec.decode_frames(frame)
    assert decoded.controls == message.controls
    assert codec.decode_frames(frame[:-1] + bytes([frame[-1] ^ 1])) is None  # a bad CRC


def test_int16_fields_round_and_clamp_like_int16_of_each() -> None:
    """HIL_STATE_QUATERNION's cm/s and mG fields: rounded, clamped to int16 only when out of
    range (the fast common case and the clamped one give `int16` of each value)."""
    rng = np.random.default_rng(5)
    for _ in range(2000):
        values = (rng.normal(0.0, 1.0, 6) * rng.choice([1.0, 1e2, 1e4], 6)).tolist()
        scale = float(rng.choice([100.0, codec.MG_PER_M_S2]))
        assert codec.int16s(values, scale) == [codec.int16(v * scale) for v in values]
    assert codec.int16s([400.0, -400.0, 1.234, 0.005, -0.005, 327.67], 100) == [
        32767, -32768, 123, 0, 0, 32767
    ]  # fmt: skip
