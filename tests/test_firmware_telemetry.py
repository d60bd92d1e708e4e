"""The controller's state estimate takes each quantity from the best source offered."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.telemetry import StateEstimate

YAW = 0.7
Q_YAW = [math.cos(YAW / 2), 0.0, 0.0, math.sin(YAW / 2)]


def hil_state(lat_e7: int, alt_mm: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_hil_state_quaternion_message(
        1_000_000, Q_YAW, 0.0, 0.0, 0.1, lat_e7, 0, alt_mm, 100, 0, 0, 0, 0, 0, 0, 0
    )


def test_hil_state_alone_gives_attitude_and_a_position_from_its_first_fix() -> None:
    estimate = StateEstimate()
    estimate.update(hil_state(360_000_000, -1000))
    estimate.update(hil_state(360_000_090, -1500))  # 9e-6 deg north = 1.00 m, 0.5 m deeper
    assert estimate.horizontal_known and estimate.time_s == 1.0
    np.testing.assert_allclose(estimate.eta, [1.0019, 0.0, 0.5, 0.0, 0.0, YAW], atol=1e-4)
    # 1 m/s north seen from a body yawed 0.7 rad
    np.testing.assert_allclose(estimate.nu, [math.cos(YAW), -math.sin(YAW), 0, 0, 0, 0.1])


def test_local_position_beats_hil_state_and_depth_only_sources() -> None:
    estimate = StateEstimate()
    estimate.update(mavlink.MAVLink_vfr_hud_message(0, 0, 0, 0, -2.0, -0.25))
    assert not estimate.horizontal_known
    assert estimate.eta[2] == 2.0 and estimate.velocity_ned[2] == 0.25
    estimate.update(mavlink.MAVLink_local_position_ned_message(0, 3.0, 4.0, 1.5, 0.5, 0.0, 0.1))
    estimate.update(hil_state(360_000_000, -9000))
    estimate.update(mavlink.MAVLink_vfr_hud_message(0, 0, 0, 0, -7.0, 0.0))
    assert estimate.horizontal_known
    np.testing.assert_allclose(estimate.eta[:3], [3.0, 4.0, 1.5])
    np.testing.assert_allclose(estimate.velocity_ned, [0.5, 0.0, 0.1], rtol=1e-6)
    assert estimate.eta[5] == pytest.approx(YAW)  # attitude still from HIL_STATE_QUATERNION
