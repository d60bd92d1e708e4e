"""Vehicle math shared by the simulator and the controller (numpy only).

One copy of thruster geometry, thrust allocation, restoring forces and attitude
conversions, so that the simulated vehicle and the controller that flies it can never
disagree about the vehicle. Frames: NED earth frame, FRD body frame, SNAME names,
Fossen's notation (eta = [x y z phi theta psi], nu = [u v w p q r], tau = [X Y Z K M N]).
"""

from __future__ import annotations

import numpy as np

DOF_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
NU_NAMES = ("u", "v", "w", "p", "q", "r")
WRENCH_NAMES = ("X", "Y", "Z", "K", "M", "N")


def skew(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix S(a) with S(a) b = a x b (Fossen 2011, eq. 2.10)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors; np.cross costs ten times more on vectors this small."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_b^n = Rz(psi) Ry(theta) Rx(phi), body FRD to NED (thesis eq. 4.9)."""
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cpsi, spsi = np.cos(psi), np.sin(psi)
    return np.array(
        [
            [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
            [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
            [-sth, cth * sphi, cth * cphi],
        ]
    )


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """T(Theta) with Theta_dot = T omega (thesis eq. 4.21); singular at theta = +-90 deg."""
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, tth = np.cos(theta), np.tan(theta)
    return np.array(
        [[1.0, sphi * tth, cphi * tth], [0.0, cphi, -sphi], [0.0, sphi / cth, cphi / cth]]
    )


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Map an angle to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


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
    return np.clip(f, -np.asarray(max_reverse_n), np.asarray(max_forward_n))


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
    k_b = R[2, :]  # R^T e_z: the NED down axis seen in the body frame
    f_g = weight_n * k_b
    f_b = -buoyancy_n * k_b
    return -np.concatenate([f_g + f_b, cross(r_G, f_g) + cross(r_B, f_b)])
