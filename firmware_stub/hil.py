"""HIL_ACTUATOR_CONTROLS as this project encodes it, and the controller side of lockstep.

Encoding (docs/lockstep.md), both directions float32:
- thruster forces: controls[i] = U_i / max_forward_n if U_i >= 0 else U_i / max_reverse_n
  for the vehicle's n thrusters, the other controls 0; flags = LOCKSTEP;
- an ideal body wrench (thesis 5.3.3): controls[0:6] = tau / WRENCH_FULL_SCALE,
  flags = LOCKSTEP | FLAG_WRENCH (bit 1, this project's extension of the flags field);
- mode = MAV_MODE_FLAG_SAFETY_ARMED.
The link never clips: |controls| > 1 only arises for `thrusters = "ideal"` runs (the
thesis ignores saturation); a realistic thruster model saturates at +-1 as an ESC would.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.control_law import ControlLaw, Demand
from firmware_stub.telemetry import StateEstimate
from firmware_stub.vehicle import Vehicle

Message = mavlink.MAVLink_message

N_CONTROLS = 16
FLAG_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP  # 1
FLAG_WRENCH = 2  # controls[0:6] are tau / WRENCH_FULL_SCALE, not thruster demands
WRENCH_FULL_SCALE = np.array([1e4, 1e4, 1e4, 1e4, 1e4, 1e4])  # N (X Y Z), N m (K M N)
CONTROLLER_SYSID = 255  # ArduSub accepts pilot input only from SYSID_MYGCS = 255
CONTROLLER_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
VEHICLE_TYPES = (mavlink.MAV_TYPE_SUBMARINE,)


def _full_scale_n(vehicle: Vehicle, thrust: list[float]) -> list[float]:
    """Each thruster's full-scale force on the side of its sign: max_forward_n or max_reverse_n."""
    curve = vehicle.thrust_curve
    return [curve.max_forward_n if u >= 0.0 else curve.max_reverse_n for u in thrust]


def encode_demand(
    demand: Demand, vehicle: Vehicle, time_usec: int, lockstep: bool = True
) -> Message:
    """The HIL_ACTUATOR_CONTROLS that carries a demand."""
    flags = FLAG_LOCKSTEP if lockstep else 0
    if demand.apply_wrench:
        controls = (demand.wrench / WRENCH_FULL_SCALE).tolist()
        flags |= FLAG_WRENCH
    else:
        thrust = np.asarray(demand.thrust_n, dtype=float).tolist()
        controls = [u / s for u, s in zip(thrust, _full_scale_n(vehicle, thrust), strict=True)]
    return mavlink.MAVLink_hil_actuator_controls_message(
        time_usec=time_usec,
        controls=controls + [0.0] * (N_CONTROLS - len(controls)),
        mode=mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
        flags=flags,
    )


def decode_demand(msg: Message, vehicle: Vehicle) -> Demand:
    """What a HIL_ACTUATOR_CONTROLS demands (the inverse of `encode_demand`)."""
    if msg.flags & FLAG_WRENCH:
        wrench = np.asarray(msg.controls[:6], dtype=float) * WRENCH_FULL_SCALE
        return Demand(wrench=wrench, thrust_n=vehicle.L_pinv @ wrench, apply_wrench=True)
    demands = [float(c) for c in msg.controls[: vehicle.n_thrusters]]
    thrust = np.array(
        [c * s for c, s in zip(demands, _full_scale_n(vehicle, demands), strict=True)]
    )
    return Demand(wrench=vehicle.L @ thrust, thrust_n=thrust)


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


class LockstepController:
    """Answers every HIL_STATE_QUATERNION with one HIL_ACTUATOR_CONTROLS echoing its time.

    Transport-free: `receive` takes a decoded message and returns the replies. A vehicle
    HEARTBEAT is answered with the controller's own (so its heartbeat keeps simulated time)
    and, while the vehicle is disarmed, an arm command. The law's clock is the tick time.
    """

    def __init__(self, vehicle: Vehicle, law: ControlLaw) -> None:
        self.vehicle = vehicle
        self.law = law
        self.estimate = StateEstimate()
        self.last_demand: Demand | None = None

    def receive(self, msg: Message) -> list[Message]:
        if is_vehicle_heartbeat(msg):
            replies = [controller_heartbeat()]
            if not is_armed(msg):
                replies.append(arm_command(msg.get_srcSystem()))
            return replies
        self.estimate.update(msg)
        if msg.get_type() != "HIL_STATE_QUATERNION":
            return []
        e = self.estimate
        self.last_demand = self.law.demand(msg.time_usec * 1e-6, e.eta, e.nu)
        return [encode_demand(self.last_demand, self.vehicle, msg.time_usec)]
