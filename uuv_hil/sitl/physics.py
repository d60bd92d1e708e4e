"""The plant as ArduPilot's JSON physics backend: one servo frame in, one sensor reply out.

No sockets and no clock: `answer(packet)` is the whole protocol, so a fake firmware in a
test drives it as the real one does. Per frame (ArduPilot `libraries/SITL/SIM_JSON.cpp`):

- a new frame_count: PWM -> thrust through the vehicle's thruster order (servo channel k+1
  drives `vehicle.thrusters[k]`, AP_Motors6DOF numbering) and thrust curve, the plant
  advances 1/frame_rate, the reply carries the new state and a timestamp that never
  decreases;
- the same frame_count again (the firmware resends after ~1 s without a reply): the last
  reply again, nothing advanced;
- a lower frame_count (the firmware restarted): a new dive from the initial state at t = 0.

Pipelined (`lead_frames = 1`, what `uuv-hil sitl` does unless told `--no-pipeline`), the
reply to a frame goes out before the firmware asks for it: the first frame of a dive is
answered twice (two frames advanced with its PWM), and every later frame's PWM drives the
plant over the frame after it, whose reply is sent at once. The firmware then finds each
reply waiting when it has sent its packet, and our physics runs while it computes: one
frame (2.5 ms at 400 Hz) of actuator latency, well inside a thruster's own response, for
the speed of two processes working side by side (docs/ardupilot-sitl.md has the figures).

The physics step is the largest one no longer than `max_step_s` that divides the frame
period of the dive's first packet, so a frame is a whole number of RK4 steps; the
timestamp is the plant's own time (whole steps), which only grows within a dive.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from firmware_stub.codec import STANDARD_GRAVITY
from firmware_stub.vehicle import Vehicle
from uuv_hil.model.compiled import navigation_compiled
from uuv_hil.model.plant import Plant
from uuv_hil.sitl.json_protocol import ServoPacket, encode_reply

PlantFactory = Callable[[float], Plant]  # physics step (s) -> a plant at the initial state
DEFAULT_RATE_HZ = 400.0  # frames per physics second (ArduSub's main loop rate)
PWM_TABLE_MAX_US = 2500  # PWM above this is clamped to it before the thrust table


def thrust_table(vehicle: Vehicle) -> np.ndarray:
    """Thrust (N) of every whole PWM value 0..PWM_TABLE_MAX_US: the vehicle's thrust curve,
    except 0, which is no pulse at all (an ESC without a signal stops)."""
    table = vehicle.thrust_curve.thrust(np.arange(PWM_TABLE_MAX_US + 1, dtype=float))
    table[0] = 0.0
    return table


def physics_step(frame_rate_hz: float, max_step_s: float) -> float:
    """The RK4 step (s): the frame period split into the fewest steps of at most max_step_s."""
    period = 1.0 / frame_rate_hz
    return period / max(1, math.ceil(period / max_step_s - 1e-9))


class JsonPhysics:
    """Answers servo packets with the plant's state; counts frames, resends and resets."""

    def __init__(
        self,
        vehicle: Vehicle,
        make_plant: PlantFactory,
        rate_hz: float = DEFAULT_RATE_HZ,
        max_step_s: float = 1e-3,
        lead_frames: int = 0,
    ) -> None:
        """lead_frames: 0 answers each frame with the plant advanced by its own PWM; 1
        pipelines (module docstring)."""
        if lead_frames not in (0, 1):
            raise ValueError(f"lead_frames is 0 or 1, not {lead_frames}")
        if vehicle.n_thrusters > 32:
            raise ValueError(f"{vehicle.name}: {vehicle.n_thrusters} thrusters, SITL has 32")
        self.vehicle = vehicle
        self.make_plant = make_plant
        self.rate_hz = rate_hz
        self.step_s = physics_step(rate_hz, max_step_s)
        self.lead_frames = lead_frames
        self._thrust = thrust_table(vehicle)
        self._n = vehicle.n_thrusters
        self.plant: Plant | None = None
        self.frames = 0  # answered, this dive
        self.resends = 0
        self.resets = 0
        self.last_packet: ServoPacket | None = None
        self._last_count: int | None = None
        self._last_reply = b""
        self._pwm: tuple[int, ...] = ()

    @property
    def time_s(self) -> float:
        """Physics time of the last reply (the firmware's clock)."""
        return 0.0 if self.plant is None else self.plant.time_s

    def answer(self, packet: ServoPacket) -> list[bytes]:
        """The replies to send for one servo packet, in order (see the module docstring):
        one, or two for the first frame of a pipelined dive."""
        count = packet.frame_count
        if count == self._last_count:
            self.resends += 1
            return [self._last_reply]
        if self._last_count is not None and count < self._last_count:
            self.resets += 1
            self.plant = None
        frames = 1
        if self.plant is None:
            self._start()
            frames += self.lead_frames
        pwm = packet.pwm_us[: self._n]
        if pwm != self._pwm:
            if len(pwm) < self._n:
                raise ValueError(f"{self._n} thrusters, servo packet has {len(pwm)} channels")
            self._pwm = pwm
            self.plant.command_thrust(self._thrust[np.minimum(pwm, PWM_TABLE_MAX_US)])
        self._last_count = count
        self.last_packet = packet
        return [self._advance() for _ in range(frames)]

    def _advance(self) -> bytes:
        """One frame of the plant with the present PWM, and its reply."""
        self.plant.advance(1.0 / self.rate_hz)
        self.frames += 1
        self._last_reply = reply_for(self.plant)
        return self._last_reply

    @property
    def pwm_us(self) -> np.ndarray:
        """The thrusters' PWM (us) of the last frame answered."""
        return np.array(self._pwm[: self._n], dtype=float)

    def warm_up(self) -> None:
        """Load the compiled kernels now: the first step takes ~0.7 s, and a firmware kept
        waiting 100 ms resends its frame."""
        plant = self.make_plant(self.step_s)
        plant.command_thrust(self._thrust[np.full(self._n, 1500)])
        plant.advance(self.step_s)
        reply_for(plant)

    def _start(self) -> None:
        """A new dive from the initial state."""
        self.plant = self.make_plant(self.step_s)
        self.frames = 0
        self._pwm = ()


def reply_for(plant: Plant) -> bytes:
    """The JSON reply for the plant now: its time, body specific force with gravity, body
    rates, NED position from home and NED velocity, the body -> NED quaternion."""
    nav = navigation_compiled(plant.x, plant.packed_params, plant.nu_dot(), STANDARD_GRAVITY)
    return encode_reply(plant.time_s, nav.tolist())
