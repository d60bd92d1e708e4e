"""ALT_HOLD (depth hold) with companion setpoints: SET_POSITION_TARGET_GLOBAL_INT sets the
target depth, SET_ATTITUDE_TARGET the attitude for 5 s; the onboard gains are parameters."""

# ruff: noqa: F811 (pytest fixtures imported from the support module)
from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_ardusub_support import Harness, make_harness  # noqa: F401
from uuv_hil.ardusub.modes import Mode
from uuv_hil.model.kinematics import quaternion_from_euler

DEPTH_ONLY = 3579  # type_mask of ArduSub's depth-setpoint example: only z used


def depth_hold(h: Harness) -> None:
    h.advance(1.5)
    h.rc(ch3=1500)
    assert h.set_mode(Mode.ALT_HOLD) == mavlink.MAV_RESULT_ACCEPTED
    assert h.arm() == mavlink.MAV_RESULT_ACCEPTED


def keep_pilot_alive(h: Harness, seconds: float) -> None:
    for _ in range(round(seconds)):
        h.rc(ch3=1500)
        h.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        h.advance(1.0)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("config", ["bluerov2", "bluerov2_heavy"])
def test_depth_held_against_net_buoyancy(make_harness, config):
    h = make_harness(config, depth_m=2.0)
    depth_hold(h)
    target = h.vehicle.depth_hold.target_depth_m
    keep_pilot_alive(h, 10)
    assert target == pytest.approx(2.0, abs=0.2)  # where it was when ALT_HOLD began
    assert h.vehicle.plant.x[2] == pytest.approx(target, abs=0.05)


@pytest.mark.timeout(60)
def test_set_position_target_global_int_moves_the_depth_target(make_harness):
    h = make_harness("bluerov2_heavy", depth_m=1.0)
    depth_hold(h)
    h.send(
        mavlink.MAVLink_set_position_target_global_int_message(
            0, 1, 1, mavlink.MAV_FRAME_GLOBAL_INT, DEPTH_ONLY, 0, 0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    assert h.vehicle.depth_hold.target_depth_m == pytest.approx(2.5)
    keep_pilot_alive(h, 15)
    assert h.vehicle.plant.x[2] == pytest.approx(2.5, abs=0.1)


def test_depth_target_ignored_outside_alt_hold(make_harness):
    h = make_harness(depth_m=1.0)
    h.send(
        mavlink.MAVLink_set_position_target_global_int_message(
            0, 1, 1, mavlink.MAV_FRAME_GLOBAL_INT, DEPTH_ONLY, 0, 0, -4.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    assert h.vehicle.depth_hold.target_depth_m != pytest.approx(4.0)


@pytest.mark.timeout(60)
def test_set_attitude_target_turns_the_heavy_in_depth_hold(make_harness):
    h = make_harness("bluerov2_heavy", depth_m=2.0)
    depth_hold(h)
    q = quaternion_from_euler(0.0, 0.0, math.radians(45))
    h.send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 64, list(q), 0, 0, 0, 0))
    keep_pilot_alive(h, 4)
    assert h.vehicle.plant.state().eta[5] == pytest.approx(math.radians(45), abs=0.1)


def test_gains_are_parameters(make_harness):
    h = make_harness("bluerov2_heavy", depth_m=2.0)
    h.send(mavlink.MAVLink_param_set_message(1, 1, b"PSC_VELZ_P", 0.0, 0))
    h.send(mavlink.MAVLink_param_set_message(1, 1, b"PSC_VELZ_I", 0.0, 0))
    depth_hold(h)
    keep_pilot_alive(h, 1)
    # Without depth gains ALT_HOLD commands no heave: the verticals stay neutral.
    assert list(h.vehicle.pwm[4:]) == [1500.0] * 4
