"""The vehicle's state (eta, nu) as the controller learns it from MAVLink telemetry.

Attitude and body rates come from HIL_STATE_QUATERNION or ATTITUDE (both float32, the same
AHRS). Depth and horizontal position each come from ONE source, chosen once (`Sources.choose`:
the depth before the flight, the position within the controller's first second of telemetry,
before it is ever used) and never switched: two estimates of the same quantity differ
by their references (a real ArduSub's EKF origin is set where the vehicle was when it was
set; its depth reference is the water pressure at boot), so a switch in flight is a step
in the measurement and a jump of the vehicle.
- depth: GLOBAL_POSITION_INT (relative_alt mm, vz cm/s) first: ArduSub sends it from boot,
  from its water-pressure sensor, with or without an EKF origin; then LOCAL_POSITION_NED,
  then HIL_STATE_QUATERNION. VFR_HUD's alt is never used: it stays 0 until the EKF has an
  origin (`Sub::get_alt_msl()`), which without GPS may be never; its climb (float, the same
  EKF vertical velocity) gives the depth rate when offered with GLOBAL_POSITION_INT, whose
  vz is whole cm/s (and 0 from `uuv-hil sim` without a position estimate).
- position: LOCAL_POSITION_NED (float32, NED from the EKF origin); HIL_STATE_QUATERNION
  (lat/lon 1e-7 deg, about 1 cm, relative to its first fix; velocity in cm/s) only from a
  simulator that offers nothing else (lockstep). None without a positioning system: then
  `horizontal_known` is False and the controller leaves x, y alone.
`received_s` holds, per quantity, when it was last measured (the caller's clock), so that
the controller can tell a stale one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from firmware_stub.codec import ned_from_lat_lon
from firmware_stub.vehicle_math import Vec3, mat_t_vec, quaternion_euler, rotation_rows

ATTITUDE_SOURCES = ("ATTITUDE", "HIL_STATE_QUATERNION")
DEPTH_SOURCES = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HIL_STATE_QUATERNION")
POSITION_SOURCES = ("LOCAL_POSITION_NED", "HIL_STATE_QUATERNION")
QUANTITIES = ("attitude", "depth", "position")


@dataclass(frozen=True)
class Sources:
    """The message each estimated quantity is taken from (None: not measured).

    position_pending: the position is not chosen yet (None so far): LOCAL_POSITION_NED is
    taken if it comes before the listening time is over, else nothing (`settle_position`).
    """

    depth: str | None
    position: str | None
    climb_from_vfr_hud: bool = False  # the depth rate from VFR_HUD.climb, not the depth source
    position_pending: bool = False

    @classmethod
    def choose(cls, offered: Iterable[str], final: bool = True) -> Sources:
        """The preferred depth and position sources among the message types offered; not
        final: the position may still come (pending if it has not)."""
        offered = set(offered)
        depth = next((kind for kind in DEPTH_SOURCES if kind in offered), None)
        position = "LOCAL_POSITION_NED" if "LOCAL_POSITION_NED" in offered else None
        if position is None and depth == "HIL_STATE_QUATERNION":
            position = depth  # a simulator's ground truth, offered alone (lockstep)
        climb = depth == "GLOBAL_POSITION_INT" and "VFR_HUD" in offered
        return cls(depth, position, climb, position_pending=position is None and not final)

    def settle_position(self, position: str | None) -> Sources:
        """These sources with the pending position chosen, for good."""
        return replace(self, position=position, position_pending=False)

    def describe(self) -> str:
        return f"depth from {self.depth or 'nothing'}, position from {self.position or 'nothing'}"


def body_velocity(euler: Sequence[float], velocity_ned: Sequence[float]) -> Vec3:
    """[u v w] = R^T v_ned: the NED velocity in the body frame of attitude euler."""
    return mat_t_vec(rotation_rows(*euler), velocity_ned)


def lockstep_state(
    position_ned: Sequence[float],
    velocity_ned: Sequence[float],
    quaternion: Sequence[float],
    rates: Sequence[float],
) -> tuple[list[float], list[float]]:
    """eta, nu as floats from one lockstep tick (`firmware_stub.codec.LockstepTick`):
    bit for bit a `StateEstimate`'s eta and nu after the tick's two messages, with depth
    and position from LOCAL_POSITION_NED (`firmware_stub.hil.LockstepController`)."""
    euler = quaternion_euler(*quaternion)
    return [*position_ned, *euler], [*body_velocity(euler, velocity_ned), *rates]


class StateEstimate:
    """eta = [x y z phi theta psi] (NED, rad), nu = [u v w p q r] (body) from telemetry.

    sources: the depth and position sources; None takes each from the first message that
    offers it, for good (a lockstep simulator's HIL_STATE_QUATERNION).
    """

    def __init__(self, sources: Sources | None = None) -> None:
        self.position_ned = np.zeros(3)
        self.velocity_ned = np.zeros(3)
        self.euler = np.zeros(3)
        self.rates = np.zeros(3)
        self.has_attitude = False
        self.time_s = 0.0  # vehicle time of the last HIL_STATE_QUATERNION or ATTITUDE
        self.received_s = dict.fromkeys(QUANTITIES, -math.inf)
        self._depth_source = sources.depth if sources else None
        self._position_source = sources.position if sources else None
        self._locked = sources is not None
        self._climb_from_vfr_hud = bool(sources and sources.climb_from_vfr_hud)
        self._origin: tuple[float, float, float] | None = None  # first fix: lat, lon deg, alt m

    def settle_position(self, source: str | None) -> None:
        """Take the horizontal position from `source` from now on (the choice that was
        pending: no position has been used before)."""
        self._position_source = source

    @property
    def horizontal_known(self) -> bool:
        return self.received_s["position"] > -math.inf

    @property
    def eta(self) -> np.ndarray:
        return np.concatenate([self.position_ned, self.euler])

    @property
    def nu(self) -> np.ndarray:
        velocity = body_velocity(self.euler.tolist(), self.velocity_ned.tolist())
        return np.array([*velocity, *self.rates.tolist()])

    def update(self, msg: Any, received_s: float = 0.0) -> None:
        """Take what a message says about the state (other messages are ignored)."""
        kind = msg.get_type()
        if not self._locked:
            if self._depth_source is None and kind in DEPTH_SOURCES:
                self._depth_source = kind
            if self._position_source is None and kind in POSITION_SOURCES:
                self._position_source = kind
        if kind in ATTITUDE_SOURCES:
            self._take_attitude(msg)
            self.received_s["attitude"] = received_s
        if kind == "HIL_STATE_QUATERNION" and self._origin is None:
            self._origin = (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
        if kind == self._depth_source:
            depth, rate = self._depth(msg)
            self.position_ned[2] = depth
            if not self._climb_from_vfr_hud:
                self.velocity_ned[2] = rate
            self.received_s["depth"] = received_s
        elif kind == "VFR_HUD" and self._climb_from_vfr_hud:
            self.velocity_ned[2] = -msg.climb
        if kind == self._position_source:
            north, east, v_north, v_east = self._horizontal(msg)
            self.position_ned[:2] = north, east
            self.velocity_ned[:2] = v_north, v_east
            self.received_s["position"] = received_s

    def _take_attitude(self, msg: Any) -> None:
        if msg.get_type() == "HIL_STATE_QUATERNION":
            self.euler = np.array(quaternion_euler(*msg.attitude_quaternion))
            self.time_s = msg.time_usec * 1e-6
        else:
            self.euler = np.array([msg.roll, msg.pitch, msg.yaw])
            self.time_s = msg.time_boot_ms * 1e-3
        self.rates = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed])
        self.has_attitude = True

    def _depth(self, msg: Any) -> tuple[float, float]:
        """Depth (m, down) and its rate (m/s) from the depth source."""
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            return -msg.relative_alt * 1e-3, msg.vz * 0.01
        if kind == "LOCAL_POSITION_NED":
            return msg.z, msg.vz
        return self._origin[2] - msg.alt * 1e-3, msg.vz * 0.01  # HIL_STATE_QUATERNION

    def _horizontal(self, msg: Any) -> tuple[float, float, float, float]:
        """North, east (m) and their rates (m/s) from the position source."""
        if msg.get_type() == "LOCAL_POSITION_NED":
            return msg.x, msg.y, msg.vx, msg.vy
        north, east = ned_from_lat_lon(msg.lat * 1e-7, msg.lon * 1e-7, self._origin[:2])
        return north, east, msg.vx * 0.01, msg.vy * 0.01
