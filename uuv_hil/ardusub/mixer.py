"""AP_Motors6DOF-style mixing of the six pilot axes to thruster PWMs.

Follows libraries/AP_Motors/AP_Motors6DOF.cpp: output_armed_stabilizing() for frames other
than VECTORED and VECTORED_6DOF, output_armed_stabilizing_vectored() (forward/vertical
decoupling on the four horizontal thrusters) and output_armed_stabilizing_vectored_6dof()
(roll/pitch/throttle and yaw/forward/lateral normalised separately), then
calc_thrust_to_pwm(): PWM = 1500 + 400 * demand, clamped to MOT_PWM_MIN/MAX.
"""

from __future__ import annotations

import numpy as np

from firmware_stub.vehicle import MIXER_AXES, Vehicle

ROLL, PITCH, YAW, THROTTLE, FORWARD, LATERAL = range(len(MIXER_AXES))
FRAME_VECTORED, FRAME_VECTORED_6DOF = 1, 2
PWM_NEUTRAL_US, PWM_HALF_RANGE_US = 1500.0, 400.0

# AP_Motors6DOF.cpp forward_coupling_direction[]: which horizontal thrusters are "rear"
# for forward (-1) or backward (+1) travel on the VECTORED frame.
_FORWARD_COUPLING_DIRECTION = np.array([-1, -1, 1, 1])


class Mixer:
    """Demands in [-1, 1] per axis (roll, pitch, yaw, throttle, forward, lateral) -> PWM."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.factors = vehicle.mixer_matrix  # n x 6
        self.frame_config = vehicle.frame_config
        self._rpt = self.factors[:, [ROLL, PITCH, THROTTLE]]
        self._yfl = self.factors[:, [YAW, FORWARD, LATERAL]]

    def demands(self, axes: np.ndarray, fv_coupling_k: float = 1.0) -> np.ndarray:
        """Per-thruster demand in [-1, 1] (AP_Motors6DOF _thrust_rpyt_out)."""
        axes = np.clip(np.asarray(axes, dtype=float), -1.0, 1.0)
        if self.frame_config == FRAME_VECTORED_6DOF:
            rpt = self._rpt @ axes[[ROLL, PITCH, THROTTLE]]
            yfl = self._yfl @ axes[[YAW, FORWARD, LATERAL]]
            rpt_max = max(1.0, float(np.max(np.abs(rpt))))
            yfl_max = max(1.0, float(np.max(np.abs(yfl))))
            return np.clip(rpt / rpt_max + yfl / yfl_max, -1.0, 1.0)
        if self.frame_config == FRAME_VECTORED:
            return np.clip(self._vectored_linear(axes, fv_coupling_k), -1.0, 1.0)
        return np.clip(self.factors @ axes, -1.0, 1.0)

    def _vectored_linear(self, axes: np.ndarray, fv_coupling_k: float) -> np.ndarray:
        """Mix with the rear horizontal thrusters' forward demand limited by |throttle|."""
        limit = max(0.0, 1.0 - fv_coupling_k * abs(axes[THROTTLE]))
        forward = np.full(len(self.factors), axes[FORWARD])
        if axes[FORWARD] != 0.0:
            direction = np.zeros(len(self.factors))
            k = min(len(direction), len(_FORWARD_COUPLING_DIRECTION))
            direction[:k] = _FORWARD_COUPLING_DIRECTION[:k]
            rear = (direction != 0) & ((axes[FORWARD] < 0) == (direction < 0))
            forward[rear] = np.clip(axes[FORWARD], -limit, limit)
        rpy = self.factors[:, [ROLL, PITCH, YAW]] @ axes[[ROLL, PITCH, YAW]]
        return (
            rpy
            + axes[THROTTLE] * self.factors[:, THROTTLE]
            + forward * self.factors[:, FORWARD]
            + axes[LATERAL] * self.factors[:, LATERAL]
        )


def demand_to_pwm(demand: np.ndarray, pwm_min: float, pwm_max: float) -> np.ndarray:
    """calc_thrust_to_pwm: 1500 + 400 * demand, clamped to MOT_PWM_MIN/MAX, whole us."""
    pwm = PWM_NEUTRAL_US + PWM_HALF_RANGE_US * np.asarray(demand, dtype=float)
    return np.clip(np.trunc(pwm), pwm_min, pwm_max)
