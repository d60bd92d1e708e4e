"""The compiled kernel against the reference model, and Plant's behaviour on the fast path.

The oracle is `ReferencePlant`: Plant.step as it was before the kernel, built from the
readable reference functions (dynamics.state_derivative, integrator.rk4_step, kinematics).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from firmware_stub.vehicle import HullPart, Vehicle, load_vehicle
from firmware_stub.vehicle_math import KINEMATICS
from uuv_hil.model.actuators import ThrusterBank
from uuv_hil.model.compiled import (
    force_terms_compiled,
    navigation_compiled,
    pack_params,
    rk4_steps,
    state_derivative_compiled,
)
from uuv_hil.model.current import CurrentModel, OceanCurrent
from uuv_hil.model.dynamics import (
    FIDELITIES,
    acceleration,
    force_terms,
    model_params,
    state_derivative,
)
from uuv_hil.model.integrator import rk4_step
from uuv_hil.model.kinematics import (
    euler_from_quaternion,
    quaternion_from_euler,
    rotation_from_quaternion,
    specific_force,
    unwrap_yaw,
)
from uuv_hil.model.plant import STATE_COMPONENTS, DivergenceError, Plant

VEHICLES = Path(__file__).resolve().parents[1] / "configs" / "vehicles"
TOLERANCE = 1e-9


def _offset_vehicle() -> Vehicle:
    """bluerov2 (CG off the origin) with the CB off-centre and products of inertia too."""
    base = load_vehicle(VEHICLES / "bluerov2.toml")
    inertia = base.inertia_kg_m2 + np.array(
        [[0.0, -0.01, 0.005], [-0.01, 0.0, -0.008], [0.005, -0.008, 0.0]]
    )
    return dataclasses.replace(base, r_B_m=np.array([0.01, -0.004, -0.01]), inertia_kg_m2=inertia)


def _hulled_vehicle() -> Vehicle:
    """The offset vehicle with a hull: a box over two cylinders along x and one along z,
    so that the free surface (partial buoyancy, moved CB, scaled added mass) acts."""
    base = _offset_vehicle()
    hull = (
        HullPart("box", np.array([0.0, 0.0, -0.05]), np.array([0.45, 0.34, 0.1])),
        HullPart("cylinder", np.array([0.0, -0.1, 0.05]), np.array([0.4, 0.12]), "x"),
        HullPart("cylinder", np.array([0.0, 0.1, 0.05]), np.array([0.4, 0.12]), "x"),
        HullPart("cylinder", np.array([0.1, 0.0, 0.0]), np.array([0.2, 0.08]), "z"),
    )
    return dataclasses.replace(base, hull=hull)


VEHICLE_CASES = {
    "bluerov2": lambda: load_vehicle(VEHICLES / "bluerov2.toml"),
    "offset": _offset_vehicle,
    "hulled": _hulled_vehicle,
    "thesis_uuv": lambda: load_vehicle(VEHICLES / "thesis_uuv.toml"),
}


class ReferencePlant:
    """Plant.step built from the reference functions only (the behaviour to preserve)."""

    def __init__(self, plant: Plant) -> None:
        self.params = model_params(plant.vehicle, plant.fidelity, plant.kinematics)
        self.thesis_kinematics = plant.kinematics == "thesis"
        self.dt_s = plant.dt_s
        self.thrusters = ThrusterBank(plant.vehicle, ideal=plant.thrusters.ideal)
        self.current = OceanCurrent(plant.current.model)
        self.x = plant.x.copy()
        self.yaw = float(
            self.x[5] if self.thesis_kinematics else euler_from_quaternion(self.x[3:7])[2]
        )
        self.wrench: np.ndarray | None = None
        self.steps = 0

    def step(self) -> None:
        self.thrusters.advance(self.dt_s)
        v_start = self.current.velocity_ned.copy()
        v_end = self.current.advance(self.dt_s)
        a_c = (v_end - v_start) / self.dt_s  # the current goes linearly over the step
        tau = (
            self.wrench
            if self.wrench is not None
            else self.thrusters.vehicle.L @ (self.thrusters.actual_n)
        )

        def f(x: np.ndarray, t: float) -> np.ndarray:
            return state_derivative(x, tau, self.params, v_start + t * a_c, a_c)

        x = rk4_step(f, self.x, self.dt_s)
        if not self.thesis_kinematics:
            x[3:7] /= np.sqrt(x[3:7] @ x[3:7])
        self.steps += 1
        bad = ~np.isfinite(x) | (np.abs(x) > 1e6)
        if bad.any():
            i = int(np.argmax(bad))
            raise DivergenceError(self.steps * self.dt_s, STATE_COMPONENTS[i], float(x[i]))
        self.x = x
        if self.thesis_kinematics:
            self.yaw = float(x[5])
        else:
            self.yaw = unwrap_yaw(self.yaw, euler_from_quaternion(x[3:7])[2])


def _random_state(rng: np.random.Generator, kinematics: str = "full") -> np.ndarray:
    """Positions within a few metres of the surface (a hull there is partly wet), any
    attitude: a quaternion, or with thesis kinematics Euler angles beyond +-pi and a 0."""
    angles = rng.uniform(-4.0, 4.0, 3)
    attitude = [*angles, 0.0] if kinematics == "thesis" else quaternion_from_euler(*angles)
    return np.concatenate(
        [
            rng.normal(0.0, [5.0, 5.0, 0.3]),
            attitude,
            rng.normal(0.0, [1.0, 1.0, 1.0, 1.5, 1.5, 1.5]),
        ]
    )


@pytest.mark.parametrize("kinematics", KINEMATICS)
@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize("vehicle_name", VEHICLE_CASES)
def test_derivative_and_force_terms_match_reference(
    vehicle_name: str, fidelity: str, kinematics: str
) -> None:
    """The kernel's derivative, and the snapshot's force breakdown (Plant.state) term by
    term, against dynamics.state_derivative and dynamics.force_terms; the current and its
    rate random, the hull (if any) wet, dry or partly."""
    vehicle = VEHICLE_CASES[vehicle_name]()
    params = model_params(vehicle, fidelity, kinematics)
    packed = pack_params(params)
    rng = np.random.default_rng(7)
    for _ in range(300):
        x = _random_state(rng, kinematics)
        tau = rng.normal(0.0, [40, 40, 40, 5, 5, 5])
        v_c, a_c = rng.normal(0.0, 0.5, 3), rng.normal(0.0, 0.2, 3)
        current = np.concatenate([v_c, a_c])
        expected = state_derivative(x, tau, params, v_c, a_c)
        got = state_derivative_compiled(x, tau, packed, current)
        assert np.max(np.abs(got - expected)) <= TOLERANCE
        terms = force_terms(x, tau, params, v_c, a_c)
        rows, nu_dot = force_terms_compiled(x, tau, packed, current)
        for row, term in zip(rows, terms, strict=True):
            assert np.max(np.abs(row - term)) <= TOLERANCE
        assert np.max(np.abs(nu_dot - expected[7:])) <= TOLERANCE


def _command_at_random(
    plant: Plant, reference: ReferencePlant, rng: np.random.Generator, wrench: bool
) -> None:
    """The same random command to both: a wrench, or thrusts some of which saturate."""
    if wrench:
        tau = rng.normal(0.0, [30, 30, 30, 3, 3, 3])
        plant.command_wrench(tau)
        reference.wrench = tau
    else:
        thrust = rng.uniform(-60.0, 60.0, plant.vehicle.n_thrusters)
        plant.command_thrust(thrust)
        reference.thrusters.command(thrust)
        reference.wrench = None


def _assert_same_trajectory(
    plant: Plant, reference: ReferencePlant, rng: np.random.Generator, chunks: int, steps: int
) -> None:
    """Command, advance both by `steps`, compare state and unwrapped yaw after each chunk."""
    worst = 0.0
    for chunk in range(chunks):
        _command_at_random(plant, reference, rng, wrench=chunk % 2 == 0)
        plant.advance(steps * plant.dt_s)
        for _ in range(steps):
            reference.step()
        assert plant.steps == reference.steps
        worst = max(worst, np.max(np.abs(plant.x - reference.x)))
        worst = max(worst, abs(plant.state().eta[5] - reference.yaw))
    assert worst <= TOLERANCE


@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize(
    ("vehicle_name", "kinematics"),
    [("bluerov2", "full"), ("offset", "full"), ("hulled", "full"), ("hulled", "thesis")],
)
def test_batched_trajectory_matches_reference(
    vehicle_name: str, kinematics: str, fidelity: str
) -> None:
    """No lag, constant current: advance() batches; 3000 steps agree to 1e-9 (the hulled
    vehicle starts at the surface)."""
    rng = np.random.default_rng(11)
    x0 = _random_state(rng)
    plant = Plant(
        VEHICLE_CASES[vehicle_name](),
        fidelity=fidelity,
        kinematics=kinematics,
        dt_s=1e-3,
        eta0=np.concatenate([x0[:3], euler_from_quaternion(x0[3:7])]),
        nu0=x0[7:],
        current=CurrentModel(mean_ned_m_s=(0.3, -0.2, 0.05)),
    )
    assert plant.thrusters.lag_free and plant.current.constant
    _assert_same_trajectory(plant, ReferencePlant(plant), rng, chunks=12, steps=250)


@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize("vehicle_name", ["offset", "hulled"])
def test_step_by_step_trajectory_matches_reference(fidelity: str, vehicle_name: str) -> None:
    """Thruster lag and a Gauss-Markov current (its rate in M_A nu_c_dot): advance() steps
    one at a time."""
    vehicle = dataclasses.replace(VEHICLE_CASES[vehicle_name](), thruster_time_constant_s=0.05)
    current = CurrentModel(mean_ned_m_s=(0.2, 0.1, 0.0), sigma_m_s=0.3, time_constant_s=2.0)
    plant = Plant(vehicle, fidelity=fidelity, dt_s=1e-3, nu0=np.full(6, 0.3), current=current)
    assert not plant.thrusters.lag_free and not plant.current.constant
    _assert_same_trajectory(plant, ReferencePlant(plant), np.random.default_rng(5), 8, 250)


def test_yaw_unwraps_over_several_turns() -> None:
    plant = Plant(load_vehicle(VEHICLES / "thesis_uuv.toml"), dt_s=1e-2)
    reference = ReferencePlant(plant)
    wrench = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.0])
    plant.command_wrench(wrench)
    reference.wrench = wrench
    plant.advance(20.0)
    for _ in range(2000):
        reference.step()
    assert plant.state().eta[5] > 4 * math.pi
    assert abs(plant.state().eta[5] - reference.yaw) <= TOLERANCE


def test_batched_equals_stepped_exactly() -> None:
    vehicle = load_vehicle(VEHICLES / "bluerov2.toml")
    plants = [Plant(vehicle, dt_s=1e-3, nu0=np.array([0.5, 0, 0, 0, 0.2, 0.4])) for _ in "ab"]
    for plant in plants:
        plant.command_thrust(np.linspace(-30, 30, 6))
    plants[0].advance(0.5)
    for _ in range(500):
        plants[1].step()
    np.testing.assert_array_equal(plants[0].x, plants[1].x)
    assert plants[0].state().eta[5] == plants[1].state().eta[5]


def _sinking_plant(dt_s: float) -> Plant:
    """A plant 0.4 m above the divergence bound on z, sinking at 1 m/s."""
    return Plant(
        load_vehicle(VEHICLES / "thesis_uuv.toml"),
        dt_s=dt_s,
        eta0=np.array([0.0, 0.0, 1e6 - 0.4, 0.0, 0.0, 0.0]),
        nu0=np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
    )


@pytest.mark.parametrize("batched", [True, False])
def test_divergence_names_component_and_time(batched: bool) -> None:
    plant = _sinking_plant(1e-2)
    reference = ReferencePlant(plant)
    with pytest.raises(DivergenceError) as expected:
        for _ in range(1000):
            reference.step()
    held = plant.x
    with pytest.raises(DivergenceError) as got:
        if batched:
            plant.advance(10.0)
        else:
            for _ in range(1000):
                plant.step()
    assert got.value.component == expected.value.component == "z"
    assert got.value.time_s == expected.value.time_s
    assert plant.steps == reference.steps
    np.testing.assert_allclose(plant.x, reference.x, rtol=0, atol=TOLERANCE)
    assert plant.x[2] <= 1e6  # the last good state stays
    assert held[2] == 1e6 - 0.4  # and whoever held the old state still has it


def test_divergence_on_nan_wrench() -> None:
    plant = Plant(load_vehicle(VEHICLES / "thesis_uuv.toml"), dt_s=1e-3)
    plant.command_wrench([0.0, 0.0, 0.0, 0.0, float("nan"), 0.0])
    with pytest.raises(DivergenceError, match="component x = nan") as err:
        plant.advance(1.0)
    assert err.value.component == "x"
    assert err.value.time_s == pytest.approx(1e-3)
    assert plant.steps == 1
    assert np.all(np.isfinite(plant.x))


def test_kernel_reports_bad_step_and_keeps_last_good_state() -> None:
    plant = _sinking_plant(1e-2)
    x = plant.x.copy()
    taken, bad, value, _ = rk4_steps(
        x, np.zeros(6), np.zeros(6), pack_params(plant.params), 1e-2, 1000, 0.0
    )
    assert STATE_COMPONENTS[bad] == "z"
    assert value > 1e6 >= x[2]
    assert 30 < taken < 50


def test_advance_rounds_to_whole_steps_and_ignores_non_positive() -> None:
    plant = Plant(load_vehicle(VEHICLES / "thesis_uuv.toml"), dt_s=1e-3)
    x0 = plant.x.copy()
    plant.advance(0.0)
    plant.advance(-1.0)
    plant.advance(0.0004)
    assert plant.steps == 0
    np.testing.assert_array_equal(plant.x, x0)
    plant.advance(0.0016)
    assert plant.steps == 2
    assert plant.time_s == pytest.approx(2e-3)


def test_command_switching_and_state_snapshot() -> None:
    vehicle = load_vehicle(VEHICLES / "bluerov2.toml")
    plant = Plant(vehicle, dt_s=1e-3)
    plant.command_wrench(np.array([10.0, 0, 0, 0, 0, 0]))
    plant.advance(0.1)
    plant.command_thrust(np.full(6, 100.0))  # saturates at max_forward_n
    plant.advance(0.1)
    state = plant.state()
    np.testing.assert_array_equal(
        state.thrust_actual_n, np.full(6, vehicle.thrust_curve.max_forward_n)
    )
    np.testing.assert_allclose(state.forces.thrust, vehicle.L @ state.thrust_actual_n)
    reference = ReferencePlant(plant)
    expected = force_terms(
        plant.x, vehicle.L @ state.thrust_actual_n, reference.params, plant.current.velocity_ned
    )
    got = acceleration(plant.x, reference.params, expected.total())
    np.testing.assert_allclose(state.nu_dot, got, atol=1e-9)
    np.testing.assert_allclose(state.eta[3:5], euler_from_quaternion(state.quaternion)[:2])
    assert state.time_s == pytest.approx(0.2)
    with pytest.raises(ValueError, match="6 components"):
        plant.command_wrench([1.0, 2.0])


def test_snapshot_after_advance_follows_a_new_command() -> None:
    """The force terms the last advance left are dropped by a new command: the snapshot is
    always that of the present state and wrench."""
    plant = Plant(load_vehicle(VEHICLES / "bluerov2.toml"), dt_s=1e-3)
    plant.command_thrust(np.full(6, 20.0))
    plant.advance(0.05)
    fresh = force_terms_compiled(
        plant.x, plant.vehicle.L @ plant.thrusters.actual_n, plant.packed_params, np.zeros(6)
    )
    np.testing.assert_array_equal(plant.state().nu_dot, fresh[1])
    wrench = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 5.0])
    plant.command_wrench(wrench)
    expected = force_terms_compiled(plant.x, wrench, plant.packed_params, np.zeros(6))
    np.testing.assert_array_equal(plant.state().forces.thrust, wrench)
    np.testing.assert_array_equal(plant.nu_dot(), expected[1])


def test_navigation_vector_matches_the_reference_kinematics() -> None:
    rng = np.random.default_rng(7)
    q = rng.normal(size=4)
    x = np.concatenate([rng.normal(size=3), q / np.linalg.norm(q), rng.normal(size=6)])
    nu, nu_dot = x[7:13], rng.normal(size=6)
    P = pack_params(model_params(load_vehicle(VEHICLES / "bluerov2.toml"), "full"))
    nav = navigation_compiled(x, P, nu_dot, 9.80665)
    R = rotation_from_quaternion(x[3:7])
    np.testing.assert_allclose(nav[0:3], x[0:3], atol=1e-12)
    np.testing.assert_allclose(nav[3:6], R @ nu[:3], atol=1e-12)
    np.testing.assert_allclose(nav[6:10], x[3:7], atol=1e-12)
    np.testing.assert_allclose(nav[10:13], nu[3:], atol=1e-12)
    np.testing.assert_allclose(nav[13:16], specific_force(R, nu, nu_dot, 9.80665), atol=1e-12)


def test_navigation_vector_under_thesis_kinematics() -> None:
    """eta_dot = nu: the NED velocity is nu_1 and the quaternion that of [phi theta psi]."""
    rng = np.random.default_rng(8)
    vehicle = load_vehicle(VEHICLES / "bluerov2.toml")
    P = pack_params(model_params(vehicle, "full", "thesis"))
    x = np.concatenate([rng.normal(size=3), rng.uniform(-1, 1, 3), [0.0], rng.normal(size=6)])
    nu, nu_dot = x[7:13], rng.normal(size=6)
    nav = navigation_compiled(x, P, nu_dot, 9.80665)
    q = quaternion_from_euler(*x[3:6])
    R = rotation_from_quaternion(q)
    np.testing.assert_allclose(nav[3:6], nu[:3], atol=1e-12)
    np.testing.assert_allclose(nav[6:10], q, atol=1e-12)
    np.testing.assert_allclose(nav[13:16], specific_force(R, nu, nu_dot, 9.80665), atol=1e-12)
