"""The lockstep tick's frames decoded without pymavlink's parser are pymavlink's messages, and
everything else is left to pymavlink (firmware_stub.codec.decode_frames)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import (
    FramePacker,
    answer_of,
    decode_answer,
    decode_datagram,
    decode_frames,
    decode_tick,
    decode_tick_datagram,
)
from firmware_stub.signing import SigningKey, key_from_passphrase, new_signing, sign
from uuv_hil.transport.link import frame_parser

TICK_MESSAGES = (
    mavlink.MAVLink_heartbeat_message,
    mavlink.MAVLink_local_position_ned_message,
    mavlink.MAVLink_hil_state_quaternion_message,
    mavlink.MAVLink_hil_actuator_controls_message,
)


def _everything(msg: mavlink.MAVLink_message) -> list:
    """Every attribute of a decoded message, header and raw bytes included; repr compares
    floats bit for bit and NaN equal to NaN."""
    attributes = dict(vars(msg), _header=vars(msg._header))
    return sorted((name, repr(value)) for name, value in attributes.items())


def _random_frame(
    rng: np.random.Generator, message_class: type, sender: tuple[int, int] | None = None
) -> bytes:
    """A frame of random payload bytes (any bit pattern: NaN, inf, subnormals) from sender
    (system, component; random if None), the payload's tail zeroed at random so that
    MAVLink 2 trims it."""
    size = message_class.unpacker.size
    payload = bytearray(rng.integers(0, 256, size, dtype=np.uint8).tobytes())
    zeros = int(rng.integers(0, size + 1)) if rng.random() < 0.5 else 0
    payload[size - zeros :] = bytes(zeros)
    encoder = mavlink.MAVLink(None, *(sender or rng.integers(0, 256, 2).tolist()))
    encoder.seq = int(rng.integers(0, 256))
    return FramePacker(message_class, encoder).pack(*message_class.unpacker.unpack(payload))


def test_random_tick_frames_decode_exactly_as_pymavlink_decodes_them() -> None:
    rng = np.random.default_rng(16)
    for _ in range(2000):
        n = int(rng.integers(1, 4))
        classes = [TICK_MESSAGES[i] for i in rng.integers(0, len(TICK_MESSAGES), n)]
        datagram = b"".join(_random_frame(rng, c) for c in classes)
        fast = decode_frames(datagram)
        expected = frame_parser().parse_buffer(datagram)
        assert [m.get_type() for m in expected] == [c.msgname for c in classes]
        assert [_everything(m) for m in fast] == [_everything(m) for m in expected]


def _tick_frame(**fields: float) -> bytes:
    msg = mavlink.MAVLink_local_position_ned_message(1, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    return bytes(msg.pack(mavlink.MAVLink(None, 1, 1), **fields))


def _signed_frame() -> bytes:
    encoder = mavlink.MAVLink(None, 1, 1)
    sign(encoder, new_signing(SigningKey(Path("test.key"), key_from_passphrase("test"))))
    return bytes(mavlink.MAVLink_local_position_ned_message(1, 2, 3, 4, 5, 6, 7).pack(encoder))


def _other_message() -> bytes:
    return bytes(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(mavlink.MAVLink(None)))


def _bad_crc() -> bytes:
    frame = bytearray(_tick_frame())
    frame[-1] ^= 0x01
    return bytes(frame)


@pytest.mark.parametrize(
    "datagram",
    [
        pytest.param(b"", id="empty"),
        pytest.param(_tick_frame(force_mavlink1=True), id="mavlink1"),
        pytest.param(_signed_frame(), id="signed"),
        pytest.param(_other_message(), id="other-message"),
        pytest.param(_tick_frame() + _other_message(), id="tick-then-other"),
        pytest.param(_bad_crc(), id="bad-crc"),
        pytest.param(_tick_frame()[:-3], id="partial"),
        pytest.param(_tick_frame() + _tick_frame()[:5], id="trailing-partial"),
        pytest.param(b"\x00\x55" + _tick_frame(), id="garbage-prefix"),
        pytest.param(_tick_frame()[:2] + b"\x04" + _tick_frame()[3:], id="unknown-incompat"),
    ],
)
def test_what_is_not_a_whole_unsigned_tick_frame_goes_to_pymavlink(datagram: bytes) -> None:
    assert decode_frames(datagram) is None
    parser = frame_parser()
    assert decode_datagram(parser, datagram) is None
    assert parser.total_bytes_received == 0  # untouched: pymavlink parses it from scratch


def test_decode_datagram_counts_as_pymavlink_and_leaves_signed_parsers_alone() -> None:
    datagram = _tick_frame() + _tick_frame()
    fast, reference = frame_parser(), frame_parser()
    assert len(decode_datagram(fast, datagram)) == len(reference.parse_buffer(datagram)) == 2
    counters = ("total_bytes_received", "total_packets_received", "total_receive_errors")
    assert [getattr(fast, c) for c in counters] == [getattr(reference, c) for c in counters]
    signed = frame_parser(new_signing(SigningKey(Path("k"), key_from_passphrase("k"))))
    assert decode_datagram(signed, datagram) is None  # it refuses unsigned frames: its call
    busy = frame_parser()
    busy.parse_char(datagram[:4])  # an earlier datagram's bytes still in its buffer
    assert decode_datagram(busy, datagram) is None


def test_a_random_tick_decodes_to_its_payloads_and_pymavlinks_messages() -> None:
    """`decode_tick`: the payloads' values as pymavlink reads them, the messages as it makes
    them, and the parser counted as if it had parsed the datagram."""
    rng = np.random.default_rng(17)
    position, state = TICK_MESSAGES[1], TICK_MESSAGES[2]
    for _ in range(500):
        sysid, compid = rng.integers(0, 256, 2).tolist()
        datagram = _random_frame(rng, position, (sysid, compid)) + _random_frame(
            rng, state, (sysid, compid)
        )
        expected = frame_parser().parse_buffer(datagram)
        fast, reference = frame_parser(), frame_parser()
        tick = decode_tick_datagram(fast, datagram, sysid)
        reference.parse_buffer(datagram)
        assert fast.total_packets_received == reference.total_packets_received == 2
        assert fast.total_bytes_received == reference.total_bytes_received
        assert [_everything(m) for m in tick.messages()] == [_everything(m) for m in expected]
        lpn, hsq = expected
        got = [tick.time_usec, tick.position_ned, tick.velocity_ned, tick.quaternion, tick.rates]
        want = [
            hsq.time_usec,
            (lpn.x, lpn.y, lpn.z),
            (lpn.vx, lpn.vy, lpn.vz),
            tuple(hsq.attitude_quaternion),
            (hsq.rollspeed, hsq.pitchspeed, hsq.yawspeed),
        ]
        assert repr(got) == repr(want)
        assert decode_tick(datagram, (sysid + 1) % 256) is None  # another system's


def _state_message() -> mavlink.MAVLink_message:
    return mavlink.MAVLink_hil_state_quaternion_message(
        1000, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2, 0.3, 1, 2, 3, 4, 5, 6, 0, 0, 7, 8, 9
    )


def _tick_datagram() -> bytes:
    """A tick from system 1: `_tick_frame` then a HIL_STATE_QUATERNION."""
    return _tick_frame() + bytes(_state_message().pack(mavlink.MAVLink(None, 1, 1)))


_POSITION_LEN = len(_tick_frame())  # where a tick's HIL_STATE_QUATERNION frame starts


@pytest.mark.parametrize(
    "datagram",
    [
        pytest.param(_tick_datagram()[:-1], id="partial"),
        pytest.param(_tick_datagram() + _tick_frame(), id="a third frame"),
        pytest.param(_tick_frame() + _tick_frame(), id="two positions"),
        pytest.param(
            _tick_datagram()[_POSITION_LEN:] + _tick_datagram()[:_POSITION_LEN], id="state first"
        ),
        pytest.param(_tick_datagram()[:-1] + b"\x00", id="bad crc"),
        pytest.param(
            _tick_frame() + bytes(_state_message().pack(mavlink.MAVLink(None, 2, 1))),
            id="state from another system",
        ),
        pytest.param(_signed_frame() + _tick_datagram()[_POSITION_LEN:], id="signed"),
    ],
)
def test_what_is_not_exactly_one_tick_is_no_tick(datagram: bytes) -> None:
    assert decode_tick(_tick_datagram(), 1) is not None
    assert decode_tick(datagram, 1) is None
    parser = frame_parser()
    assert decode_tick_datagram(parser, datagram, 1) is None
    assert parser.total_bytes_received == 0


def test_an_answer_datagram_reads_as_pymavlinks_message_and_nothing_else_does() -> None:
    """decode_answer: exactly one whole unsigned HIL_ACTUATOR_CONTROLS frame gives its
    time_usec, flags and controls, bit for bit pymavlink's; any other datagram gives None."""
    rng = np.random.default_rng(21)
    actuators = mavlink.MAVLink_hil_actuator_controls_message
    for _ in range(500):
        frame = _random_frame(rng, actuators)
        (msg,) = frame_parser().parse_buffer(frame)
        answer = decode_answer(frame)
        # repr: floats bit for bit, NaN equal to NaN (random payloads hold NaNs)
        assert repr(answer) == repr(answer_of(msg))
        assert repr(tuple(answer)) == repr((msg.time_usec, msg.flags, tuple(msg.controls)))
        other = _random_frame(rng, TICK_MESSAGES[int(rng.integers(0, 3))])
        broken = bytearray(frame)
        broken[-1] ^= 0xFF  # its CRC
        for not_one_answer in (frame + frame, frame + other, other, frame[:-1], bytes(broken)):
            assert decode_answer(not_one_answer) is None
    signed = mavlink.MAVLink(None, 255, 191)
    sign(signed, new_signing(SigningKey(Path("k"), key_from_passphrase("k"))))
    assert decode_answer(bytes(actuators(1, [0.0] * 16, 0, 0).pack(signed))) is None
