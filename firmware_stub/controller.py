"""The thesis's PD feedback-linearisation controller with thruster allocation (numpy only).

Per DOF the thesis's control law (eq. 5.53) is

    tau_x = d_x x_dot |x_dot| + g_x + m_x r_ddot - m_x k1 e - m_x k2 e_dot,   e = x - r,

which cancels damping and restoring forces and leaves e_ddot + k2 e_dot + k1 e = 0
(eq. 5.50). Here it is applied to all six DOF at once: the error and its rates are taken in
NED / Euler angles, the demanded acceleration a = eta_r_ddot - k1 e - k2 e_dot is mapped to
the body frame (nu1_dot = R^T a1 - omega x nu1, omega_dot = T^-1 a2, neglecting T_dot omega,
small while roll and pitch stay small), and tau = M nu_dot_d + D(nu) nu + g(eta) with the
thesis's diagonal model M and D. For a level vehicle at rest with psi = 0 this is exactly
eq. 5.53 per DOF, so the needed forces of Table 5.2 follow. Thruster forces are
U = L^+ tau (eq. 4.51), brought within the thrusters' limits when asked (`scale_into_limits`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from firmware_stub.vehicle import Vehicle
from firmware_stub.vehicle_math import (
    cross,
    euler_rate_matrix,
    restoring_forces,
    rotation_matrix,
    thruster_allocation,
    wrap_angle,
)


@dataclass(frozen=True)
class Reference:
    """A reference trajectory sample: eta_r and its first two time derivatives (NED, rad)."""

    eta: np.ndarray
    eta_dot: np.ndarray = field(default_factory=lambda: np.zeros(6))
    eta_ddot: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True)
class ControlOutput:
    """What one control update demands."""

    wrench: np.ndarray  # tau = [X Y Z K M N], body frame
    thrust_n: np.ndarray  # U = L^+ tau per thruster (within limits if the controller saturates)
    error: np.ndarray  # e = eta - eta_r, angles wrapped to [-pi, pi)


class PDController:
    """Feedback-linearised PD reference tracking (thesis 5.3, eq. 5.53) for one vehicle."""

    def __init__(
        self,
        vehicle: Vehicle,
        k1: float | np.ndarray,
        k2: float | np.ndarray,
        *,
        saturate: bool = True,
    ) -> None:
        self.vehicle = vehicle
        self.k1 = np.broadcast_to(np.asarray(k1, dtype=float), (6,)).copy()
        self.k2 = np.broadcast_to(np.asarray(k2, dtype=float), (6,)).copy()
        if np.any(self.k1 <= 0) or np.any(self.k2 <= 0):
            raise ValueError("k1 and k2 must be positive (A - BK Hurwitz, eq. 5.48)")
        self.saturate = saturate
        self.m = np.diag(vehicle.M_RB + vehicle.M_A)  # m_x of eq. 5.53, added mass included

    def update(self, eta: np.ndarray, nu: np.ndarray, reference: Reference) -> ControlOutput:
        """One control step from the measured eta, nu (yaw may be unwrapped)."""
        eta = np.asarray(eta, dtype=float)
        nu = np.asarray(nu, dtype=float)
        phi, theta, psi = eta[3:]
        R = rotation_matrix(phi, theta, psi)
        T = euler_rate_matrix(phi, theta)
        eta_dot = np.concatenate([R @ nu[:3], T @ nu[3:]])
        error = eta - reference.eta
        error[3:] = wrap_angle(error[3:])
        error_dot = eta_dot - reference.eta_dot
        a = reference.eta_ddot - self.k1 * error - self.k2 * error_dot
        nu_dot_d = np.concatenate([R.T @ a[:3] - cross(nu[3:], nu[:3]), np.linalg.solve(T, a[3:])])
        v = self.vehicle
        damping = (v.damping_linear + v.damping_quadratic * np.abs(nu)) * nu
        g = restoring_forces(R, v.weight_n, v.buoyancy_n, v.r_G_m, v.r_B_m)
        wrench = self.m * nu_dot_d + damping + g
        thrust = thruster_allocation(v.L_pinv, wrench)
        if self.saturate:
            thrust = scale_into_limits(v, g, thrust)
        return ControlOutput(wrench=wrench, thrust_n=thrust, error=error)


def scale_into_limits(vehicle: Vehicle, g: np.ndarray, thrust_n: np.ndarray) -> np.ndarray:
    """Saturate by keeping the hydrostatic part U_g = L^+ g(eta) and scaling the rest.

    U = U_g + s (U - U_g) with the largest s in [0, 1] that keeps every thruster within
    [-max_reverse_n, max_forward_n]. Unlike clipping each thruster (eq. 4.52), the
    correction keeps its direction: when both heave thrusters of the thesis vehicle clip at
    the same force, their unequal lever arms (0.145 m, 0.135 m) pitch it over.
    """
    low, high = -vehicle.max_reverse_n, vehicle.max_forward_n
    hold = np.clip(vehicle.L_pinv @ g, low, high)
    correction = thrust_n - hold
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(correction > 0, (high - hold) / correction, (low - hold) / correction)
    scale = float(np.min(room[correction != 0], initial=1.0))
    return hold + min(max(scale, 0.0), 1.0) * correction
