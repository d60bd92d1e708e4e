"""The simulator side of the MAVLink lockstep handshake (docs/lockstep.md).

Connect: the simulator (sysid 1, a SUBMARINE HEARTBEAT, disarmed) waits, within
`connect_timeout_s` of wall time, for a controller's HEARTBEAT and an arm command, which
it ACKs. Each control tick k it then sends LOCAL_POSITION_NED and HIL_STATE_QUATERNION
(time_usec = round(t_k 1e6)), and a HEARTBEAT once per simulated second, and waits up to
`timeout_s` for the HIL_ACTUATOR_CONTROLS whose time_usec echoes the tick; only then may
the plant advance. Answers for other ticks are counted and dropped. A missing answer, a
disarm or a dead link raise `LockstepError` naming the tick. Finish: a disarmed HEARTBEAT.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import (
    BASE_MODE_DISARMED,
    MODE_MANUAL,
    VEHICLE_COMPID,
    VEHICLE_SYSID,
    FramePacker,
    LockstepAnswer,
    answer_of,
    decode_answer,
    decode_controls,
    decode_frames,
    hil_state_fields,
    hil_state_message,
    pack_message,
)
from firmware_stub.control_law import Demand
from firmware_stub.signing import SIGNATURE_REFUSED, SigningKey, describe_refused, new_signing, sign
from firmware_stub.vehicle import Vehicle
from firmware_stub.vehicle_math import mat_vec, quaternion_rotation_rows
from uuv_hil.model.plant import Motion
from uuv_hil.signing import RefusalReporter
from uuv_hil.transport.faults import FaultyLink, LinkFaults
from uuv_hil.transport.link import Link, frame_parser

Message = mavlink.MAVLink_message
DEFAULT_TIMEOUT_S = 5.0
DEFAULT_CONNECT_TIMEOUT_S = 30.0
DEFAULT_RETRANSMIT_S = 0.05  # wall time without an answer before a tick is sent again
HEARTBEAT_PERIOD_S = 1.0


class LockstepError(RuntimeError):
    """The controller did not keep step; the message names the tick and what went wrong."""

    def __init__(self, message: str, time_s: float = 0.0) -> None:
        super().__init__(message)
        self.time_s = time_s

    def __reduce__(self) -> tuple[type, tuple[str, float]]:
        """Picklable with its time, so it reaches the driver from a worker process as is."""
        return (type(self), (str(self), self.time_s))


class MavlinkLog(Protocol):
    def mavlink(self, time_s: float, direction: str, raw: bytes) -> None: ...
    def event(self, time_s: float, level: str, text: str) -> None: ...


@dataclass(frozen=True)
class LockstepOptions:
    """How long to wait: for each tick's answer, and for a controller to connect and arm;
    with a signing key, frames are signed and unsigned or wrongly signed ones refused."""

    timeout_s: float = DEFAULT_TIMEOUT_S
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S
    signing_key: SigningKey | None = None
    faults: LinkFaults | None = None  # injected on the ticks' frames once connected
    retransmit_s: float = DEFAULT_RETRANSMIT_S


def tick_fields(motion: Motion, time_usec: int) -> tuple[tuple, tuple]:
    """What the controller sees of one tick, as the payloads of its two frames in wire order:
    LOCAL_POSITION_NED (x, y, z and the NED velocity, float32), then HIL_STATE_QUATERNION
    (`firmware_stub.codec.hil_state_fields`: the quaternion and body rates, float32, and a
    coarser position for controllers that read only it). The second is the tick's last
    frame: the one to answer.
    """
    quaternion, nu, position = motion.quaternion, motion.nu, motion.position_ned
    # v_ned = R_b^n(q) v on floats (numpy's 3 x 3 product costs more than the tick's
    # arithmetic; it rounds its last bit differently, which float32 and cm/s never show)
    v_ned = mat_vec(quaternion_rotation_rows(*quaternion), nu[:3])
    local_position = (time_usec // 1000, *position, *v_ned)
    hil_state = hil_state_fields(time_usec, quaternion, nu[3:], position, v_ned, motion.nu_dot[:3])
    return local_position, hil_state


def state_messages(motion: Motion, time_usec: int) -> list[Message]:
    """The tick's two frames as pymavlink messages (see `tick_fields`)."""
    local_position, hil_state = tick_fields(motion, time_usec)
    return [
        mavlink.MAVLink_local_position_ned_message(*local_position),
        hil_state_message(hil_state),
    ]


class TickPacker:
    """The tick's two frames from one sender: `FramePacker`s when unsigned (about 5x faster
    than packing pymavlink messages), pymavlink (which signs) when the link is signed."""

    def __init__(self, encoder: mavlink.MAVLink) -> None:
        self.encoder = encoder
        self._packers = None
        if not encoder.signing.sign_outgoing:
            self._packers = (
                FramePacker(mavlink.MAVLink_local_position_ned_message, encoder),
                FramePacker(mavlink.MAVLink_hil_state_quaternion_message, encoder),
            )

    def pack(self, motion: Motion, time_usec: int) -> list[bytes]:
        if self._packers is None:
            return [pack_message(msg, self.encoder) for msg in state_messages(motion, time_usec)]
        local_position, hil_state = tick_fields(motion, time_usec)
        return [self._packers[0].pack(*local_position), self._packers[1].pack(*hil_state)]


class LockstepSession:
    """One run's handshake over a link: connect, one exchange per tick, finish."""

    def __init__(
        self,
        link: Link,
        vehicle: Vehicle,
        options: LockstepOptions = LockstepOptions(),
        log: MavlinkLog | None = None,
        clock: Callable[[], float] = time.monotonic,
        idle: Callable[[], None] | None = None,
    ) -> None:
        """idle: called once a tick's frames are sent, while the controller works out its
        answer (the caller's logging goes there, off the lockstep's critical path)."""
        self.link = link
        self.vehicle = vehicle
        self.options = options
        self.log = log
        self.clock = clock
        self.idle = idle
        self.armed = False
        self.custom_mode = MODE_MANUAL
        self.stale_answers = 0
        self._last_stale_usec = 0
        self.retransmissions = 0
        self.ticks_retransmitted = 0
        # The in-process pipe under faults answers None at once: bound its resends as the
        # timeout bounds them on a real link.
        self._max_retransmissions = math.ceil(options.timeout_s / options.retransmit_s)
        self.time_s = 0.0
        self._encoder = mavlink.MAVLink(None, VEHICLE_SYSID, VEHICLE_COMPID)
        self._signing = None if options.signing_key is None else new_signing(options.signing_key)
        if self._signing is not None:
            sign(self._encoder, self._signing)
        self._tick_packer = TickPacker(self._encoder)
        self.refused_frames = 0
        self._last_refusal = ""
        self._refusals = RefusalReporter(log, "uuv-hil run")
        self._next_heartbeat_s = 0.0
        self._controller: tuple[int, int] | None = None

    # ------------------------------------------------------------------ phases

    def connect(self) -> None:
        """Wait for a controller to send its HEARTBEAT and arm the vehicle."""
        deadline = self.clock() + self.options.connect_timeout_s
        next_heartbeat = self.clock()
        while not self.armed:
            now = self.clock()
            if now >= deadline:
                heard = (
                    f"heard controller {self._controller[0]}/{self._controller[1]}, "
                    "but it never armed"
                    if self._controller
                    else "no controller HEARTBEAT arrived"
                )
                raise LockstepError(
                    f"lockstep: no controller connected within "
                    f"{self.options.connect_timeout_s:g} s ({heard}){self._refused_note()}"
                )
            if now >= next_heartbeat:
                self._send(self._heartbeat())
                next_heartbeat = now + HEARTBEAT_PERIOD_S
            data = self.link.receive(min(deadline, next_heartbeat) - now)
            if data is not None:
                self._handle_all(data, tick=None)
        if self.options.faults is not None and self.options.faults.active:
            self.link = FaultyLink(self.link, self.options.faults, self.clock)

    def exchange(self, tick: int, motion: Motion, time_usec: int) -> Demand:
        """Send tick `tick`'s motion and return the controller's answer for it."""
        self.time_s = motion.time_s
        frames = []
        if motion.time_s >= self._next_heartbeat_s:
            frames.append(pack_message(self._heartbeat(), self._encoder))
            self._next_heartbeat_s += HEARTBEAT_PERIOD_S
        frames += self._tick_packer.pack(motion, time_usec)
        self._send_tick(frames)
        if self.idle is not None:
            self.idle()
        deadline = self.clock() + self.options.timeout_s
        sent = 1
        while True:
            remaining = deadline - self.clock()
            wait = min(remaining, self.options.retransmit_s)
            data = self.link.receive(wait) if remaining > 0 else None
            if data is None:
                if self.link.lossless or remaining <= 0 or sent > self._max_retransmissions:
                    raise LockstepError(self._missing(tick, time_usec, sent), self.time_s)
                self._send_tick(frames)  # lost on the way, or its answer was
                self.retransmissions += 1
                self.ticks_retransmitted += sent == 1
                sent += 1
                continue
            for answer in self._handle_all(data, tick):
                if answer.time_usec == time_usec:
                    return decode_controls(answer.controls, answer.flags, self.vehicle)
                self.stale_answers += 1
                self._last_stale_usec = answer.time_usec

    def finish(self) -> None:
        """Tell the controller the run is over: the vehicle disarms. Log what lossy
        links cost: ticks sent again, answers ignored."""
        self.armed = False
        self._send(self._heartbeat())
        if self.log is not None and (self.retransmissions or self.stale_answers):
            self.log.event(self.time_s, "warning", self.link_report())

    def link_report(self) -> str:
        return (
            f"lockstep: {self.ticks_retransmitted} ticks sent again "
            f"({self.retransmissions} retransmissions), {self.stale_answers} answers for "
            "other ticks ignored"
        )

    # ------------------------------------------------------------------ messages

    def _missing(self, tick: int, time_usec: int, sent: int) -> str:
        text = (
            f"lockstep: no HIL_ACTUATOR_CONTROLS for tick {tick} (t = {time_usec * 1e-6:.6f} s, "
            f"time_usec {time_usec}) within {self.options.timeout_s:g} s"
        )
        if sent > 1:
            text += f" (the tick sent {sent} times)"
        if self.stale_answers:
            text += (
                f"; {self.stale_answers} answers echoed other ticks "
                f"(last time_usec {self._last_stale_usec})"
            )
        return text + self._refused_note()

    def _refused_note(self) -> str:
        if not self.refused_frames:
            return ""
        return (
            f"; {self.refused_frames} frames refused ({self._last_refusal}): "
            "do both sides use the same --signing-key?"
        )

    def _handle_all(self, data: bytes, tick: int | None) -> list[LockstepAnswer]:
        """Handle every frame in data; returns the HIL_ACTUATOR_CONTROLS among them. An
        unsigned tick's answer is read from its payload (`decode_answer`); anything else is
        parsed (`_handle_frames`)."""
        self._log("to_vehicle", data)
        answer = decode_answer(data) if self._signing is None else None
        answers = [answer] if answer is not None else self._handle_frames(data, tick)
        self._refusals.update(self.time_s, self.refused_frames, self._last_refusal)
        return answers

    def _handle_frames(self, data: bytes, tick: int | None) -> list[LockstepAnswer]:
        """Parse data and handle each frame: commands, the first HEARTBEAT, refusals; the
        answers among them. Each datagram on its own parser, so that a corrupted length
        byte drops its own datagram and never swallows the next."""
        answers = []
        msgs = decode_frames(data) if self._signing is None else None
        if msgs is None:
            msgs = frame_parser(self._signing).parse_buffer(data) or []
        for msg in msgs:
            kind = msg.get_type()
            if kind == "HIL_ACTUATOR_CONTROLS":
                answers.append(answer_of(msg))
            elif kind == "BAD_DATA" and msg.reason == SIGNATURE_REFUSED:
                self.refused_frames += 1
                self._last_refusal = describe_refused(bytes(msg.data))
            elif kind == "HEARTBEAT" and self._controller is None:
                self._controller = (msg.get_srcSystem(), msg.get_srcComponent())
                self._send(self._heartbeat())
            elif kind in ("COMMAND_LONG", "COMMAND_INT"):
                self._command(msg, tick)
        return answers

    def _command(self, msg: Message, tick: int | None) -> None:
        result = mavlink.MAV_RESULT_ACCEPTED
        if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 0 and tick is not None:
                raise LockstepError(
                    f"lockstep: the controller disarmed the vehicle at tick {tick}", self.time_s
                )
            was_armed, self.armed = self.armed, msg.param1 == 1
            self._send(self._ack(msg, result))
            if self.armed != was_armed:
                self._send(self._heartbeat())
            return
        if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.custom_mode = int(msg.param2)
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self._send(self._ack(msg, result))

    def _heartbeat(self) -> Message:
        armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        return mavlink.MAVLink_heartbeat_message(
            type=mavlink.MAV_TYPE_SUBMARINE,
            autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode=BASE_MODE_DISARMED | armed,
            custom_mode=self.custom_mode,
            system_status=mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY,
            mavlink_version=3,
        )

    @staticmethod
    def _ack(msg: Message, result: int) -> Message:
        """COMMAND_ACK: command, result, progress 0, result_param2 0, to the sender."""
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        return mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, *sender)

    def _send_tick(self, frames: list[bytes]) -> None:
        """The tick's frames in one datagram (a tick arrives whole or not at all), then
        logged (the log splits it into its frames): the controller starts on its answer
        before the log is written."""
        datagram = b"".join(frames)
        self.link.send(datagram)
        self._log("from_vehicle", datagram)

    def _send(self, msg: Message) -> None:
        frame = pack_message(msg, self._encoder)
        self._log("from_vehicle", frame)
        self.link.send(frame)

    def _log(self, direction: str, raw: bytes) -> None:
        if self.log is not None:
            self.log.mavlink(self.time_s, direction, raw)
