"""Tables 5.2 and 5.3 of the thesis from the PD controller at t = 0, within 0.5 %."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firmware_stub.controller import PDController, Reference
from firmware_stub.vehicle import Vehicle

REFERENCES = {
    1: [0, 0, 0, 0, 0, 0],
    2: [5, 0, 0, 0, 0, 0],
    3: [-3, 3, 0, 0, 0, math.pi / 2],
}
# Table 5.2: needed net force surge, sway, heave (N), yaw torque (N m)
TABLE_5_2 = {1: (0, 0, -76.678, 0), 2: (1355, 0, -76.678, 0), 3: (-813, 982, -76.678, 6.76)}
# Table 5.3: U1..U4 (N), computed by the thesis with W - B = 76.86 N (thesis-model.md)
TABLE_5_3 = {
    1: (0, 0, 37.1, 39.8),
    2: (677.78, 677.78, 97.57, -20.71),
    3: (-381.2, -432.1, 0.75, 76.1),
}


def initial_output(vehicle: Vehicle, case: int):
    pd = PDController(vehicle, k1=9.0, k2=6.0, saturate=False)
    return pd.update(np.zeros(6), np.zeros(6), Reference(eta=np.array(REFERENCES[case], float)))


def close(actual: float, expected: float) -> bool:
    return abs(actual - expected) <= 0.005 * abs(expected) + 1e-9


@pytest.mark.parametrize("case", [1, 2, 3])
def test_table_5_2_needed_net_forces(thesis_vehicle: Vehicle, case: int) -> None:
    wrench = initial_output(thesis_vehicle, case).wrench
    X, Y, Z, N = wrench[[0, 1, 2, 5]]
    for actual, expected in zip((X, Y, Z, N), TABLE_5_2[case], strict=True):
        assert close(actual, expected), (actual, expected)
    assert wrench[3] == 0.0 and wrench[4] == 0.0


@pytest.mark.parametrize("case", [1, 2, 3])
def test_table_5_3_propeller_inputs(thesis_vehicle: Vehicle, case: int) -> None:
    vehicle = dataclasses.replace(thesis_vehicle, buoyancy_n=thesis_vehicle.weight_n - 76.86)
    thrust = initial_output(vehicle, case).thrust_n
    for actual, expected in zip(thrust, TABLE_5_3[case], strict=True):
        assert close(actual, expected), (thrust, TABLE_5_3[case])


def test_allocation_drops_what_the_thrusters_cannot_reach(thesis_vehicle: Vehicle) -> None:
    # case 3 demands 982 N of sway; L^+ can only return the reachable part of the wrench
    out = initial_output(thesis_vehicle, 3)
    reached = thesis_vehicle.L @ out.thrust_n
    assert reached[1] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(reached[[0, 2, 4, 5]], out.wrench[[0, 2, 4, 5]], atol=1e-9)
