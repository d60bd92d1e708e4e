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

With `kinematics="thesis"` (the plant integrating eta_dot = nu, thesis eq. 5.38) the law is
eq. 5.53 per DOF exactly as the thesis writes it: eta_dot = nu and nu_dot_d = a, no frame
change, so each DOF is driven on its own whatever the attitude.

This runs every control tick, on lockstep's critical path, so it is plain floats (R and T as
rows, T^-1 in closed form instead of a linear solve), where numpy's per-call cost would exceed
the arithmetic; only L^+ tau stays in numpy (its BLAS rounds differently from floats). Every
elementwise step is the numpy expression's, in its order: the results are numpy's bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from firmware_stub.vehicle import Vehicle
from firmware_stub.vehicle_math import (
    KINEMATICS,
    Vec3,
    attitude_rows,
    cross3,
    mat_t_vec,
    mat_vec,
    pose_error,
    restoring_force_terms,
    rotation_rows,
    thruster_allocation,
)

State = list[float] | np.ndarray  # eta or nu: floats (a lockstep tick's) or an array


def floats(values: State) -> list[float]:
    """values as a list of floats, without a numpy round trip when they are one already."""
    return values if type(values) is list else np.asarray(values, dtype=float).tolist()


@dataclass(frozen=True)
class Reference:
    """A reference trajectory sample: eta_r and its first two time derivatives (NED, rad)."""

    eta: np.ndarray
    eta_dot: np.ndarray = field(default_factory=lambda: np.zeros(6))
    eta_ddot: np.ndarray = field(default_factory=lambda: np.zeros(6))

    @cached_property
    def rows(self) -> tuple[list[float], list[float], list[float]]:
        """eta, eta_dot, eta_ddot as floats, taken once (a mission's references are reused
        every tick)."""
        return self.eta.tolist(), self.eta_dot.tolist(), self.eta_ddot.tolist()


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
        kinematics: str = "full",
    ) -> None:
        if kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, got {kinematics!r}")
        self.thesis_kinematics = kinematics == "thesis"
        self.vehicle = vehicle
        self.k1 = np.broadcast_to(np.asarray(k1, dtype=float), (6,)).copy()
        self.k2 = np.broadcast_to(np.asarray(k2, dtype=float), (6,)).copy()
        if np.any(self.k1 <= 0) or np.any(self.k2 <= 0):
            raise ValueError("k1 and k2 must be positive (A - BK Hurwitz, eq. 5.48)")
        self.saturate = saturate
        self.m = np.diag(vehicle.M_RB + vehicle.M_A)  # m_x of eq. 5.53, added mass included
        # per-tick constants as plain floats: float arithmetic beats numpy on 3- and 6-vectors
        self._k1, self._k2, self._m = self.k1.tolist(), self.k2.tolist(), self.m.tolist()
        self._d_lin = vehicle.damping_linear.tolist()
        self._d_quad = vehicle.damping_quadratic.tolist()
        self._r_G = vehicle.r_G_m.tolist()
        self._r_B = vehicle.r_B_m.tolist()
        # zipped once: fewer iterables for the per-tick comprehensions to walk
        self._gains = tuple(zip(self._k1, self._k2, strict=True))
        self._model = tuple(zip(self._m, self._d_lin, self._d_quad, strict=True))

    def update(
        self,
        eta: State,
        nu: State,
        reference: Reference,
        active: np.ndarray | None = None,
    ) -> ControlOutput:
        """One control step from the measured eta, nu (yaw may be unwrapped).

        active: per DOF, False where it has no valid measurement: its wrench component
        (restoring force included) is 0, so no thruster pushes along it (the body axis
        of that DOF; the same for a vehicle near level). None: all six active.
        """
        eta_rows, nu_rows = floats(eta), floats(nu)
        phi, theta, psi = eta_rows[3:]
        nu1, omega = nu_rows[:3], nu_rows[3:]
        if self.thesis_kinematics:
            R = rotation_rows(phi, theta, psi)
            eta_dot = nu_rows
        else:
            R, T, T_inv = attitude_rows(phi, theta, psi)
            eta_dot = [*mat_vec(R, nu1), *mat_vec(T, omega)]
        r_eta, r_dot, r_ddot = reference.rows
        error = pose_error(eta_rows, r_eta)
        # a = eta_r_ddot - k1 e - k2 e_dot, e_dot = eta_dot - eta_r_dot
        a = [
            r_ddot - k1 * e - k2 * (x_dot - r_dot)
            for r_ddot, (k1, k2), e, x_dot, r_dot in zip(
                r_ddot, self._gains, error, eta_dot, r_dot, strict=True
            )
        ]
        if self.thesis_kinematics:
            nu_dot_d = a
        else:
            nu1_dot = _minus(mat_t_vec(R, a[:3]), cross3(omega, nu1))
            nu_dot_d = [*nu1_dot, *mat_vec(T_inv, a[3:])]
        v = self.vehicle
        g = restoring_force_terms(R[2], v.weight_n, v.buoyancy_n, self._r_G, self._r_B)
        # tau = M nu_dot_d + D(nu) nu + g(eta), D(nu) = diag(d_lin + d_quad |nu|)
        wrench_rows = [
            m * n_dot + (d_lin + d_quad * abs(n)) * n + g_i
            for (m, d_lin, d_quad), n_dot, n, g_i in zip(
                self._model, nu_dot_d, nu_rows, g, strict=True
            )
        ]
        if active is not None:
            on = np.asarray(active).tolist()
            wrench_rows = [w if a_i else 0.0 for w, a_i in zip(wrench_rows, on, strict=True)]
            g = [g_i if a_i else 0.0 for g_i, a_i in zip(g, on, strict=True)]
        wrench = np.array(wrench_rows)
        thrust = thruster_allocation(v.L_pinv, wrench)
        if self.saturate:
            thrust = scale_into_limits(v, np.array(g), thrust)
        error = np.array(error)
        return ControlOutput(wrench=wrench, thrust_n=thrust, error=error)


def _minus(a: Vec3, b: Vec3) -> Vec3:
    """a - b of two 3-vectors, as floats."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale_into_limits(vehicle: Vehicle, g: np.ndarray, thrust_n: np.ndarray) -> np.ndarray:
    """Saturate by keeping the hydrostatic part U_g = L^+ g(eta) and scaling the rest.

    U = U_g + s (U - U_g) with the largest s in [0, 1] that keeps every thruster within
    [-max_reverse_n, max_forward_n]. Unlike clipping each thruster (eq. 4.52), the
    correction keeps its direction: when both heave thrusters of the thesis vehicle clip at
    the same force, their unequal lever arms (0.145 m, 0.135 m) pitch it over.
    """
    low, high = -vehicle.thrust_curve.max_reverse_n, vehicle.thrust_curve.max_forward_n
    hold = (vehicle.L_pinv @ g).tolist()
    correction = thrust_n.tolist()
    scale = 1.0
    for i, h in enumerate(hold):  # one pass: hold, correction, and the s each allows
        # np.minimum(np.maximum(h, low), high) (NaN stays NaN), without min and max calls
        h = hold[i] = high if h > high else low if h < low else h
        c = correction[i] = correction[i] - h
        # the s at which this thruster reaches the limit it heads for
        reach = (high - h) / c if c > 0 else (low - h) / c if c < 0 else 1.0
        if reach < scale:
            scale = reach
    scale = 0.0 if scale < 0.0 else scale
    return np.array([h + scale * c for h, c in zip(hold, correction, strict=True)])
