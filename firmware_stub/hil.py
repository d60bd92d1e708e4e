"""The controller side of lockstep, and the messages a controller sends an ArduSub vehicle.

HIL_ACTUATOR_CONTROLS, HIL_STATE_QUATERNION and the identities are encoded in
`firmware_stub.codec`, which the simulator shares.
"""

from __future__ import annotations

from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import LockstepTick, actuator_controls_message, demand_fields
from firmware_stub.control_law import ControlLaw, Demand
from firmware_stub.controller import State
from firmware_stub.telemetry import Sources, StateEstimate, lockstep_state
from firmware_stub.vehicle import Vehicle

# A lockstep tick is LOCAL_POSITION_NED (position, NED velocity) then HIL_STATE_QUATERNION
# (attitude, rates): the position comes from the first, always, whatever else arrives.
LOCKSTEP_POSITION = "LOCAL_POSITION_NED"

Message = mavlink.MAVLink_message

VEHICLE_TYPES = (mavlink.MAV_TYPE_SUBMARINE,)


def controller_heartbeat() -> Message:
    """The controller's HEARTBEAT: a ground-station-type peer, as ArduSub expects of 255."""
    return mavlink.MAVLink_heartbeat_message(
        type=mavlink.MAV_TYPE_GCS,
        autopilot=mavlink.MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=mavlink.MAV_STATE_ACTIVE,
        mavlink_version=3,
    )


def command_long(target_system: int, command: int, *params: float) -> Message:
    """A COMMAND_LONG to the autopilot component of target_system (params padded with 0)."""
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    return mavlink.MAVLink_command_long_message(
        target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, command, 0, *p
    )


def arm_command(target_system: int, arm: bool = True) -> Message:
    return command_long(target_system, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)


def is_vehicle_heartbeat(msg: Message) -> bool:
    return msg.get_type() == "HEARTBEAT" and msg.type in VEHICLE_TYPES


def is_armed(heartbeat: Message) -> bool:
    return bool(heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


class Replies(Protocol):
    """Where a controller's replies go: the link (`VehicleLink`), or a list (`Collected`)."""

    def send(self, msg: Message) -> None: ...

    def send_actuator_controls(self, fields: tuple) -> None:
        """A HIL_ACTUATOR_CONTROLS from its payload in wire order (`demand_fields`)."""


class Collected:
    """Replies kept as messages, in the order they were sent."""

    def __init__(self) -> None:
        self.messages: list[Message] = []

    def send(self, msg: Message) -> None:
        self.messages.append(msg)

    def send_actuator_controls(self, fields: tuple) -> None:
        self.messages.append(actuator_controls_message(fields))


class LockstepController:
    """Answers every HIL_STATE_QUATERNION with one HIL_ACTUATOR_CONTROLS echoing its time.

    Transport-free: `respond` takes a decoded message and sends the replies to where it is
    told (a link sends each at once: a tick's answer leaves before the link's bookkeeping);
    `receive` returns them. A vehicle HEARTBEAT is answered with the controller's own (so its
    heartbeat keeps simulated time) and, while the vehicle is disarmed, an arm command. The
    law's clock is the tick time.
    """

    def __init__(self, vehicle: Vehicle, law: ControlLaw) -> None:
        self.vehicle = vehicle
        self.law = law
        self.estimate = StateEstimate(Sources(LOCKSTEP_POSITION, LOCKSTEP_POSITION))
        self.last_demand: Demand | None = None

    def respond(self, msg: Message, replies: Replies) -> None:
        if is_vehicle_heartbeat(msg):
            replies.send(controller_heartbeat())
            if not is_armed(msg):
                replies.send(arm_command(msg.get_srcSystem()))
            return
        self.estimate.update(msg)
        if msg.get_type() != "HIL_STATE_QUATERNION":
            return
        e = self.estimate
        self._answer(msg.time_usec, e.eta, e.nu, replies)

    def answer_tick(self, tick: LockstepTick, replies: Replies) -> None:
        """`respond` to a tick's two messages, the answer computed from its payloads' floats
        (the law gets eta and nu as float lists) before their message objects are built:
        the same answer, sooner, and the same estimate after."""
        eta, nu = lockstep_state(tick.position_ned, tick.velocity_ned, tick.quaternion, tick.rates)
        self._answer(tick.time_usec, eta, nu, replies)
        for msg in tick.messages():
            self.estimate.update(msg)

    def _answer(self, time_usec: int, eta: State, nu: State, replies: Replies) -> None:
        """The HIL_ACTUATOR_CONTROLS of the law's demand at the tick's time, echoing it."""
        self.last_demand = self.law.demand(time_usec * 1e-6, eta, nu)
        replies.send_actuator_controls(demand_fields(self.last_demand, self.vehicle, time_usec))

    def receive(self, msg: Message) -> list[Message]:
        """The replies to msg (`respond`), as messages."""
        replies = Collected()
        self.respond(msg, replies)
        return replies.messages
