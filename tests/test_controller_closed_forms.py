"""The controller's per-tick float forms agree with the matrix forms they replace.

The PD law (eq. 5.53), T(Theta)^-1, g(eta), the saturation and the HIL encoding run on
plain floats and closed forms for speed; each is checked here against the textbook matrix
form (np.linalg.solve, R^T @, np.where) on seeded random states: large angles, unwrapped
yaw, saturation active or not, all three vehicles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import WRENCH_FULL_SCALE, decode_demand, encode_demand
from firmware_stub.control_law import Demand
from firmware_stub.controller import PDController, Reference, scale_into_limits
from firmware_stub.telemetry import StateEstimate
from firmware_stub.vehicle import Vehicle, load_vehicle
from firmware_stub.vehicle_math import (
    attitude_rows,
    cross3,
    euler_rate_matrix,
    mat_t_vec,
    mat_vec,
    restoring_force_terms,
    rotation_matrix,
    skew,
    wrap_angle,
)
from tests.conftest import VEHICLES
from uuv_hil.model.kinematics import quaternion_from_euler

RTOL = 1e-12  # of the largest entry: summation order may differ, nothing else
SAMPLES = 400


def assert_same(actual: np.ndarray, expected: np.ndarray) -> None:
    expected = np.asarray(expected, dtype=float)
    atol = RTOL * max(float(np.abs(expected).max()), 1e-300)
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=atol)


def random_attitude(rng: np.random.Generator) -> tuple[float, float, float]:
    """Any roll and yaw (yaw also unwrapped), pitch up to 86 deg."""
    phi, psi = rng.uniform(-math.pi, math.pi, 2)
    return float(phi), float(rng.uniform(-1.5, 1.5)), float(psi + 2 * math.pi * rng.integers(-2, 3))


def matrix_form_update(pd: PDController, eta, nu, reference: Reference):
    """Eq. 5.53 for all six DOF in matrix form, with np.linalg.solve for T^-1."""
    v = pd.vehicle
    phi, theta, psi = eta[3:]
    R, T = rotation_matrix(phi, theta, psi), euler_rate_matrix(phi, theta)
    eta_dot = np.concatenate([R @ nu[:3], T @ nu[3:]])
    error = eta - reference.eta
    error[3:] = wrap_angle(error[3:])
    a = reference.eta_ddot - pd.k1 * error - pd.k2 * (eta_dot - reference.eta_dot)
    nu_dot_d = np.concatenate([R.T @ a[:3] - np.cross(nu[3:], nu[:3]), np.linalg.solve(T, a[3:])])
    damping = (v.damping_linear + v.damping_quadratic * np.abs(nu)) * nu
    f_g, f_b = R.T @ [0.0, 0.0, v.weight_n], -(R.T @ [0.0, 0.0, v.buoyancy_n])
    g = -np.concatenate([f_g + f_b, skew(v.r_G_m) @ f_g + skew(v.r_B_m) @ f_b])
    wrench = pd.m * nu_dot_d + damping + g
    thrust = v.L_pinv @ wrench
    if pd.saturate:
        thrust = matrix_form_scale(v, g, thrust)
    return wrench, thrust, error


def matrix_form_scale(vehicle: Vehicle, g: np.ndarray, thrust: np.ndarray) -> np.ndarray:
    low, high = -vehicle.max_reverse_n, vehicle.max_forward_n
    hold = np.clip(vehicle.L_pinv @ g, low, high)
    correction = thrust - hold
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(correction > 0, (high - hold) / correction, (low - hold) / correction)
    scale = float(np.min(room[correction != 0], initial=1.0))
    return hold + min(max(scale, 0.0), 1.0) * correction


def test_closed_form_inverse_of_the_euler_rate_matrix_is_solve() -> None:
    rng = np.random.default_rng(1)
    for _ in range(SAMPLES):
        phi, theta, _ = random_attitude(rng)
        theta_ddot = rng.normal(size=3)
        T = euler_rate_matrix(phi, theta)
        T_inv = attitude_rows(phi, theta, 0.0)[2]
        assert_same(mat_vec(T_inv, theta_ddot), np.linalg.solve(T, theta_ddot))
        np.testing.assert_allclose(np.array(T_inv) @ T, np.eye(3), atol=1e-12)


def test_float_products_are_the_matrix_products() -> None:
    rng = np.random.default_rng(2)
    for _ in range(SAMPLES):
        R = rotation_matrix(*random_attitude(rng))
        a, b = rng.normal(size=3), rng.normal(size=3)
        rows = tuple(tuple(row) for row in R.tolist())
        assert_same(mat_vec(rows, a), R @ a)
        assert_same(mat_t_vec(rows, a), R.T @ a)
        assert_same(cross3(a, b), np.cross(a, b))


@pytest.mark.parametrize("name", ["thesis_uuv", "bluerov2", "bluerov2_heavy"])
def test_restoring_forces_from_the_last_row_of_R(name: str) -> None:
    v = load_vehicle(VEHICLES / f"{name}.toml")
    rng = np.random.default_rng(3)
    for _ in range(SAMPLES):
        R = rotation_matrix(*random_attitude(rng))
        f_g, f_b = R.T @ [0.0, 0.0, v.weight_n], -(R.T @ [0.0, 0.0, v.buoyancy_n])
        expected = -np.concatenate([f_g + f_b, skew(v.r_G_m) @ f_g + skew(v.r_B_m) @ f_b])
        g = restoring_force_terms(R[2].tolist(), v.weight_n, v.buoyancy_n, v.r_G_m, v.r_B_m)
        assert_same(g, expected)


@pytest.mark.parametrize("name", ["thesis_uuv", "bluerov2", "bluerov2_heavy"])
@pytest.mark.parametrize("saturate", [True, False])
def test_pd_update_is_the_matrix_form_of_eq_5_53(name: str, saturate: bool) -> None:
    v = load_vehicle(VEHICLES / f"{name}.toml")
    rng = np.random.default_rng(4)
    pd = PDController(v, rng.uniform(0.5, 20.0, 6), rng.uniform(0.5, 20.0, 6), saturate=saturate)
    saturated = 0
    for i in range(SAMPLES):
        eta = np.array([*rng.normal(0.0, 5.0, 3), *random_attitude(rng)])
        nu = rng.normal(0.0, 2.0 if i % 2 else 0.2, 6)
        reference = Reference(
            eta=np.array([*rng.normal(0.0, 5.0, 3), *rng.uniform(-3.2, 3.2, 3)]),
            eta_dot=rng.normal(size=6),
            eta_ddot=rng.normal(size=6),
        )
        out = pd.update(eta, nu, reference)
        wrench, thrust, error = matrix_form_update(pd, eta, nu, reference)
        assert_same(out.wrench, wrench)
        assert_same(out.thrust_n, thrust)
        assert_same(out.error, error)
        saturated += not np.allclose(thrust, v.L_pinv @ wrench)
    assert (saturated > SAMPLES // 10) == saturate  # both branches of the saturation ran


def test_scale_into_limits_is_the_vectorised_form(thesis_vehicle: Vehicle) -> None:
    rng = np.random.default_rng(5)
    for _ in range(SAMPLES):
        g = rng.normal(0.0, 100.0, 6)
        thrust = rng.normal(0.0, 80.0, thesis_vehicle.n_thrusters)
        assert_same(
            scale_into_limits(thesis_vehicle, g, thrust),
            matrix_form_scale(thesis_vehicle, g, thrust),
        )


def test_scale_into_limits_clamps_the_hold_as_numpy_nan_included(thesis_vehicle: Vehicle) -> None:
    """Nothing to correct: the result is the hydrostatic hold clamped as np.minimum(np.maximum)."""
    v = thesis_vehicle
    rng = np.random.default_rng(6)
    for _ in range(SAMPLES):
        g = rng.normal(0.0, 300.0, 6)
        g[rng.integers(6)] = rng.choice([np.nan, np.inf, -np.inf, 0.0])
        with np.errstate(invalid="ignore"):
            hold = np.minimum(np.maximum(v.L_pinv @ g, -v.max_reverse_n), v.max_forward_n)
            np.testing.assert_array_equal(scale_into_limits(v, g, hold), hold)


@pytest.mark.parametrize("name", ["thesis_uuv", "bluerov2_heavy"])
def test_encoded_controls_are_force_over_full_scale(name: str) -> None:
    v = load_vehicle(VEHICLES / f"{name}.toml")
    rng = np.random.default_rng(6)
    for _ in range(SAMPLES // 4):
        thrust = rng.normal(0.0, 60.0, v.n_thrusters)
        full_scale = np.where(thrust >= 0.0, v.max_forward_n, v.max_reverse_n)
        msg = encode_demand(Demand(wrench=v.L @ thrust, thrust_n=thrust), v, 7)
        assert_same(msg.controls[: v.n_thrusters], thrust / full_scale)
        assert msg.controls[v.n_thrusters :] == [0.0] * (16 - v.n_thrusters)
        sent = mavlink.MAVLink(None).decode(bytearray(msg.pack(mavlink.MAVLink(None, 255))))
        decoded = decode_demand(sent, v)
        assert_same(decoded.thrust_n, np.float32(thrust / full_scale) * full_scale)
        wrench = rng.normal(0.0, 500.0, 6)
        msg = encode_demand(Demand(wrench, v.L_pinv @ wrench, apply_wrench=True), v, 7)
        assert_same(msg.controls[:6], wrench / WRENCH_FULL_SCALE)


def test_body_velocity_from_ned_is_R_transpose() -> None:
    rng = np.random.default_rng(7)
    for _ in range(SAMPLES // 4):
        phi, theta, psi = random_attitude(rng)
        q = quaternion_from_euler(phi, theta, psi).tolist()
        estimate = StateEstimate()
        velocity = rng.normal(size=3)
        estimate.update(mavlink.MAVLink_local_position_ned_message(0, 1.0, 2.0, 3.0, *velocity))
        estimate.update(
            mavlink.MAVLink_hil_state_quaternion_message(
                0, q, 0.1, 0.2, 0.3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        R = rotation_matrix(*estimate.euler)
        assert_same(estimate.nu[:3], R.T @ estimate.velocity_ned)


@pytest.mark.parametrize("angle", [math.inf, -math.inf, math.nan])
def test_a_non_finite_attitude_gives_nan_not_an_exception(
    thesis_vehicle: Vehicle, angle: float
) -> None:
    """math.cos raises on +-inf where numpy gave NaN: a broken state must not stop the loop."""
    pd = PDController(thesis_vehicle, 9.0, 6.0)
    with np.errstate(invalid="ignore"):
        out = pd.update(
            np.array([0.0, 0.0, 1.0, angle, 0.0, 0.0]), np.zeros(6), Reference(np.zeros(6))
        )
    assert np.isnan(out.wrench).all() and np.isnan(out.thrust_n).all()
