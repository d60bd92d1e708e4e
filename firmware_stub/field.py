"""The controller's loops on a live link: fly at the vehicle's pace, or answer lockstep ticks.

Link-drop behaviour (also in firmware_stub/README.md): while no state message has arrived
for STALE_S the thrusters get neutral commands (never a stale-state command); the vehicle's
own failsafes act on a dead link (ArduSub disarms after 3 s without pilot input). If the
vehicle reports itself disarmed, `fly` stops with LinkError rather than re-arm a vehicle a
failsafe or a person disarmed.
"""

from __future__ import annotations

import math
import sys
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import LockstepTick, encode_demand
from firmware_stub.control_law import Demand, PDLaw
from firmware_stub.hil import LockstepController
from firmware_stub.link import LinkError, VehicleLink
from firmware_stub.telemetry import (
    ATTITUDE_SOURCES,
    DEPTH_SOURCES,
    POSITION_SOURCES,
    QUANTITIES,
    Sources,
    StateEstimate,
)
from firmware_stub.vehicle import Vehicle

Message = mavlink.MAVLink_message


class Output(StrEnum):
    """What `--output` sends: HIL_ACTUATOR_CONTROLS (thrusters or wrench) or RC overrides."""

    HIL_ACTUATORS = "hil-actuators"
    HIL_WRENCH = "hil-wrench"
    RC_PASSTHROUGH = "rc-passthrough"


OUTPUTS = tuple(o.value for o in Output)
STALE_S = 0.5
LATE_TICKS = 1.5  # without a new attitude sample, a command this many periods after the last
LISTEN_S = 1.0  # telemetry heard before the sources are final (LOCAL_POSITION_NED: 3 Hz)
NEUTRAL_AXES = {"depth": "heave", "position": "surge and sway"}
# The output check: a command tells when a thruster is this far from neutral; a report
# matches a command within PWM_TOLERANCE_US; the verdict comes CHECK_S after the first one.
TELLING_US, PWM_TOLERANCE_US, CHECK_WINDOW_S, CHECK_S = 40, 10, 1.0, 3.0
SERVO_FUNCTION_RCIN1 = 51  # ArduPilot SRV_Channel: RCIN1..RCIN16 = 51..66
# Heard these, the controller flies at once (a heavy vehicle sinks while it listens); the
# position may still be chosen within LISTEN_S.
ATTITUDE_AND_DEPTH = frozenset({"ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD"})
DIVERGING_MIN_M = 0.25  # a depth error below this is never a loss of control
RC_CHANNELS = 18
RC_NEUTRAL_US, RC_IGNORE = 1500, 0  # ch1-8 neutral pilot input; ch9-18: 0 = not overridden
# Below this a force is rounding noise of L^+ (1e-15 N), not a demand; `ThrustCurve.pwm` maps
# any non-zero force to just outside the deadband, so it is sent as neutral.
NOISE_THRUST_N = 1e-3


class ThrusterCommands:
    """Turns a demand (None: neutral) into the message `--output` names."""

    def __init__(self, vehicle: Vehicle, output: Output | str, rc_channels: list[int]) -> None:
        output = Output(output)  # ValueError for anything else
        if output == Output.RC_PASSTHROUGH and len(rc_channels) != vehicle.n_thrusters:
            raise ValueError(f"give one RC channel per thruster ({vehicle.n_thrusters})")
        self.vehicle = vehicle
        self.output = output
        self.rc_channels = rc_channels

    def pwm(self, demand: Demand | None) -> list[int]:
        """The pulse width (us) each thruster should get for a demand (None: neutral)."""
        if demand is None:
            return [RC_NEUTRAL_US] * self.vehicle.n_thrusters
        thrust = np.where(np.abs(demand.thrust_n) < NOISE_THRUST_N, 0.0, demand.thrust_n)
        return [round(float(pwm)) for pwm in self.vehicle.thrust_curve.pwm(thrust)]

    def message(self, demand: Demand | None, time_usec: int, target_system: int) -> Message:
        n = self.vehicle.n_thrusters
        if demand is None:
            demand = Demand(wrench=np.zeros(6), thrust_n=np.zeros(n))
        if self.output != Output.RC_PASSTHROUGH:
            return encode_demand(demand, self.vehicle, time_usec, lockstep=False)
        channels = [RC_NEUTRAL_US] * 8 + [RC_IGNORE] * (RC_CHANNELS - 8)
        for channel, pwm in zip(self.rc_channels, self.pwm(demand), strict=True):
            channels[channel - 1] = pwm
        return mavlink.MAVLink_rc_channels_override_message(
            target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, *channels
        )

    def servo_fix(self) -> str:
        """The vehicle parameters that make servo output i follow thruster i's command."""
        n = self.vehicle.n_thrusters
        channels = (
            self.rc_channels if self.output == Output.RC_PASSTHROUGH else list(range(9, 9 + n))
        )
        functions = [SERVO_FUNCTION_RCIN1 - 1 + c for c in channels]
        if channels == list(range(channels[0], channels[0] + n)):
            setting = (
                f"SERVO1_FUNCTION..SERVO{n}_FUNCTION = {functions[0]}..{functions[-1]} "
                f"(RCIN{channels[0]}..RCIN{channels[-1]}, passthrough)"
            )
        else:
            setting = ", ".join(f"SERVO{i + 1}_FUNCTION = {f}" for i, f in enumerate(functions))
        if self.output == Output.RC_PASSTHROUGH:
            return f"set {setting} on the vehicle"
        return (
            "ArduSub ignores HIL_ACTUATOR_CONTROLS: fly it with --output rc-passthrough "
            f"and {setting}"
        )


class OutputCheck:
    """Do the thrusters get what is commanded? SERVO_OUTPUT_RAW (port 0, output i =
    thruster i) against the PWMs sent in the last CHECK_WINDOW_S.

    Only the thrusters commanded away from neutral tell: 1500 us is also what ArduSub's own
    mixer gives for neutral pilot input, and a force of almost nothing may come out on
    either side of the deadband. `verdict` is the failure (with the parameter fix) once
    CHECK_S have passed since the first such command without one report that matched it.
    """

    def __init__(self, commands: ThrusterCommands) -> None:
        self.commands = commands
        self.sent: deque[tuple[float, list[int]]] = deque()
        self.first_telling_s: float | None = None
        self.reports = 0
        self.last_report: list[int] = []
        self.done = commands.output == Output.HIL_WRENCH  # the simulator applies tau, no PWM

    def note_sent(self, pwm: list[int], now: float) -> None:
        if self.done:
            return
        self.sent.append((now, pwm))
        while self.sent[0][0] < now - CHECK_WINDOW_S:
            self.sent.popleft()
        if self.first_telling_s is None and _telling(pwm):
            self.first_telling_s = now

    def note_servos(self, msg: Message) -> None:
        if self.done or msg.port != 0 or self.first_telling_s is None:
            return
        n = self.commands.vehicle.n_thrusters
        report = [getattr(msg, f"servo{i + 1}_raw") for i in range(n)]
        self.reports += 1
        self.last_report = report
        for _, pwm in self.sent:
            driven = [(r, c) for r, c in zip(report, pwm, strict=True) if _telling([c])]
            if driven and all(abs(r - c) <= PWM_TOLERANCE_US for r, c in driven):
                self.done = True
                print("the thrusters follow the commands (SERVO_OUTPUT_RAW)", flush=True)
                return

    def verdict(self, now: float) -> str | None:
        """None while undecided or fine; else why the thrusters do not follow, and the fix."""
        if self.done or self.first_telling_s is None or now - self.first_telling_s < CHECK_S:
            return None
        self.done = True
        if not self.reports:
            print(
                f"cannot check the thrusters: no SERVO_OUTPUT_RAW in {CHECK_S:g} s",
                file=sys.stderr,
            )
            return None
        sent = ",".join(str(p) for p in self.sent[-1][1]) if self.sent else "?"
        got = ",".join(str(p) for p in self.last_report)
        return (
            f"the thrusters do not follow the commands: SERVO_OUTPUT_RAW {got} while {sent} "
            f"was sent; {self.commands.servo_fix()}"
        )


def _telling(pwm: list[int]) -> bool:
    return any(abs(p - RC_NEUTRAL_US) >= TELLING_US for p in pwm)


@dataclass
class ControlGuard:
    """Loss of control: roll or pitch beyond max_tilt_rad, or the depth error above
    DIVERGING_MIN_M and growing (moving away from the setpoint) for diverging_s.

    Rolled over (upside down: the body z axis points up, cos(phi) cos(theta) < 0) is said
    in the loss-of-control line, or, with a --max-tilt that lets it fly on (>= 90 deg), in
    a warning on stderr each time it happens: the heave thrusters then push it the wrong way.
    """

    max_tilt_rad: float = math.radians(45.0)
    diverging_s: float = 10.0
    _diverging_since: float | None = None
    _rolled_over: bool = False

    def check(self, now: float, estimate: StateEstimate, depth_error: float | None) -> str | None:
        """Why control is lost, or None. depth_error: z - z_r (m), None without a depth."""
        phi, theta = estimate.euler[:2].tolist()
        over = math.cos(phi) * math.cos(theta) < 0.0
        for name, angle in (("roll", phi), ("pitch", theta)):
            if abs(angle) > self.max_tilt_rad:
                return (
                    f"loss of control: {name} {math.degrees(angle):.0f} deg beyond "
                    f"--max-tilt {math.degrees(self.max_tilt_rad):g} deg"
                    + (" (rolled over)" if over else "")
                )
        if over and not self._rolled_over:
            print(
                f"warning: the vehicle rolled over (roll {math.degrees(phi):.0f} deg, "
                f"pitch {math.degrees(theta):.0f} deg)",
                file=sys.stderr,
                flush=True,
            )
        self._rolled_over = over
        growing = (
            depth_error is not None
            and abs(depth_error) > DIVERGING_MIN_M
            and depth_error * estimate.velocity_ned[2] > 0.0
        )
        if not growing:
            self._diverging_since = None
            return None
        if self._diverging_since is None:
            self._diverging_since = now
        if now - self._diverging_since < self.diverging_s:
            return None
        return (
            f"loss of control: depth error {depth_error:+.2f} m and growing for "
            f"{now - self._diverging_since:.1f} s (--diverging-s {self.diverging_s:g})"
        )


def choose_sources(link: VehicleLink, listen_s: float = LISTEN_S) -> tuple[Sources, float]:
    """Listen to the vehicle's telemetry until it has sent an attitude and a depth (or for
    listen_s), then pick the sources (`Sources.choose`). Returns them and the time on the
    link's clock until which a pending position may still be chosen (`fly` says which it is)."""
    until_s = link.clock() + listen_s
    heard = link.listen(listen_s, ATTITUDE_AND_DEPTH)
    if not heard & set(ATTITUDE_SOURCES):
        raise LinkError(
            f"no attitude from the vehicle ({' or '.join(ATTITUDE_SOURCES)}) in {listen_s:g} s"
        )
    return Sources.choose(heard, final=link.clock() >= until_s), until_s


def fly(
    link: VehicleLink,
    law: PDLaw,
    commands: ThrusterCommands,
    rate_hz: float,
    duration_s: float | None = None,
    sources: Sources | None = None,
    guard: ControlGuard | None = None,
    choose_until_s: float = -math.inf,
) -> None:
    """Run the law at rate_hz from the vehicle's telemetry until duration_s (or for ever).

    sources (None: each from the first message that offers it) are said in one line on
    stdout once final: a pending position becomes LOCAL_POSITION_NED if that comes before
    choose_until_s (link clock), else nothing; x and y get no thrust until then.

    A tick comes with each attitude sample 1/rate_hz of the vehicle's time after the last
    (its time_boot_ms: a SITL at --speedup S sends S times faster than the wall clock, and
    the controller keeps pace), and LATE_TICKS periods of our clock after the last command
    when no sample comes (the command then neutral once the state is stale). Each tick:
    neutral on every DOF whose measurement is missing or older than STALE_S (all of them
    without a fresh attitude); LinkError when the vehicle reports itself disarmed, when the
    thrusters do not follow (`OutputCheck`) or control is lost (`guard`).
    """
    estimate = StateEstimate(sources)
    check = OutputCheck(commands)
    period = 1.0 / rate_hz
    start = link.clock()
    last_sent_s = start - period
    last_sample_s = -math.inf  # the vehicle's time of the last tick's attitude
    health = _Health(sources, start)
    if sources is not None and not sources.position_pending:
        print(sources.describe(), flush=True)
    while duration_s is None or link.clock() - start < duration_s:
        new_sample = False
        for msg in link.poll(last_sent_s + LATE_TICKS * period - link.clock()):
            kind = msg.get_type()
            if health.position_pending:
                if link.clock() >= choose_until_s:
                    health.settle_position(estimate, None)
                elif kind == "LOCAL_POSITION_NED":
                    health.settle_position(estimate, kind)
            estimate.update(msg, link.clock())
            new_sample |= kind in ATTITUDE_SOURCES
            if kind == "SERVO_OUTPUT_RAW":
                check.note_servos(msg)
        now = link.clock()
        sample_due = new_sample and not 0.0 <= estimate.time_s - last_sample_s < 0.9 * period
        if not sample_due and now - last_sent_s < LATE_TICKS * period:
            continue
        if sample_due:
            last_sample_s = estimate.time_s
        last_sent_s = now
        if not link.vehicle_armed:
            raise LinkError(f"the vehicle disarmed ({link.statustext or 'no reason given'})")
        if failure := check.verdict(now):
            raise LinkError(failure)
        fresh = health.fresh(estimate, now)
        demand = None
        if fresh["attitude"]:
            t = now - start
            eta = estimate.eta
            reference = law.mission.reference(t).eta
            if not fresh["position"]:  # no positioning: hold depth and attitude only
                eta[:2] = reference[:2]
            depth_error = float(eta[2] - reference[2]) if fresh["depth"] else None
            if guard is not None and (lost := guard.check(now, estimate, depth_error)):
                raise LinkError(lost)
            active = np.array([fresh["position"]] * 2 + [fresh["depth"]] + [True] * 3)
            demand = law.demand(t, eta, estimate.nu, active)
        check.note_sent(commands.pwm(demand), now)
        link.send(commands.message(demand, round((now - start) * 1e6), link.target_system))


class _Health:
    """Which measurements are fresh; one line on stderr whenever one is lost or back
    (depth and position said only while the attitude, without which all is neutral, is there).
    """

    def __init__(self, sources: Sources | None, start_s: float) -> None:
        self.start_s = start_s
        self.sources = sources
        self.reported: set[str] = set()

    @property
    def position_pending(self) -> bool:
        return self.sources is not None and self.sources.position_pending

    def settle_position(self, estimate: StateEstimate, position: str | None) -> None:
        """Choose the pending position source (None: nothing, the listening time is over);
        one line with the sources."""
        assert self.sources is not None
        self.sources = self.sources.settle_position(position)
        estimate.settle_position(position)
        print(self.sources.describe(), flush=True)

    def fresh(self, estimate: StateEstimate, now: float) -> dict[str, bool]:
        received = estimate.received_s
        # not yet heard counts as missing only STALE_S after the start (telemetry comes in)
        missing = {q for q in QUANTITIES if now - max(received[q], self.start_s) > STALE_S}
        if self.sources is not None:
            missing |= {q for q in ("depth", "position") if self._source(q) is None}
        pending = {"position"} if self.position_pending else set()
        for quantity in QUANTITIES:
            lost = quantity in missing and (quantity == "attitude" or "attitude" not in missing)
            lost &= quantity not in pending
            if lost and quantity not in self.reported:
                self.reported.add(quantity)
                print(self._lost(quantity), file=sys.stderr, flush=True)
            elif quantity not in missing and quantity in self.reported:
                self.reported.remove(quantity)
                back = "telemetry back" if quantity == "attitude" else f"{quantity} back"
                print(back, file=sys.stderr, flush=True)
        return {q: now - received[q] <= STALE_S for q in QUANTITIES}

    def _source(self, quantity: str) -> str | None:
        return getattr(self.sources, quantity) if self.sources else f"its {quantity} source"

    def _lost(self, quantity: str) -> str:
        if quantity == "attitude":
            names = " or ".join(ATTITUDE_SOURCES)
            return f"telemetry lost: neutral thrust (no {names} for {STALE_S:g} s)"
        source = self._source(quantity)
        offered = DEPTH_SOURCES if quantity == "depth" else POSITION_SOURCES[:1]
        why = (
            f"the vehicle sends no {' or '.join(offered)}"
            if source is None
            else f"no {source} for {STALE_S:g} s"
        )
        return f"{quantity} not measured: neutral in {NEUTRAL_AXES[quantity]} ({why})"


def neutralise(link: VehicleLink, commands: ThrusterCommands, repeats: int = 3) -> None:
    """Send neutral thruster commands (a few times: UDP may drop one)."""
    for _ in range(repeats):
        link.send(commands.message(None, 0, link.target_system))


def serve_lockstep(
    link: VehicleLink, controller: LockstepController, duration_s: float | None = None
) -> None:
    """Answer the simulator's ticks (docs/lockstep.md) until duration_s (or for ever); each
    answer goes out before the link notes what came (`VehicleLink.poll`'s respond), a plain
    tick's before its messages are even built (answer_tick)."""

    def respond(msg: Message) -> None:
        controller.respond(msg, link)

    def answer_tick(tick: LockstepTick) -> None:
        controller.answer_tick(tick, link)

    start = link.clock()
    while duration_s is None or link.clock() - start < duration_s:
        link.poll(0.5, respond, answer_tick)
