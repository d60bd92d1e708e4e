"""Shared vehicle math: thrust curves, allocation, restoring forces, rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_stub.thrust_curve import ThrustCurve
from firmware_stub.vehicle import load_vehicle
from firmware_stub.vehicle_math import (
    allocation_matrix,
    cross,
    euler_rate_matrix,
    mat_t_vec,
    mat_vec,
    pose_error,
    restoring_forces,
    rotation_matrix,
    saturate_thrust,
    thruster_allocation,
    wrap_angle,
    wrap_angle_float,
)
from tests.conftest import VEHICLES
from uuv_hil.model.kinematics import quaternion_from_euler, rotation_from_quaternion

SITL = ThrustCurve("quadratic", max_forward_n=51.48, max_reverse_n=51.48, deadband_us=25.0)


def test_sitl_quadratic_curve_and_deadband() -> None:
    # ArduPilot SIM_Submarine: F = 51.48 N * s|s|, s = (pwm - 1500) / 400, dead 1475-1525
    for pwm in (1100, 1300, 1526, 1700, 1900):
        s = (pwm - 1500) / 400
        assert SITL.thrust(pwm) == pytest.approx(51.48 * s * abs(s))
    assert SITL.thrust(1475) == 0.0 and SITL.thrust(1525) == 0.0 and SITL.thrust(1500) == 0.0
    assert SITL.thrust(2500) == pytest.approx(51.48)  # PWM clamped to the range


def test_linear_curve_is_asymmetric() -> None:
    curve = ThrustCurve("linear", max_forward_n=40.0, max_reverse_n=30.0)
    assert curve.thrust(1700) == pytest.approx(20.0)
    assert curve.thrust(1300) == pytest.approx(-15.0)


def test_t200_polynomial_from_von_benzon() -> None:
    curve = load_vehicle(VEHICLES / "bluerov2_heavy.toml").thrust_curve
    # F(V) = -140.3 V^9 + 389.9 V^7 - 404.1 V^5 + 176.0 V^3 + 8.9 V: F(1) = 30.40, F(0.5) = 16.59
    assert curve.thrust(1900) == pytest.approx(30.40, abs=1e-9)
    assert curve.thrust(1700) == pytest.approx(16.59, abs=0.01)
    assert curve.thrust(1300) == pytest.approx(-16.59, abs=0.01)


@settings(max_examples=300, deadline=None)
@given(st.floats(-60.0, 60.0))
def test_pwm_inverts_thrust(force: float) -> None:
    curve = load_vehicle(VEHICLES / "bluerov2.toml").thrust_curve
    pwm = curve.pwm(force)
    assert 1100 <= pwm <= 1900
    expected = float(np.clip(force, -curve.max_reverse_n, curve.max_forward_n))
    if abs(force) < 0.2:  # inside the deadband's thrust step: sign and neutrality only
        assert (pwm == 1500) == (force == 0.0)
    else:
        assert curve.thrust(pwm) == pytest.approx(expected, abs=0.05)


def test_allocation_columns_are_force_and_moment() -> None:
    L = allocation_matrix(np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(L[:, 0], [0, 0, 1, 2.0, -1.0, 0])


def test_allocation_saturates_per_thruster() -> None:
    v = load_vehicle(VEHICLES / "thesis_uuv.toml")
    f = saturate_thrust(
        thruster_allocation(v.L_pinv, np.array([1355.0, 0, -76.678, 0, 0, 0])),
        v.max_reverse_n,
        v.max_forward_n,
    )
    assert np.all(f <= v.max_forward_n) and np.all(f >= -v.max_reverse_n)
    assert f[0] == pytest.approx(51.48)


def test_restoring_forces_of_a_heavy_level_vehicle() -> None:
    g = restoring_forces(np.eye(3), 100.0, 80.0, np.zeros(3), np.array([0, 0, -0.1]))
    np.testing.assert_allclose(g, [0, 0, -20.0, 0, 0, 0], atol=1e-12)
    # rolled 30 deg, CB 0.1 m above the CG: g_4 = -z_B B sin(phi) > 0, so p_dot < 0 rights it
    R = rotation_matrix(math.radians(30), 0, 0)
    g = restoring_forces(R, 100.0, 100.0, np.zeros(3), np.array([0, 0, -0.1]))
    assert g[3] == pytest.approx(100.0 * 0.1 * math.sin(math.radians(30)))


@settings(max_examples=200, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-1.4, 1.4), st.floats(-3.1, 3.1))
def test_euler_rotation_matches_quaternion_rotation(phi: float, theta: float, psi: float) -> None:
    np.testing.assert_allclose(
        rotation_matrix(phi, theta, psi),
        rotation_from_quaternion(quaternion_from_euler(phi, theta, psi)),
        atol=1e-12,
    )
    T = euler_rate_matrix(phi, theta)
    assert np.isfinite(T).all()


vec3 = st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3)


@settings(max_examples=200, deadline=None)
@given(vec3, vec3)
def test_cross_matches_numpy(a: list[float], b: list[float]) -> None:
    np.testing.assert_allclose(
        cross(np.array(a), np.array(b)), np.cross(a, b), rtol=1e-12, atol=1e-9
    )


def test_wrap_angle_float_is_wrap_angle_bit_for_bit() -> None:
    """The controller's float path must not move a bit of the thesis runs."""
    rng = np.random.default_rng(7)
    specials = [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 1e-320, math.inf, math.nan]
    angles = [*rng.normal(0.0, 4.0, 5000), *rng.normal(0.0, 1e6, 500), *specials]
    with np.errstate(invalid="ignore"):
        expected = wrap_angle(np.array(angles))
    assert np.array([wrap_angle_float(a) for a in angles]).tobytes() == expected.tobytes()


def test_mat_t_vec_is_mat_vec_of_the_transpose_bit_for_bit() -> None:
    rng = np.random.default_rng(9)
    for _ in range(2000):
        rows = tuple(map(tuple, rng.normal(0.0, 10.0, (3, 3)).tolist()))
        x = rng.normal(0.0, 10.0, 3).tolist()
        assert mat_t_vec(rows, x) == mat_vec(tuple(zip(*rows, strict=True)), x)


def test_pose_error_is_numpys_bit_for_bit() -> None:
    """eta - eta_r with the angles wrapped: the floats' answer is numpy's to the last bit,
    angles many turns out included."""
    rng = np.random.default_rng(5)
    for _ in range(2000):
        eta, reference = rng.normal(0.0, 20.0, 6), rng.normal(0.0, 20.0, 6)
        expected = eta - reference
        expected[3:] = wrap_angle(expected[3:])
        got = np.array(pose_error(eta.tolist(), reference.tolist()))
        assert got.tobytes() == expected.tobytes()
