"""Vehicle math shared by the simulator and the controller (numpy only).

One copy of thruster geometry, thrust allocation, restoring forces and attitude
conversions, so that the simulated vehicle and the controller that flies it can never
disagree about the vehicle. Frames: NED earth frame, FRD body frame, SNAME names,
Fossen's notation (eta = [x y z phi theta psi], nu = [u v w p q r], tau = [X Y Z K M N]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, get_args

import numpy as np

DOF_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
# How eta moves with nu: "full", eta_dot = J(eta) nu (R and T, thesis eq. 4.20), or "thesis",
# eta_dot = nu as the thesis integrates its simulations (eq. 5.37-5.39). The first is the default.
Kinematics = Literal["full", "thesis"]
KINEMATICS: tuple[str, ...] = get_args(Kinematics)
NU_NAMES = ("u", "v", "w", "p", "q", "r")
WRENCH_NAMES = ("X", "Y", "Z", "K", "M", "N")


Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]  # rows; plain floats, for the controller's per-tick 3-vectors


def skew(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix S(a) with S(a) b = a x b (Fossen 2011, eq. 2.10)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def cross3(a: Sequence[float], b: Sequence[float]) -> Vec3:
    """a x b of two 3-vectors, as floats."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors; np.cross costs ten times more on vectors this small."""
    return np.array(cross3(a, b))


def mat_vec(A: Mat3, x: Sequence[float]) -> Vec3:
    """A x for a 3 x 3 matrix given as rows of floats."""
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = A
    x1, x2, x3 = x
    return (
        a11 * x1 + a12 * x2 + a13 * x3,
        a21 * x1 + a22 * x2 + a23 * x3,
        a31 * x1 + a32 * x2 + a33 * x3,
    )


def mat_t_vec(A: Mat3, x: Sequence[float]) -> Vec3:
    """A^T x for a 3 x 3 matrix given as rows of floats (transposed by unpacking: zip costs
    twice as much)."""
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = A
    return mat_vec(((a11, a21, a31), (a12, a22, a32), (a13, a23, a33)), x)


def _finite_or_nan(*angles: float) -> tuple[float, ...]:
    """The angles, or all NaN if one is not finite: math.cos raises on +-inf where numpy gave
    NaN, and a broken state must give NaN rows, not stop the controller loop."""
    return angles if math.isfinite(sum(angles)) else (math.nan,) * len(angles)


def rotation_rows(phi: float, theta: float, psi: float) -> Mat3:
    """R_b^n = Rz(psi) Ry(theta) Rx(phi), body FRD to NED (thesis eq. 4.9), as rows of floats."""
    phi, theta, psi = _finite_or_nan(phi, theta, psi)
    return _rotation(math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), psi)


def _rotation(cphi: float, sphi: float, cth: float, sth: float, psi: float) -> Mat3:
    cpsi, spsi = math.cos(psi), math.sin(psi)
    return (
        (cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth),
        (spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi),
        (-sth, cth * sphi, cth * cphi),
    )


def quaternion_rotation_rows(w: float, x: float, y: float, z: float) -> Mat3:
    """R_b^n(q) of a unit quaternion q = [w x y z] (scalar first; Fossen 2011 eq. 2.72), as
    rows of floats."""
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def quaternion_euler(w: float, x: float, y: float, z: float) -> Vec3:
    """[phi, theta, psi] (rad, ZYX) of a unit quaternion, scalar first; psi in (-pi, pi]
    (Fossen 2011 eq. 2.86), as floats."""
    return (
        math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
        math.asin(max(-1.0, min(1.0, 2 * (w * y - x * z)))),
        math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
    )


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_b^n (thesis eq. 4.9) as a matrix."""
    return np.array(rotation_rows(phi, theta, psi))


def attitude_rows(phi: float, theta: float, psi: float) -> tuple[Mat3, Mat3, Mat3]:
    """R_b^n (`rotation_rows`), T(Theta) with Theta_dot = T omega (thesis eq. 4.21; singular
    at theta = +-90 deg) and T^-1 in closed form (Fossen 2021, inverse of eq. 2.29; finite
    at +-90 deg, where it is singular instead), from one set of sines and cosines: the
    controller takes all three every tick. Non-finite angles give NaN rows as each alone
    does: T and T^-1 only for a non-finite roll or pitch."""
    roll, pitch = _finite_or_nan(phi, theta)
    cphi, sphi = math.cos(roll), math.sin(roll)
    cth, sth, tth = math.cos(pitch), math.sin(pitch), math.tan(pitch)
    finite = math.isfinite(phi + theta + psi)  # `_finite_or_nan`'s test
    return (
        _rotation(cphi, sphi, cth, sth, psi) if finite else rotation_rows(phi, theta, psi),
        ((1.0, sphi * tth, cphi * tth), (0.0, cphi, -sphi), (0.0, sphi / cth, cphi / cth)),
        ((1.0, 0.0, -sth), (0.0, cphi, cth * sphi), (0.0, -sphi, cth * cphi)),
    )


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """T(Theta) (thesis eq. 4.21) as a matrix."""
    return np.array(attitude_rows(phi, theta, 0.0)[1])


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Map an angle to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def wrap_angle_float(angle: float) -> float:
    """`wrap_angle` of one float, bit for bit (Python's % is numpy's remainder), ten times
    cheaper than numpy on one angle."""
    return (angle + math.pi) % math.tau - math.pi


def pose_error(eta: Sequence[float], reference: Sequence[float]) -> list[float]:
    """e = eta - eta_r with the three angles wrapped to [-pi, pi), as floats: bit for bit
    `eta - eta_r` with `wrap_angle` on the angles in numpy."""
    error = [x - r for x, r in zip(eta, reference, strict=True)]
    error[3:] = [wrap_angle_float(e) for e in error[3:]]
    return error


def allocation_matrix(positions: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Thrust configuration matrix L (6 x n), tau = L f (thesis eq. 4.48-4.50).

    Column i is [d_i; r_i x d_i] for a thruster at body position r_i (m) pushing along the
    unit direction d_i with force f_i (N).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    directions = np.asarray(directions, dtype=float).reshape(-1, 3)
    return np.vstack([directions.T, np.cross(positions, directions).T])


def saturate_thrust(
    f: np.ndarray, max_reverse_n: np.ndarray, max_forward_n: np.ndarray
) -> np.ndarray:
    """Clamp each thruster force to [-max_reverse_n, max_forward_n] (limits positive, N)."""
    return np.minimum(np.maximum(f, -np.asarray(max_reverse_n)), max_forward_n)  # np.clip: 3x


def thruster_allocation(L_pinv: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Thruster forces U = L^+ tau (thesis eq. 4.51-4.52), before any saturation.

    L^+ is the Moore-Penrose pseudo-inverse: the least-squares wrench in the directions the
    thrusters can reach, with minimum total squared thrust; unreachable components (sway and
    roll on the thesis vehicle) are silently dropped, which is the thesis's finding.
    """
    return L_pinv @ np.asarray(tau, dtype=float)


def restoring_forces(
    R: np.ndarray, weight_n: float, buoyancy_n: float, r_G: np.ndarray, r_B: np.ndarray
) -> np.ndarray:
    """Restoring forces and moments g(eta) in the body frame (thesis eq. 4.46-4.47).

    g = -[f_g + f_b; r_G x f_g + r_B x f_b] with f_g = R^T [0 0 W] and f_b = -R^T [0 0 B],
    R = R_b^n. A heavy, level vehicle has g_z = -(W - B) < 0, so holding depth needs
    tau_z = g_z: the thesis's -76.678 N in Table 5.2.
    """
    k_b = np.asarray(R)[2].tolist()  # R^T e_z: the NED down axis seen in the body frame
    r_G_m, r_B_m = np.asarray(r_G).tolist(), np.asarray(r_B).tolist()
    return np.array(restoring_force_terms(k_b, weight_n, buoyancy_n, r_G_m, r_B_m))


def restoring_force_terms(
    k_b: Sequence[float],
    weight_n: float,
    buoyancy_n: float,
    r_G: Sequence[float],
    r_B: Sequence[float],
) -> tuple[float, ...]:
    """g(eta) of `restoring_forces` as six floats, from k_b = R^T e_z (the last row of R)."""
    f_g = (weight_n * k_b[0], weight_n * k_b[1], weight_n * k_b[2])
    f_b = (-buoyancy_n * k_b[0], -buoyancy_n * k_b[1], -buoyancy_n * k_b[2])
    (m_gx, m_gy, m_gz), (m_bx, m_by, m_bz) = cross3(r_G, f_g), cross3(r_B, f_b)
    return (
        -(f_g[0] + f_b[0]),
        -(f_g[1] + f_b[1]),
        -(f_g[2] + f_b[2]),
        -(m_gx + m_bx),
        -(m_gy + m_by),
        -(m_gz + m_bz),
    )
