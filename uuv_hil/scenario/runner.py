"""Run a scenario: plant and controller in a fixed-rate loop, then check the pass criteria.

The loop is the same for every transport: each control tick the controller sees the state
and answers with a demand, then the plant advances one control period. With `direct` the
control law is called in-process; with `mavlink-lockstep` the state and the answer cross
real MAVLink frames (uuv_hil.hil.lockstep), to the same law in-process or to an external
controller over a link. The summary returned is the stable JSON document in the README.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import replace
from typing import Any, Protocol

import numpy as np

from firmware_stub.config import ConfigError
from firmware_stub.control_law import ConstantThrust, ControlLaw, Demand, LawOutput, PDLaw
from firmware_stub.controller import PDController
from firmware_stub.hil import LockstepController
from firmware_stub.mission import Mission
from firmware_stub.vehicle_math import DOF_NAMES, NU_NAMES, WRENCH_NAMES, pose_error
from uuv_hil.hil.lockstep import LockstepOptions, LockstepSession
from uuv_hil.model.plant import Plant, Snapshot, VehicleState
from uuv_hil.recording.tee import DeferredSink, RunSink
from uuv_hil.scenario.config import (
    Autopilot,
    Check,
    ControllerKind,
    Scenario,
    ThrusterModel,
    Transport,
)
from uuv_hil.sitl.controller import StubProcess, stub_command
from uuv_hil.sitl.firmware import FirmwareError, defaults_beside, find_ardusub
from uuv_hil.sitl.pilot import PilotPlan, ScriptedPilot
from uuv_hil.sitl.session import SitlError, SitlSession, SitlSetup
from uuv_hil.transport.link import Link
from uuv_hil.transport.memory import InProcessLink, MemoryLink
from uuv_hil.transport.udp import UdpLink


def build_law(scenario: Scenario) -> ControlLaw:
    """The scenario's controller as a firmware_stub control law, saturating as the Pi does."""
    c = scenario.controller
    if c.kind == ControllerKind.OPEN_LOOP:
        return ConstantThrust(scenario.vehicle, c.thrust_n)
    limited = c.output != LawOutput.WRENCH and scenario.thrusters != ThrusterModel.IDEAL
    pd = PDController(
        scenario.vehicle, c.k1, c.k2, saturate=limited, kinematics=scenario.kinematics
    )
    return PDLaw(pd, Mission.hold(c.reference_eta), c.output)


def build_plant(scenario: Scenario) -> Plant:
    return Plant(
        scenario.vehicle,
        fidelity=scenario.fidelity,
        kinematics=scenario.kinematics,
        dt_s=scenario.dt_s,
        eta0=scenario.eta0,
        nu0=scenario.nu0,
        current=scenario.current,
        ideal_thrusters=scenario.thrusters == ThrusterModel.IDEAL,
    )


class Commander(Protocol):
    """Where a tick's demand comes from (one per transport)."""

    def command(self, tick: int, snapshot: Snapshot) -> Demand: ...


class DirectCommander:
    """Transport `direct`: the control law called in-process, no MAVLink; `idle` (the
    queued logging) runs after each demand."""

    def __init__(self, law: ControlLaw, idle: Callable[[], None]) -> None:
        self.law = law
        self.idle = idle

    def command(self, tick: int, snapshot: Snapshot) -> Demand:
        state = snapshot.state
        demand = self.law.demand(state.time_s, state.eta, state.nu)
        self.idle()
        return demand


class LockstepCommander(AbstractContextManager["LockstepCommander"]):
    """Transport `mavlink-lockstep`: one MAVLink exchange per tick (docs/lockstep.md), over
    its own session.

    Entering connects the session, leaving finishes it. The answer carries only thrusts or
    a wrench; the reference is the scenario's, and the error is computed here from it, for
    the log, while the controller works (after `idle`, the caller's).
    """

    def __init__(
        self,
        scenario: Scenario,
        link: Link,
        options: LockstepOptions,
        log: DeferredSink | None,
        idle: Callable[[], None],
    ) -> None:
        self.session = LockstepSession(link, scenario.vehicle, options, log, idle=self._idle)
        self.rate_hz = scenario.control_rate_hz
        self.idle = idle
        c = scenario.controller
        self.reference = None if c.reference_eta is None else np.asarray(c.reference_eta)
        self._reference_rows = None if self.reference is None else self.reference.tolist()
        self._snapshot: Snapshot | None = None
        self._error: np.ndarray | None = None

    def __enter__(self) -> LockstepCommander:
        self.session.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.session.finish()

    def command(self, tick: int, snapshot: Snapshot) -> Demand:
        self._snapshot = snapshot
        time_usec = round(tick * 1e6 / self.rate_hz)
        demand = self.session.exchange(tick, snapshot.motion, time_usec)
        if self.reference is None:
            return demand
        # the Demand built at once (not `replace`): on the tick's critical path
        return Demand(
            demand.wrench, demand.thrust_n, demand.apply_wrench, self.reference, self._error
        )

    def _idle(self) -> None:
        """While the controller works (the session calls it once the tick is sent): the
        caller's idle, then the tick's error."""
        self.idle()
        if self._reference_rows is not None and self._snapshot is not None:
            eta = self._snapshot.state.eta.tolist()
            self._error = np.array(pose_error(eta, self._reference_rows))


def build_commander(
    scenario: Scenario,
    link: Link | None,
    options: LockstepOptions,
    log: DeferredSink | None,
    idle: Callable[[], None],
) -> AbstractContextManager[Commander]:
    """The scenario's transport; for lockstep over `link`, or to the scenario's own law
    in-process (an in-memory pipe) when link is None. `idle` (the queued log) runs while
    the controller works (lockstep: once the tick is sent)."""
    if scenario.transport == Transport.DIRECT:
        return nullcontext(DirectCommander(build_law(scenario), idle))
    link = link or InProcessLink(LockstepController(scenario.vehicle, build_law(scenario)))
    return LockstepCommander(scenario, link, replace(options, faults=scenario.faults), log, idle)


def run_scenario(
    scenario: Scenario,
    recorder: RunSink | None = None,
    *,
    link: Link | None = None,
    lockstep: LockstepOptions | None = None,
) -> dict[str, Any]:
    """Run with the scenario's transport and return the summary document.

    link: for `mavlink-lockstep`, an external controller's link (None: the scenario's
    controller runs in-process behind an in-memory pipe); lockstep: its timeouts.
    """
    if scenario.autopilot == Autopilot.ARDUSUB_SITL:
        return run_on_firmware(scenario, recorder, link)
    plant = build_plant(scenario)
    ticks = round(scenario.duration_s * scenario.control_rate_hz)
    trace = Trace()
    first: Demand | None = None
    options = lockstep or LockstepOptions()
    log = None if recorder is None else DeferredSink(recorder)
    snapshot = logged = plant.snapshot()

    def write_log() -> None:
        """The commander's idle: the tick's state and what is queued, written while the
        controller works (lockstep: after the tick is sent, so its state is built then)."""
        nonlocal logged
        if log is not None:
            log.state(snapshot.state)
            logged = snapshot
            log.drain()

    try:
        with build_commander(scenario, link, options, log, write_log) as commander:
            for tick in range(ticks):
                snapshot = plant.snapshot()
                demand = commander.command(tick, snapshot)
                state = snapshot.state  # taken before the demand moves the plant
                if first is None:
                    first = demand
                apply_demand(plant, demand)
                trace.add(state, demand)
                if log is not None and demand.reference_eta is not None:
                    log.controller(
                        state.time_s, demand.reference_eta, demand.error_eta, demand.wrench
                    )
                plant.advance(scenario.control_period_s)
        final = plant.state()
        trace.add(final, None)
        if log is not None:
            log.state(final)
    finally:
        if log is not None:  # also when the run failed: the log keeps every tick it had
            if logged is not snapshot:  # it failed before the tick's idle
                log.state(snapshot.state)
            log.drain()
    return summarise(scenario, final, first, trace)


def run_on_firmware(
    scenario: Scenario, recorder: RunSink | None, link: Link | None = None
) -> dict[str, Any]:
    """`autopilot = "ardusub-sitl"`: the real ArduSub ($UUV_HIL_ARDUSUB) flies the plant;
    the scenario's pilot, or firmware_stub (kind = "pd": started here, or the external
    controller on `link`), flies ArduSub; one trace sample per frame (its control rate)."""
    try:
        binary = find_ardusub()
    except FirmwareError as exc:
        raise ConfigError(scenario.path, "autopilot", str(exc)) from None
    vehicle, c = scenario.vehicle, scenario.controller
    if c.kind == ControllerKind.PILOT and link is not None:
        raise ConfigError(scenario.path, "controller", "a scripted pilot flies it: not external")
    setup = SitlSetup(
        vehicle,
        binary,
        defaults_beside(binary),
        params=scenario.ardusub.params,
        speedup=scenario.ardusub.speedup,
        rate_hz=scenario.control_rate_hz,
        max_step_s=scenario.dt_s,
    )
    pilot: ScriptedPilot | None = None
    stub: StubProcess | None = None
    links: list[Link] = []
    if c.kind == ControllerKind.PILOT:
        links.append(MemoryLink())
        pilot = ScriptedPilot(links[0], PilotPlan(c.pilot.mode, c.pilot.sticks, c.pilot.depth_m))
    elif link is None:
        endpoint = UdpLink("udpin:127.0.0.1:0")
        links.append(endpoint)
        command = stub_command(
            f"udpout:127.0.0.1:{endpoint.port}",
            scenario.vehicle_path,
            c.reference_eta,
            c.k1[0],
            c.k2[0],
        )
        stub = StubProcess(command)
    trace = Trace()
    firsts: list[Demand] = []
    reference = None if c.reference_eta is None else np.asarray(c.reference_eta)
    session = SitlSession(
        setup,
        lambda dt_s: build_plant(replace(scenario, dt_s=dt_s)),
        links,
        borrowed=[] if link is None else [link],
    )
    if recorder is not None:
        session.record_to(recorder)

    def sample(time_s: float) -> None:
        if pilot is not None:
            pilot(time_s)
        elif stub is not None and session.physics.frames % STUB_CHECK_FRAMES == 0:
            stub.check(time_s)
        state = session.physics.plant.state()
        demand = Demand(
            wrench=vehicle.L @ state.thrust_commanded_n,
            thrust_n=state.thrust_commanded_n,
            reference_eta=reference,
        )
        firsts[:] = firsts or [demand]
        trace.add(state, demand)

    session.on_frame(sample)
    try:
        with session:
            if stub is not None:
                stub.start()
            session.run(scenario.duration_s)
            final = session.physics.plant.state()
            if stub is not None:
                stop_stub(session, stub)
    finally:
        if stub is not None:
            stub.close()
            if recorder is not None:
                for line in stub.output().splitlines()[-STUB_LOG_LINES:]:
                    recorder.event(session.physics.time_s, "info", f"firmware_stub: {line}")
    trace.add(final, None)
    summary = summarise(scenario, final, firsts[0] if firsts else None, trace)
    summary["autopilot"] = scenario.autopilot
    return summary


STUB_CHECK_FRAMES = 40  # is firmware_stub still running? asked every 0.1 s at 400 Hz
STUB_LOG_LINES = 50  # its last lines of output go into the log as events
STUB_STOP_S = 5.0  # physics time it has after SIGTERM to neutralise and disarm


def stop_stub(session: SitlSession, stub: StubProcess) -> None:
    """SIGTERM firmware_stub and keep the firmware flying while it neutralises and disarms;
    SitlError unless it then exits 0."""
    stub.terminate()
    session.on_frame(None)  # flown to a stop, not judged
    stop_at = session.physics.time_s + STUB_STOP_S
    while stub.running and session.physics.time_s < stop_at:
        session.run(session.physics.time_s + 0.05)
    status = stub.wait()
    if status != 0:
        raise SitlError(
            f"firmware_stub exited with status {status}: {stub.last_line()}",
            session.physics.time_s,
        )


def apply_demand(plant: Plant, demand: Demand) -> None:
    if demand.apply_wrench:
        plant.command_wrench(demand.wrench)
    else:
        plant.command_thrust(demand.thrust_n)


class Trace:
    """Per-tick samples the criteria are evaluated over."""

    def __init__(self) -> None:
        self.eta: list[np.ndarray] = []
        self.nu: list[np.ndarray] = []
        self.thrust: list[np.ndarray] = []
        self.reference: np.ndarray | None = None

    def add(self, state: VehicleState, demand: Demand | None) -> None:
        self.eta.append(state.eta)
        self.nu.append(state.nu)
        if demand is not None:
            self.thrust.append(demand.thrust_n)
            if demand.reference_eta is not None:
                self.reference = demand.reference_eta


def quantity_value(quantity: str, final: VehicleState, first: Demand, trace: Trace) -> float:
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


def evaluate_check(check: Check, measured: float) -> dict[str, Any]:
    """The check's entry in the summary: `value` is what the bound applies to (|measured -
    target| when there is a target), `measured` the quantity itself."""
    value = measured if check.target is None else abs(measured - check.target)
    ok = value <= check.limit if check.bound == "max" else value >= check.limit
    return {
        "name": check.name,
        "ok": bool(ok),
        "value": value,
        "limit": check.limit,
        "bound": check.bound,
        "quantity": check.quantity,
        "measured": measured,
        "target": check.target,
    }


def summarise(
    scenario: Scenario, final: VehicleState, first: Demand | None, trace: Trace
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
        "kinematics": scenario.kinematics,
        "duration_s": final.time_s,
        "dt_s": scenario.dt_s,
        "transport": scenario.transport,
        "passed": all(c["ok"] for c in checks),
        "checks": checks,
        "final": {"eta": final.eta.tolist(), "nu": final.nu.tolist()},
        "initial_command": {"wrench": first.wrench.tolist(), "thrust_n": first.thrust_n.tolist()},
        "log": None,
    }
