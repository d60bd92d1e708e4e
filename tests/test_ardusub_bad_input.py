"""Malformed, bad-CRC, truncated and unknown frames are counted and dropped; the vehicle
keeps answering. Every frame in and out passes the on_frame hook."""

# ruff: noqa: F811 (pytest fixtures imported from the support module)
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.vehicle import load_vehicle
from tests.test_ardusub_support import CONFIGS, make_harness, of_type  # noqa: F401
from uuv_hil.ardusub.router import Router
from uuv_hil.ardusub.vehicle import ArduSubVehicle
from uuv_hil.transport.frames import FrameLink
from uuv_hil.transport.memory import MemoryLink


def ping(h) -> bool:
    replies = h.send(mavlink.MAVLink_timesync_message(0, 42))
    return bool(of_type(replies, "TIMESYNC"))


def frame(h, msg) -> bytearray:
    return bytearray(msg.pack(h.client.mav))


def test_bad_frames_are_counted_in_sys_status(make_harness):
    h = make_harness()
    good = frame(h, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7:10] = b"\x99\x99\x00"  # message id 39321: not in the dialect
    for raw in (bytes(bad_crc), bytes(good[:7]), bytes(unknown), b"\xfd"):
        h.send_raw(raw)
        assert ping(h)  # still answering
    assert h.vehicle.comm_errors == 4
    status = h.latest("SYS_STATUS")
    assert status.errors_comm == 4
    assert status.drop_rate_comm == int(10000 * 4 / (4 + h.vehicle.comm_frames))


def test_garbage_before_a_good_frame_still_delivers_it(make_harness):
    h = make_harness()
    raw = frame(h, mavlink.MAVLink_timesync_message(0, 7))
    replies = h.send_raw(b"\x00\x01garbage" + bytes(raw))
    assert of_type(replies, "TIMESYNC")[0].ts1 == 7
    assert h.vehicle.comm_errors >= 1


def test_frame_hook_sees_both_directions(make_harness):
    h = make_harness()
    h.advance(1.0)
    ping(h)
    directions = {direction for direction, _, _ in h.frames}
    assert directions == {"to_vehicle", "from_vehicle"}
    incoming = [raw for direction, raw, _ in h.frames if direction == "to_vehicle"]
    parser = mavlink.MAVLink(None)
    assert [m.get_type() for m in parser.parse_buffer(b"".join(incoming))] == [
        "HEARTBEAT",
        "TIMESYNC",
    ]
    times = [t for _, _, t in h.frames]
    assert times == sorted(times) and times[-1] == h.now_s


def test_memory_link_behaves_like_udp():
    vehicle = ArduSubVehicle(load_vehicle(CONFIGS / "bluerov2.toml"), dt_s=0.01)
    link = MemoryLink()
    router = Router(vehicle, [FrameLink(link, link_id=3)])
    link.client_send(mavlink.MAVLink_timesync_message(0, 5))
    link.client_send_raw(b"\xfd\x09")
    router.pump(0.5)
    received = link.client_receive()
    assert of_type(received, "TIMESYNC")[0].ts1 == 5
    assert of_type(received, "HEARTBEAT")
    assert vehicle.comm_errors == 1


def test_non_finite_values_are_refused_or_ignored(make_harness):
    h = make_harness(depth_m=2.0)
    nan = float("nan")
    denied = mavlink.MAV_RESULT_DENIED
    assert h.command(mavlink.MAV_CMD_DO_SET_MODE, 1, nan)[0] == denied
    assert h.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, nan, 1000)[0] == denied
    assert h.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, nan)[0] == denied
    failed = mavlink.MAV_RESULT_FAILED  # ArduSub's answer to an unknown message id
    assert h.command(mavlink.MAV_CMD_REQUEST_MESSAGE, float("inf"))[0] == failed
    h.advance(1.5)
    h.rc(ch3=1500)
    h.set_mode(2)
    h.arm()
    h.send(mavlink.MAVLink_hil_actuator_controls_message(0, [nan] * 16, 128, 0))
    h.send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 64, [nan] * 4, 0, 0, 0, 0))
    h.send(
        mavlink.MAVLink_set_position_target_global_int_message(
            0, 1, 1, 5, 3579, 0, 0, nan, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    h.advance(1.0)
    assert h.vehicle.armed and ping(h)
    assert abs(h.vehicle.depth_hold.target_depth_m - 2.0) < 0.2


def test_a_trim_below_zero_does_not_stop_the_telemetry(make_harness):
    """A SERVOn_TRIM set below 0 (an AP_Int16 takes it) must not stop SERVO_OUTPUT_RAW (the
    fuzz bench's PARAM_SETs found it raising). The real firmware (ArduSub 4.7.0-dev) takes
    -32768 and keeps reporting output 12 at 1500; here it goes out as a uint16 wraps it."""
    h = make_harness()
    for name, value in ((b"SERVO12_FUNCTION", 7), (b"SERVO12_TRIM", -32768)):
        assert of_type(
            h.send(mavlink.MAVLink_param_set_message(1, 1, name, value, 4)), "PARAM_VALUE"
        )
    replies = h.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)[1]
    h.advance(0.5)
    servos = of_type(replies + h.drain(), "SERVO_OUTPUT_RAW")
    assert servos and servos[0].servo12_raw == 32768
    assert ping(h)
