"""Run a scenario: plant and controller in a fixed-rate loop, then check the pass criteria.

The loop is the same for every transport: each control tick the controller sees the state
and answers with a command, then the plant advances one control period. The summary
returned is the stable JSON document described in the README.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from firmware_stub.controller import PDController, Reference
from firmware_stub.vehicle_math import DOF_NAMES, NU_NAMES, WRENCH_NAMES
from uuv_hil.model.plant import Plant, VehicleState
from uuv_hil.scenario.config import Check, Scenario


@dataclass(frozen=True)
class Command:
    """One control tick's output: either thruster forces or an ideal body wrench."""

    wrench: np.ndarray  # the demanded body wrench tau
    thrust_n: np.ndarray  # per thruster (for an ideal-wrench controller: L^+ tau, for reference)
    apply_wrench: bool = False  # True: tau goes straight to the body (thesis 5.3.3)
    reference_eta: np.ndarray | None = None
    error_eta: np.ndarray | None = None


class Controller(Protocol):
    def command(self, state: VehicleState) -> Command: ...


class OpenLoop:
    """Constant thruster forces (thesis 5.2, Table 5.1)."""

    def __init__(self, scenario: Scenario) -> None:
        self.thrust_n = np.asarray(scenario.controller.thrust_n, dtype=float)
        self.wrench = scenario.vehicle.L @ self.thrust_n

    def command(self, state: VehicleState) -> Command:
        return Command(wrench=self.wrench, thrust_n=self.thrust_n)


class InProcessPD:
    """The firmware_stub PD controller called directly, without MAVLink (transport direct)."""

    def __init__(self, scenario: Scenario) -> None:
        c = scenario.controller
        self.as_wrench = c.output == "wrench"
        self.pd = PDController(
            scenario.vehicle,
            c.k1,
            c.k2,
            saturate=not self.as_wrench and scenario.thrusters != "ideal",
        )
        self.reference = Reference(eta=np.asarray(c.reference_eta, dtype=float))

    def command(self, state: VehicleState) -> Command:
        out = self.pd.update(state.eta, state.nu, self.reference)
        return Command(
            wrench=out.wrench,
            thrust_n=out.thrust_n,
            apply_wrench=self.as_wrench,
            reference_eta=self.reference.eta,
            error_eta=out.error,
        )


def build_controller(scenario: Scenario) -> Controller:
    return OpenLoop(scenario) if scenario.controller.kind == "open_loop" else InProcessPD(scenario)


def build_plant(scenario: Scenario) -> Plant:
    return Plant(
        scenario.vehicle,
        fidelity=scenario.fidelity,
        dt_s=scenario.dt_s,
        eta0=scenario.eta0,
        nu0=scenario.nu0,
        current=scenario.current,
        ideal_thrusters=scenario.thrusters == "ideal",
    )


class Recorder(Protocol):
    """What the runner tells a logger (uuv_hil.recording implements it)."""

    def state(self, state: VehicleState, pwm_us: np.ndarray | None = None) -> None: ...
    def controller(
        self, time_s: float, reference_eta: Any, error_eta: Any, wrench: Any
    ) -> None: ...


def apply_command(plant: Plant, command: Command) -> None:
    if command.apply_wrench:
        plant.command_wrench(command.wrench)
    else:
        plant.command_thrust(command.thrust_n)


def run_scenario(scenario: Scenario, recorder: Recorder | None = None) -> dict[str, Any]:
    """Run in-process (transport `direct`) and return the summary document."""
    plant = build_plant(scenario)
    controller = build_controller(scenario)
    ticks = round(scenario.duration_s * scenario.control_rate_hz)
    trace = Trace()
    first: Command | None = None
    for _ in range(ticks):
        state = plant.state()
        command = controller.command(state)
        if first is None:
            first = command
        apply_command(plant, command)
        trace.add(state, command)
        if recorder is not None:
            record_tick(recorder, plant, state, command)
        plant.advance(scenario.control_period_s)
    final = plant.state()
    trace.add(final, None)
    if recorder is not None:
        recorder.state(final, _pwm(plant, final))
    return summarise(scenario, final, first, trace)


def _pwm(plant: Plant, state: VehicleState) -> np.ndarray:
    return plant.vehicle.thrust_curve.pwm(state.thrust_commanded_n)


def record_tick(recorder: Recorder, plant: Plant, state: VehicleState, command: Command) -> None:
    recorder.state(state, _pwm(plant, state))
    if command.reference_eta is not None:
        recorder.controller(state.time_s, command.reference_eta, command.error_eta, command.wrench)


class Trace:
    """Per-tick samples the criteria are evaluated over."""

    def __init__(self) -> None:
        self.eta: list[np.ndarray] = []
        self.nu: list[np.ndarray] = []
        self.thrust: list[np.ndarray] = []
        self.reference: np.ndarray | None = None

    def add(self, state: VehicleState, command: Command | None) -> None:
        self.eta.append(state.eta)
        self.nu.append(state.nu)
        if command is not None:
            self.thrust.append(command.thrust_n)
            if command.reference_eta is not None:
                self.reference = command.reference_eta


def quantity_value(quantity: str, final: VehicleState, first: Command, trace: Trace) -> float:
    """Evaluate a criterion quantity (see uuv_hil.scenario.config.QUANTITIES)."""
    parts = quantity.split(".")
    if quantity == "max_abs.thrust_n":
        return float(np.max(np.abs(trace.thrust)))
    if parts[0] == "initial_command" and parts[1] == "thrust_n":
        return float(first.thrust_n[int(parts[2]) - 1])
    if parts[0] == "initial_command":
        return float(first.wrench[WRENCH_NAMES.index(parts[2])])
    if parts[0] == "final_error":
        reference = trace.reference if trace.reference is not None else np.zeros(6)
        error = final.eta - reference
        if parts[1] == "horizontal":
            return float(np.hypot(error[0], error[1]))
        return float(abs(error[DOF_NAMES.index(parts[2])]))
    names = DOF_NAMES if parts[1] == "eta" else NU_NAMES
    index = names.index(parts[2])
    if parts[0] == "final":
        return float((final.eta if parts[1] == "eta" else final.nu)[index])
    series = np.asarray(trace.eta if parts[1] == "eta" else trace.nu)[:, index]
    reduce = {"max": np.max, "min": np.min, "max_abs": lambda s: np.max(np.abs(s))}[parts[0]]
    return float(reduce(series))


def evaluate_check(check: Check, value: float) -> dict[str, Any]:
    if check.target is not None:
        value = abs(value - check.target)
    ok = value <= check.limit if check.bound == "max" else value >= check.limit
    return {
        "name": check.name,
        "ok": bool(ok),
        "value": value,
        "limit": check.limit,
        "bound": check.bound,
    }


def summarise(
    scenario: Scenario, final: VehicleState, first: Command | None, trace: Trace
) -> dict[str, Any]:
    if first is None:
        raise ValueError("a run needs at least one control tick")
    checks = [
        evaluate_check(c, quantity_value(c.quantity, final, first, trace)) for c in scenario.checks
    ]
    return {
        "scenario": scenario.name,
        "vehicle": scenario.vehicle.name,
        "fidelity": scenario.fidelity,
        "duration_s": final.time_s,
        "dt_s": scenario.dt_s,
        "transport": scenario.transport,
        "passed": all(c["ok"] for c in checks),
        "checks": checks,
        "final": {"eta": final.eta.tolist(), "nu": final.nu.tolist()},
        "initial_command": {"wrench": first.wrench.tolist(), "thrust_n": first.thrust_n.tolist()},
        "log": None,
    }
