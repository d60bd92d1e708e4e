"""The simulated vehicle over time: state, thrusters, current and the RK4 step.

No I/O and no clock: the caller (scenario runner, MAVLink endpoint, lockstep loop) decides
when to command and how far to advance, so the same plant serves every transport.
Integration runs in the compiled kernel (`compiled.rk4_steps`); `advance` hands it a whole
stretch of steps at once when nothing changes between them (no thruster lag, constant
current), which is where most of the speed comes from. Such an advance also works out the
force terms at the state it reaches, which `state` and `nu_dot` then read until a command
changes them: a lockstep tick and a SITL frame both advance, then take the snapshot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from firmware_stub.vehicle import Vehicle
from firmware_stub.vehicle_math import quaternion_euler
from uuv_hil.model.actuators import ThrusterBank
from uuv_hil.model.compiled import force_terms_compiled, pack_params, rk4_steps
from uuv_hil.model.current import CurrentModel, OceanCurrent
from uuv_hil.model.dynamics import STATE_SIZE, ForceTerms, model_params
from uuv_hil.model.kinematics import quaternion_from_euler

STATE_COMPONENTS = ("x", "y", "z", "q0", "q1", "q2", "q3", "u", "v", "w", "p", "q", "r")


class DivergenceError(RuntimeError):
    """The state became NaN or infinite (or left any plausible range)."""

    def __init__(self, time_s: float, component: str, value: float) -> None:
        self.time_s = time_s
        self.component = component
        self.value = value
        super().__init__(
            f"simulation diverged at t = {time_s:.4f} s: state component {component} = {value}"
        )

    def __reduce__(self) -> tuple[type, tuple[float, str, float]]:
        """Picklable, so a run that diverged in a worker process reaches the driver as is."""
        return (type(self), (self.time_s, self.component, self.value))


@dataclass(frozen=True)
class VehicleState:
    """A snapshot of the vehicle: eta with yaw unwrapped, body velocities and what drives them."""

    time_s: float
    eta: np.ndarray  # [x y z phi theta psi] m, rad (NED; psi unwrapped)
    nu: np.ndarray  # [u v w p q r] m/s, rad/s (body FRD)
    nu_dot: np.ndarray  # body-frame acceleration
    quaternion: np.ndarray  # body -> NED, scalar first
    thrust_commanded_n: np.ndarray
    thrust_actual_n: np.ndarray
    forces: ForceTerms
    current_ned_m_s: np.ndarray

    @property
    def depth_m(self) -> float:
        return float(self.eta[2])


class Motion(NamedTuple):
    """Where the vehicle is and how it moves at one instant, as floats: what ideal navigation
    sensors read, and all a lockstep tick sends (`uuv_hil.hil.lockstep.tick_fields`)."""

    time_s: float
    position_ned: list[float]  # x y z, m
    quaternion: list[float]  # body -> NED, scalar first
    nu: list[float]  # [u v w p q r] m/s, rad/s (body FRD)
    nu_dot: list[float]  # body-frame acceleration

    @classmethod
    def of(cls, state: VehicleState) -> Motion:
        """A snapshot's motion (what `Plant.motion` gives at the snapshot's instant)."""
        return cls(
            state.time_s,
            state.eta[:3].tolist(),
            state.quaternion.tolist(),
            state.nu.tolist(),
            state.nu_dot.tolist(),
        )


class Plant:
    """6-DOF vehicle integrated with fixed-step RK4; commands are held over each step."""

    def __init__(
        self,
        vehicle: Vehicle,
        *,
        fidelity: str = "full",
        kinematics: str = "full",
        dt_s: float = 1e-3,
        eta0: np.ndarray | None = None,
        nu0: np.ndarray | None = None,
        current: CurrentModel | None = None,
        ideal_thrusters: bool = False,
    ) -> None:
        if dt_s <= 0:
            raise ValueError("dt_s must be positive")
        self.vehicle = vehicle
        self.fidelity = fidelity
        self.kinematics = kinematics
        self.dt_s = dt_s
        self.params = model_params(vehicle, fidelity, kinematics)
        self.packed_params = pack_params(self.params)
        self.thrusters = ThrusterBank(vehicle, ideal=ideal_thrusters)
        self.current = OceanCurrent(current or CurrentModel())
        self._steady_current = np.concatenate([self.current.velocity_ned, np.zeros(3)])
        eta0 = np.zeros(6) if eta0 is None else np.asarray(eta0, dtype=float)
        nu0 = np.zeros(6) if nu0 is None else np.asarray(nu0, dtype=float)
        self.x = np.empty(STATE_SIZE)
        self.x[0:3] = eta0[:3]
        if kinematics == "thesis":
            self.x[3:7] = (*eta0[3:], 0.0)  # the thesis's state: Euler angles (eq. 5.37)
        else:
            self.x[3:7] = quaternion_from_euler(*eta0[3:])
        self.x[7:13] = nu0
        self._yaw = float(eta0[5])
        self._wrench: np.ndarray | None = None
        self._tau_of: np.ndarray | None = None  # the thrust array _tau_value is L times
        self._tau_value = np.zeros(6)
        # Thrust and current the same over every step: a stretch of steps is one call.
        self._held = self.thrusters.lag_free and self.current.constant
        # (F, nu_dot) at x with the present tau and current, left by the last advance;
        # None once anything they depend on has changed.
        self._forces: tuple[np.ndarray, np.ndarray] | None = None
        self.steps = 0

    @property
    def time_s(self) -> float:
        return self.steps * self.dt_s

    def command_thrust(self, thrust_n: np.ndarray) -> None:
        """Drive the vehicle through its thrusters (N per thruster)."""
        self.thrusters.command(thrust_n)
        self._wrench = None
        self._forces = None

    def command_wrench(self, tau: np.ndarray) -> None:
        """Apply an ideal body wrench [X Y Z K M N] directly (thesis 5.3.3), bypassing thrusters."""
        tau = np.array(tau, dtype=float)
        if tau.shape != (6,):
            raise ValueError(f"a wrench has 6 components [X Y Z K M N], got shape {tau.shape}")
        self._wrench = tau
        self._forces = None

    def _tau(self) -> np.ndarray:
        """The body wrench now: the commanded one, or L U of the actual thrusts (worked out
        once per thrust array: the thrusters make a new one whenever the forces change)."""
        if self._wrench is not None:
            return self._wrench
        actual = self.thrusters.actual_n
        if actual is not self._tau_of:
            self._tau_of, self._tau_value = actual, self.vehicle.L @ actual
        return self._tau_value

    def step(self) -> None:
        """Advance one physics step dt; the current goes linearly to its next sample."""
        self.thrusters.advance(self.dt_s)
        if self.current.constant:
            self._integrate(1, self._steady_current)
            return
        start = self.current.velocity_ned
        self.current.advance(self.dt_s)
        self._integrate(1, np.concatenate([start, self.current.rate_ned]))

    def advance(self, duration_s: float) -> None:
        """Advance by a whole number of steps covering duration_s (rounded to the step)."""
        n_steps = round(duration_s / self.dt_s)
        if not self._held:
            for _ in range(n_steps):
                self.step()
        elif n_steps > 0:
            # Thrust and current are the same at every step: one advance stands for them all.
            self.thrusters.advance(self.dt_s)
            self._integrate(n_steps, self._steady_current)
            # tau and the current stay as they were: the snapshot's force terms are these
            self._forces = force_terms_compiled(
                self.x, self._tau(), self.packed_params, self._steady_current
            )

    def _current_sample(self) -> np.ndarray:
        """[v_c, v_c_dot] (NED) now, as the kernel takes the current."""
        if self.current.constant:
            return self._steady_current
        return np.concatenate([self.current.velocity_ned, self.current.rate_ned])

    def _integrate(self, n_steps: int, current: np.ndarray) -> None:
        """RK4 over n_steps with the present tau, the current [v_c, v_c_dot] at the start;
        raise on divergence."""
        x = np.array(self.x, dtype=float)  # a new array: holders of the old state keep it
        taken, bad, value, self._yaw = rk4_steps(
            x, self._tau(), current, self.packed_params, self.dt_s, n_steps, self._yaw
        )
        self._forces = None
        self.x = x  # the last good state, also when a step diverged
        self.steps += taken
        if bad >= 0:
            raise DivergenceError(self.time_s, STATE_COMPONENTS[bad], value)

    def _force_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """(F, nu_dot) at this instant: the last advance's, or one compiled call."""
        if self._forces is None:
            return force_terms_compiled(
                self.x, self._tau(), self.packed_params, self._current_sample()
            )
        return self._forces

    def nu_dot(self) -> np.ndarray:
        """The body acceleration at this instant: `state().nu_dot` without the snapshot."""
        return self._force_terms()[1]

    def motion(self) -> Motion:
        """`Motion.of(self.state())`, the same floats, at a tenth of the snapshot's cost."""
        xs = self.x.tolist()
        if self.kinematics == "thesis":
            quaternion = quaternion_from_euler(*xs[3:6]).tolist()
        else:
            quaternion = xs[3:7]
        nu_dot = self._force_terms()[1].tolist()
        return Motion(self.time_s, xs[0:3], quaternion, xs[7:13], nu_dot)

    def snapshot(self) -> Snapshot:
        return Snapshot(self)

    def state(self) -> VehicleState:
        """The current snapshot, with the force terms and acceleration at this instant.

        The force terms are the last advance's or one compiled call
        (`compiled.force_terms_compiled`, held to `dynamics.force_terms` by the tests): the
        snapshot is taken every control tick, on lockstep's critical path.
        """
        x = self.x
        xs = x.tolist()  # floats: arithmetic on numpy scalars costs several times more
        current = self._current_sample()
        F, nu_dot = self._force_terms()
        if self.kinematics == "thesis":
            phi, theta = xs[3], xs[4]
            quaternion = quaternion_from_euler(*xs[3:6])
        else:
            phi, theta, _ = quaternion_euler(*xs[3:7])
            quaternion = x[3:7].copy()
        return VehicleState(
            time_s=self.time_s,
            eta=np.array([xs[0], xs[1], xs[2], phi, theta, self._yaw]),
            nu=x[7:13].copy(),
            nu_dot=nu_dot,
            quaternion=quaternion,
            thrust_commanded_n=self.thrusters.commanded_n.copy(),
            thrust_actual_n=self.thrusters.actual_n.copy(),
            forces=ForceTerms(*F),
            current_ned_m_s=current[:3],
        )


class Snapshot:
    """The plant at one instant: its `Motion` at once, its `VehicleState` when first asked
    for. A lockstep tick sends the motion, and the state (force terms, thrusters: ten times
    the motion's cost) is built while the controller works out its answer.

    The state must be asked for before the plant is commanded or advanced: it is the
    plant's state at that moment (`state` raises once the plant has stepped).
    """

    def __init__(self, plant: Plant) -> None:
        self._plant = plant
        self._steps = plant.steps
        self.motion = plant.motion()
        self._state: VehicleState | None = None

    @property
    def state(self) -> VehicleState:
        if self._state is None:
            if self._plant.steps != self._steps:
                raise RuntimeError("snapshot: the plant has moved on since it was taken")
            self._state = self._plant.state()
        return self._state
