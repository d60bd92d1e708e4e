"""Thruster actuation: saturation and an optional first-order lag on each thruster's force."""

from __future__ import annotations

import math

import numpy as np

from firmware_stub.vehicle import Vehicle
from firmware_stub.vehicle_math import saturate_thrust


def thruster_lag(f_actual: np.ndarray, f_command: np.ndarray, dt: float, T: float) -> np.ndarray:
    """Exact step of T f_dot = f_cmd - f over dt (f_cmd held); T = 0 means no lag."""
    if T <= 0.0:
        return np.array(f_command, dtype=float)
    return f_actual + (f_command - f_actual) * (1.0 - math.exp(-dt / T))


class ThrusterBank:
    """Commanded -> actual thruster forces for one vehicle; `ideal` skips limits and lag."""

    def __init__(self, vehicle: Vehicle, ideal: bool = False) -> None:
        self.vehicle = vehicle
        self.ideal = ideal
        self.commanded_n = np.zeros(vehicle.n_thrusters)
        self.actual_n = np.zeros(vehicle.n_thrusters)
        self._limits_n = (vehicle.max_reverse_n, vehicle.max_forward_n)  # built once: per tick

    def command(self, thrust_n: np.ndarray) -> None:
        """Set the force demand (N per thruster), saturated unless ideal."""
        thrust_n = np.asarray(thrust_n, dtype=float)
        if thrust_n.shape != (self.vehicle.n_thrusters,):
            raise ValueError(
                f"{self.vehicle.name} has {self.vehicle.n_thrusters} thrusters, "
                f"got {thrust_n.size} commands"
            )
        if not self.ideal:
            thrust_n = saturate_thrust(thrust_n, *self._limits_n)
        self.commanded_n = thrust_n

    @property
    def time_constant_s(self) -> float:
        """The lag in effect: the vehicle's, or 0 when ideal."""
        return 0.0 if self.ideal else self.vehicle.thruster_time_constant_s

    @property
    def lag_free(self) -> bool:
        """Actual forces equal the command after every step: thrust changes only with commands."""
        return self.time_constant_s <= 0.0

    def advance(self, dt: float) -> np.ndarray:
        """Actual forces after dt of lag (N). Without lag they are the commanded array itself
        (`command` replaces it, nothing changes it in place), so the plant's L U, worked out
        once per thrust array, is not redone every step."""
        T = self.time_constant_s
        if T > 0.0:
            self.actual_n = thruster_lag(self.actual_n, self.commanded_n, dt, T)
        else:
            self.actual_n = self.commanded_n
        return self.actual_n
