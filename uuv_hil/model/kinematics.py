"""Attitude kinematics with unit quaternions q = [eta, eps1, eps2, eps3] (scalar first).

The state carries a quaternion so that pitch through +-90 deg is not singular; Euler angles
(zyx / 3-2-1 convention, thesis eq. 4.9) are for input and output only (Fossen 2011, 2.2.2).
"""

from __future__ import annotations

import math

import numpy as np

from firmware_stub.vehicle_math import quaternion_euler, quaternion_rotation_rows


def quaternion_from_euler(phi: float, theta: float, psi: float) -> np.ndarray:
    """Unit quaternion of R = Rz(psi) Ry(theta) Rx(phi) (Fossen 2011 eq. 2.79, inverted)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def _floats(v: np.ndarray | list[float]) -> list[float]:
    """Plain floats: arithmetic on numpy scalars costs ten times as much."""
    return v.tolist() if isinstance(v, np.ndarray) else list(v)


def rotation_from_quaternion(q: np.ndarray) -> np.ndarray:
    """R_b^n(q) (Fossen 2011 eq. 2.72)."""
    return np.array(quaternion_rotation_rows(*_floats(q)))


def specific_force(R: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray, g: float) -> np.ndarray:
    """What an accelerometer at the body origin reads (m/s^2, body): a - g in body axes.

    a = nu_dot[:3] + omega x v is the origin's acceleration relative to NED in body axes
    (Fossen 2011 eq. 3.3 rearranged); gravity is [0, 0, g] in NED, so at rest it reads
    [0, 0, -g].
    """
    linear_accel = nu_dot[:3] + np.cross(nu[3:], nu[:3])
    return linear_accel - R[2] * g


def euler_from_quaternion(q: np.ndarray) -> np.ndarray:
    """[phi, theta, psi] (rad) of a unit quaternion; psi in (-pi, pi] (`quaternion_euler`)."""
    return np.array(quaternion_euler(*_floats(q)))


def quaternion_rate(q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """q_dot = T_q(q) omega, omega = [p q r] (Fossen 2011 eq. 2.78)."""
    w, x, y, z = q
    p, qq, r = omega
    return 0.5 * np.array(
        [
            -x * p - y * qq - z * r,
            w * p - z * qq + y * r,
            z * p + w * qq - x * r,
            -y * p + x * qq + w * r,
        ]
    )


def unwrap_yaw(previous_unwrapped: float, psi_wrapped: float) -> float:
    """Continue an unwrapped yaw with a new wrapped sample (steps below pi between samples)."""
    delta = (psi_wrapped - previous_unwrapped + math.pi) % (2 * math.pi) - math.pi
    return previous_unwrapped + delta
