"""Mixing pilot axes to thruster PWMs as AP_Motors6DOF does, on all three vehicles."""

# ruff: noqa: F811 (pytest fixtures imported from the support module)
from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.vehicle import load_vehicle
from tests.test_ardusub_support import CONFIGS, make_harness, of_type, servos  # noqa: F401
from uuv_hil.ardusub.mixer import Mixer, demand_to_pwm
from uuv_hil.ardusub.modes import Mode

# AP_Motors6DOF::setup_motors, [roll, pitch, yaw, throttle, forward, lateral] per motor.
AP_VECTORED = [
    [0, 0, 1, 0, -1, 1],
    [0, 0, -1, 0, -1, -1],
    [0, 0, -1, 0, 1, 1],
    [0, 0, 1, 0, 1, -1],
    [1, 0, 0, -1, 0, 0],
    [-1, 0, 0, -1, 0, 0],
]
AP_VECTORED_6DOF = [
    *AP_VECTORED[:4],
    [1, -1, 0, -1, 0, 0],
    [-1, -1, 0, -1, 0, 0],
    [1, 1, 0, -1, 0, 0],
    [-1, 1, 0, -1, 0, 0],
]


@pytest.mark.parametrize(
    ("config", "table"), [("bluerov2", AP_VECTORED), ("bluerov2_heavy", AP_VECTORED_6DOF)]
)
def test_config_factor_tables_are_ap_motors6dof(config, table):
    assert np.array_equal(load_vehicle(CONFIGS / f"{config}.toml").mixer_matrix, table)


def manual_armed(h, **channels):
    h.advance(1.5)
    h.rc(**channels)
    assert h.arm() == mavlink.MAV_RESULT_ACCEPTED
    return h.latest("SERVO_OUTPUT_RAW")


@pytest.mark.parametrize(
    ("config", "channels", "expected"),
    [
        ("bluerov2", {"ch5": 1700}, [1300, 1300, 1700, 1700, 1500, 1500]),
        ("bluerov2_heavy", {"ch5": 1700}, [1300, 1300, 1700, 1700, 1500, 1500, 1500, 1500]),
        ("bluerov2", {"ch3": 1700}, [1500, 1500, 1500, 1500, 1300, 1300]),
        ("bluerov2", {"ch2": 1600}, [1500, 1500, 1500, 1500, 1600, 1400]),
        ("bluerov2_heavy", {"ch1": 1600}, [1500] * 4 + [1400, 1400, 1600, 1600]),
        # The thesis vehicle: forward -> rear pair, yaw -> rear differential,
        # throttle -> bottom pair, pitch -> bottom differential.
        ("thesis_uuv", {"ch5": 1700}, [1700, 1700, 1500, 1500]),
        ("thesis_uuv", {"ch4": 1600}, [1600, 1400, 1500, 1500]),
        ("thesis_uuv", {"ch3": 1700}, [1500, 1500, 1700, 1700]),
        ("thesis_uuv", {"ch1": 1600}, [1500, 1500, 1600, 1400]),
    ],
)
def test_manual_mixing_over_mavlink(make_harness, config, channels, expected):
    h = make_harness(config)
    n = len(expected)
    assert servos(manual_armed(h, **channels), n) == expected
    assert h.vehicle.mode == Mode.MANUAL


def test_thrusters_neutral_while_disarmed(make_harness):
    h = make_harness()
    h.advance(1.5)
    h.rc(ch5=1900, ch3=1100)
    assert servos(h.latest("SERVO_OUTPUT_RAW"), 6) == [1500] * 6
    assert not np.any(h.vehicle.plant.thrusters.commanded_n)


def test_forward_moves_the_vehicle_forward(make_harness):
    # STABILIZE: in MANUAL the configs' thrusters, 8.5 cm below the CG, pitch the vehicle over.
    h = make_harness("bluerov2_heavy", depth_m=2.0)
    assert h.set_mode(Mode.STABILIZE) == mavlink.MAV_RESULT_ACCEPTED
    manual_armed(h, ch5=1700)
    h.rc(ch5=1700)
    h.advance(2.0)
    truth = h.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 115)[1]
    assert of_type(truth, "HIL_STATE_QUATERNION")[0].vx > 30  # cm/s north
    assert h.vehicle.plant.x[0] > 0.5
    assert abs(h.vehicle.plant.state().eta[4]) < 0.3  # pitch held


def test_vectored_6dof_normalises_vertical_and_horizontal_groups_separately():
    mixer = Mixer(load_vehicle(CONFIGS / "bluerov2_heavy.toml"))
    # roll 1 + throttle 1 saturates motor 6 and 8 at 2 -> normalised by 2.
    d = mixer.demands([1, 0, 0, 1, 0.5, 0])
    np.testing.assert_allclose(d[4:], [0.0, -1.0, 0.0, -1.0])
    np.testing.assert_allclose(d[:4], [-0.5, -0.5, 0.5, 0.5])


def test_vectored_forward_vertical_decoupling():
    mixer = Mixer(load_vehicle(CONFIGS / "bluerov2.toml"))
    # Full throttle with forward: the rear pair (3, 4 for forward travel) is limited to
    # 1 - K |throttle| = 0.5 at K = 1, throttle 0.5; the front pair keeps full demand.
    d = mixer.demands([0, 0, 0, 0.5, 1.0, 0], fv_coupling_k=1.0)
    np.testing.assert_allclose(d[:4], [-1.0, -1.0, 0.5, 0.5])
    np.testing.assert_allclose(
        mixer.demands([0, 0, 0, 0.5, 1.0, 0], fv_coupling_k=0.0)[:4], [-1, -1, 1, 1]
    )


def test_pwm_is_clamped_to_mot_pwm_min_max():
    np.testing.assert_array_equal(demand_to_pwm([1.0, -1.0, 0.5], 1200, 1800), [1800, 1200, 1700])


def test_mot_pwm_max_parameter_limits_outputs(make_harness):
    h = make_harness()
    h.send(mavlink.MAVLink_param_set_message(1, 1, b"MOT_PWM_MAX", 1650, 0))
    assert servos(manual_armed(h, ch5=1900), 6)[2:4] == [1650, 1650]
