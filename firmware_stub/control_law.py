"""Control laws behind one interface, so every transport and the Pi run the same code.

A law maps the measured state at a time to a `Demand`: thruster forces, or (for the
thesis's ideal-actuator runs, section 5.3.3) a body wrench applied directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from firmware_stub.controller import PDController
from firmware_stub.mission import Mission
from firmware_stub.vehicle import Vehicle
from firmware_stub.vehicle_math import restoring_forces, rotation_matrix

OUTPUTS = ("thrusters", "wrench")


@dataclass(frozen=True)
class Demand:
    """One control update's output."""

    wrench: np.ndarray  # tau = [X Y Z K M N]: demanded, or what thrust_n gives (L U)
    thrust_n: np.ndarray  # per thruster; for a wrench demand L^+ tau, for reference only
    apply_wrench: bool = False  # True: tau goes straight to the body, not through thrusters
    reference_eta: np.ndarray | None = None
    error_eta: np.ndarray | None = None


class ControlLaw(Protocol):
    def demand(self, time_s: float, eta: np.ndarray, nu: np.ndarray) -> Demand: ...


class ConstantThrust:
    """Open loop: the same thruster forces at every update (thesis 5.2, Table 5.1)."""

    def __init__(self, vehicle: Vehicle, thrust_n: np.ndarray) -> None:
        self.thrust_n = np.asarray(thrust_n, dtype=float)
        self.wrench = vehicle.L @ self.thrust_n

    def demand(self, time_s: float, eta: np.ndarray, nu: np.ndarray) -> Demand:
        return Demand(wrench=self.wrench, thrust_n=self.thrust_n)


def scale_into_limits(vehicle: Vehicle, eta: np.ndarray, thrust_n: np.ndarray) -> np.ndarray:
    """Saturate by keeping the hydrostatic part U_g = L^+ g(eta) and scaling the rest.

    U = U_g + s (U - U_g) with the largest s in [0, 1] that keeps every thruster within
    [-max_reverse_n, max_forward_n]. Unlike clipping each thruster (eq. 4.52), the
    correction keeps its direction: when both heave thrusters of the thesis vehicle clip at
    the same force, their unequal lever arms (0.145 m, 0.135 m) pitch it over.
    """
    g = restoring_forces(
        rotation_matrix(*eta[3:]),
        vehicle.weight_n,
        vehicle.buoyancy_n,
        vehicle.r_G_m,
        vehicle.r_B_m,
    )
    low, high = -vehicle.max_reverse_n, vehicle.max_forward_n
    hold = np.clip(vehicle.L_pinv @ g, low, high)
    correction = thrust_n - hold
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(correction > 0, (high - hold) / correction, (low - hold) / correction)
    scale = float(np.min(room[correction != 0], initial=1.0))
    return hold + min(max(scale, 0.0), 1.0) * correction


class PDLaw:
    """The thesis PD (eq. 5.53) tracking a mission; output as thruster forces or a wrench.

    scale_saturation: give the PD controller `saturate=False` and saturate with
    `scale_into_limits` instead (the Pi controller's choice for real thrusters).
    """

    def __init__(
        self,
        pd: PDController,
        mission: Mission,
        output: str = "thrusters",
        *,
        scale_saturation: bool = False,
    ) -> None:
        if output not in OUTPUTS:
            raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
        self.pd = pd
        self.mission = mission
        self.apply_wrench = output == "wrench"
        self.scale_saturation = scale_saturation

    def demand(self, time_s: float, eta: np.ndarray, nu: np.ndarray) -> Demand:
        reference = self.mission.reference(time_s)
        out = self.pd.update(eta, nu, reference)
        thrust = out.thrust_n
        if self.scale_saturation:
            thrust = scale_into_limits(self.pd.vehicle, eta, thrust)
        return Demand(
            wrench=out.wrench,
            thrust_n=thrust,
            apply_wrench=self.apply_wrench,
            reference_eta=reference.eta,
            error_eta=out.error,
        )
