"""Pilot-input and GCS-heartbeat failsafes, timed in simulated seconds."""

# ruff: noqa: F811 (pytest fixtures imported from the support module)
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_ardusub_support import make_harness, of_type  # noqa: F401
from uuv_hil.ardusub.modes import Mode

STEP_S = 0.01


def texts(messages: list) -> list[str]:
    return [m.text for m in of_type(messages, "STATUSTEXT")]


def test_pilot_input_failsafe_timing(make_harness):
    h = make_harness(dt_s=0.01)
    h.advance(1.5)
    h.rc(ch5=1700)
    last_input_s = h.now_s
    assert h.arm() == mavlink.MAV_RESULT_ACCEPTED
    h.advance(2.9, step_s=STEP_S)  # 2.9 s without input: still armed
    assert h.vehicle.armed
    lost_at = None
    for _ in range(30):
        if "Lost manual control" in texts(h.advance(STEP_S, step_s=STEP_S)):
            lost_at = h.now_s
            break
    assert lost_at is not None
    assert 3.0 <= lost_at - last_input_s <= 3.0 + 2 * STEP_S
    assert not h.vehicle.armed
    assert h.vehicle.pilot.channels[4] == 1500  # neutral controls
    hb = h.latest("HEARTBEAT", 1.1)
    assert hb.system_status == mavlink.MAV_STATE_CRITICAL and hb.base_mode == 81
    assert "Lost manual control" not in texts(h.advance(2.0))  # once per loss
    h.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # the GCS is still there
    h.rc(ch5=1500)  # input returns
    assert h.latest("HEARTBEAT", 1.1).system_status == mavlink.MAV_STATE_STANDBY


def test_pilot_input_failsafe_disabled(make_harness):
    h = make_harness()
    for param in (b"FS_PILOT_INPUT", b"FS_GCS_ENABLE"):
        h.send(mavlink.MAVLink_param_set_message(1, 1, param, 0, 0))
    h.advance(1.5)
    h.arm()
    assert "Lost manual control" not in texts(h.advance(8.0))
    assert h.vehicle.armed


def test_gcs_heartbeat_failsafe_disarms(make_harness):
    h = make_harness()
    h.send(mavlink.MAVLink_param_set_message(1, 1, b"FS_PILOT_INPUT", 0, 0))
    h.advance(1.5)
    h.arm()
    for _ in range(3):  # heartbeats keep it armed
        h.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        h.advance(1.0)
    last_beat_s = h.now_s - 1.0
    h.advance(3.9, step_s=STEP_S)  # 4.9 s since the last heartbeat
    assert h.vehicle.armed
    messages = h.advance(0.2, step_s=STEP_S)
    assert "MYGCS: 255, heartbeat lost" in texts(messages)
    assert not h.vehicle.armed
    assert h.now_s - last_beat_s >= 5.0


def test_heartbeat_from_other_system_does_not_feed_the_gcs_failsafe(make_harness):
    h = make_harness(client_sysid=42)
    h.advance(10.0)
    assert h.vehicle.failsafes.last_gcs_heartbeat_s is None and not h.vehicle.failsafes.gcs


def test_gcs_failsafe_depth_hold_action_and_warning_while_disarmed(make_harness):
    h = make_harness(depth_m=2.0)
    for param, value in ((b"FS_PILOT_INPUT", 0), (b"FS_GCS_ENABLE", 3)):
        h.send(mavlink.MAVLink_param_set_message(1, 1, param, value, 0))
    h.advance(1.5)
    h.arm()
    messages = h.advance(5.0)
    assert "MYGCS: 255, heartbeat lost" in texts(messages)
    assert h.vehicle.armed and h.vehicle.mode == Mode.ALT_HOLD
    assert h.latest("HEARTBEAT", 1.1).system_status == mavlink.MAV_STATE_CRITICAL
    # Disarmed, a lost GCS only warns (every 30 s) and raises no failsafe.
    quiet = make_harness()
    quiet.send(mavlink.MAVLink_param_set_message(1, 1, b"FS_PILOT_INPUT", 0, 0))
    messages = quiet.advance(40.0, step_s=0.1)
    assert texts(messages).count("MYGCS: 255, heartbeat lost") == 2
    assert not quiet.vehicle.failsafes.active
