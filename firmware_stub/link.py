"""The controller's MAVLink connection to a vehicle (ArduSub or `uuv-hil sim`), via pymavlink.

Only what ArduSub offers is used: HEARTBEAT, MAV_CMD_DO_SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM,
MAV_CMD_SET_MESSAGE_INTERVAL, telemetry, and RC_CHANNELS_OVERRIDE (or, for the simulator,
HIL_ACTUATOR_CONTROLS). The controller is sysid 255, compid 191, a GCS-type peer.
With a signing key every frame is signed and unsigned or wrongly signed ones are dropped
(counted). With `lost_after_s`, `poll` raises VehicleLostError once a vehicle that was there has
sent nothing for that long (the simulator or the autopilot died, or the link did). With
`busy_wait_s` (lockstep), `poll` polls for that long before it sleeps (see `busy_wait`); with
`respond` it hands each of the vehicle's messages on before its own bookkeeping, so that a
lockstep answer leaves as soon as it is computed; with `answer_tick` too, a lockstep tick
is handed on before even its message objects are built.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import TypeVar

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink picks its wire protocol

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import (
    CONTROLLER_COMPID,
    CONTROLLER_SYSID,
    FramePacker,
    LockstepTick,
    actuator_controls_message,
    decode_datagram,
    decode_tick_datagram,
)
from firmware_stub.hil import (
    arm_command,
    command_long,
    controller_heartbeat,
    is_vehicle_heartbeat,
)
from firmware_stub.signing import SIGNATURE_REFUSED, SigningKey, describe_refused, new_signing, sign

Message = mavlink.MAVLink_message
# Our HEARTBEAT: every HEARTBEAT_PERIOD_S of our clock and of the vehicle's (its
# time_boot_ms): a SITL at --speedup 5 would otherwise hear one per 5 s of its time, its
# GCS failsafe's timeout (FS_GCS_TIMEOUT 5 s; sub.parm sets FS_GCS_ENABLE 2, disarm).
HEARTBEAT_PERIOD_S = 1.0
COMMAND_RETRY_S = 1.0
# Silence after which a vehicle counts as gone: HEARTBEAT is 1 Hz and telemetry comes at the
# control rate, so 2.5 s is over two missed heartbeats and the loss is known within 3 s.
VEHICLE_LOST_S = 2.5
TELEMETRY = (
    mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,  # climb: the depth rate
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,  # what the thrusters get, to check them
)


T = TypeVar("T")
DEFAULT_BUSY_WAIT_US = 1000.0  # lockstep answers come within ~0.2 ms; a slow peer costs 1 ms
_yield_core: Callable[[], None] = getattr(os, "sched_yield", None) or (lambda: time.sleep(0))


def busy_wait(poll: Callable[[], T], budget_s: float) -> T:
    """Call the non-blocking `poll` until it returns something or budget_s has passed,
    yielding the core between calls; its last result.

    Lockstep waits this way before it sleeps. Waking a process that sleeps on another core
    costs an inter-processor interrupt, on a virtual machine 50-100 us through the
    hypervisor: more than a whole lockstep tick's work, paid twice a tick. A peer that polls
    is reached without one. Yielding lets a peer that shares the core run.
    """
    result = poll()
    deadline = time.perf_counter() + budget_s
    while not result and time.perf_counter() < deadline:
        _yield_core()
        result = poll()
    return result


class LinkError(Exception):
    """The vehicle did not do what was asked (no heartbeat, arming refused): one line."""


class VehicleLostError(LinkError):
    """The vehicle has been silent for `lost_after_s`."""


class VehicleLink:
    """One pymavlink connection, a heartbeat of our own, commands that wait for their ACK."""

    def __init__(
        self,
        connection: str,
        clock: Callable[[], float] = time.monotonic,
        signing_key: SigningKey | None = None,
        lost_after_s: float | None = None,
        busy_wait_s: float = 0.0,
        target_system: int | None = None,
    ) -> None:
        """target_system: the vehicle to fly; None flies the first one heard. Either way,
        once it is known, other vehicles' heartbeats and messages are ignored (counted)."""
        self.connection = connection
        self.busy_wait_s = busy_wait_s
        self.clock = clock
        self.lost_after_s = lost_after_s
        self.master = mavutil.mavlink_connection(
            connection,
            source_system=CONTROLLER_SYSID,
            source_component=CONTROLLER_COMPID,
            dialect="ardupilotmega",  # MAVLink 2 with MAVLINK20 set
        )
        if signing_key is not None:
            sign(self.master.mav, new_signing(signing_key))
        # a lockstep answer in a few struct calls, where pymavlink's pack takes ~15 us
        self._actuator_packer = (
            None
            if signing_key is not None
            else FramePacker(mavlink.MAVLink_hil_actuator_controls_message, self.master.mav)
        )
        self.target_system = 1 if target_system is None else target_system
        self._target_locked = target_system is not None
        self.other_vehicles: set[int] = set()
        self.vehicle_armed = False
        self.last_vehicle_heartbeat_s = -float("inf")
        self.last_vehicle_message_s = -float("inf")
        self.refused_frames = 0
        self.dropped_partial_frames = 0
        self._datagrams = isinstance(self.master, mavutil.mavudp)
        self.statustext = ""
        self.heard: set[str] = set()  # message types from the vehicle since `listen`
        self._next_heartbeat_s = -float("inf")
        self.vehicle_time_s = 0.0  # the vehicle's clock (time_boot_ms) as last heard
        self._heartbeat_vehicle_s = 0.0  # the vehicle's clock at our last heartbeat

    def send(self, msg: Message) -> None:
        self.master.mav.send(msg)

    def send_actuator_controls(self, fields: tuple) -> None:
        """A HIL_ACTUATOR_CONTROLS from its payload in wire order (`demand_fields`): packed
        by `FramePacker` on an unsigned link (the same bytes and sequence numbers as
        pymavlink's), by pymavlink, which signs, on a signed one."""
        packer = self._actuator_packer
        if packer is None:
            self.send(actuator_controls_message(fields))
            return
        frame = packer.pack(*fields)
        self.master.write(frame)
        mav = self.master.mav  # the counters `MAVLink.send` keeps (no send_callback here)
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)

    def poll(
        self,
        timeout_s: float,
        respond: Callable[[Message], None] | None = None,
        answer_tick: Callable[[LockstepTick], None] | None = None,
    ) -> list[Message]:
        """Messages from the vehicle: waits up to timeout_s for the first, then drains.

        respond: called with each of them as soon as its datagram is decoded, before the
        next is read and before anything is noted of them (heartbeats, arming, the vehicle's
        clock, pymavlink's own state): a lockstep answer leaves first.
        answer_tick: called instead of respond with a datagram that is exactly one unsigned
        lockstep tick of the vehicle's (`decode_tick`), before its messages are built; it
        does what respond would do with them.
        """
        self.heartbeat_if_due()
        drain = partial(self._drain, respond, answer_tick)
        got = busy_wait(drain, min(self.busy_wait_s, timeout_s))
        if not got:
            deadline = time.monotonic() + max(timeout_s, 1e-3)
            while not got and (remaining := deadline - time.monotonic()) > 0:
                self.master.select(min(remaining, 0.05))
                got = drain()
        if self._actuator_packer is not None:  # unsigned: see `_decoded`
            self._post([msg for msg, _ in got])
        now = self.clock()
        msgs = [msg for msg, accepted in got if self._note(msg, accepted, now)]
        self._check_alive(now)
        return msgs

    def _drain(
        self,
        respond: Callable[[Message], None] | None,
        answer_tick: Callable[[LockstepTick], None] | None,
    ) -> list[tuple[Message, bool]]:
        """Every message that has arrived, without waiting, with whether it is the vehicle's."""
        got: list[tuple[Message, bool]] = []
        if self._datagrams:
            while datagram := self.master.recv():
                got += self._datagram(datagram, respond, answer_tick)
        else:
            while (msg := self.master.recv_msg()) is not None:
                got += self._decoded([msg], respond)
        return got

    def _datagram(
        self,
        datagram: bytes,
        respond: Callable[[Message], None] | None,
        answer_tick: Callable[[LockstepTick], None] | None,
    ) -> list[tuple[Message, bool]]:
        """One UDP datagram's messages (`_decoded`), a lockstep tick of the vehicle's handed
        to answer_tick first when there is one."""
        master = self.master
        if master.first_byte:
            master.auto_mavlink_version(datagram)
        if answer_tick is not None:
            tick = decode_tick_datagram(master.mav, datagram, self.target_system)
            if tick is not None:
                answer_tick(tick)
                return self._decoded(tick.messages(), None)  # answered: nothing to respond
        return self._decoded(self._parse_datagram(datagram), respond)

    def _decoded(
        self, msgs: list[Message], respond: Callable[[Message], None] | None
    ) -> list[tuple[Message, bool]]:
        """Decoded messages, each with `_accept`'s verdict; the vehicle's go to respond.

        pymavlink's recv_msg posts what it parses (posting twice does nothing); datagrams
        are posted here on a signed link, before respond, as posting may change the link id
        it signs with, and by `poll` after the answers on an unsigned one.
        """
        if self._actuator_packer is None:
            self._post(msgs)
        got = [(msg, self._accept(msg)) for msg in msgs]
        if respond is not None:
            for msg, accepted in got:
                if accepted:
                    respond(msg)
        return got

    def _post(self, msgs: list[Message]) -> None:
        """pymavlink's bookkeeping of received messages (its per-system state, losses)."""
        for msg in msgs:
            self.master.post_message(msg)

    def _parse_datagram(self, datagram: bytes) -> list[Message]:
        """The frames of one UDP datagram, as `mavudp.recv_msg` would parse them.

        pymavlink parses a UDP link as one byte stream; a datagram only ever holds whole
        frames, so bytes left over once a datagram's frames are parsed are a broken frame.
        They are dropped before the next datagram is parsed, so that they cannot swallow it.
        A lockstep tick's frames are decoded without pymavlink's parser (`decode_datagram`).
        """
        parser = self.master.mav
        msgs = decode_datagram(parser, datagram)
        if msgs is None:
            msgs = []
            msg = parser.parse_char(datagram)
            while msg is not None:
                msgs.append(msg)
                msg = parser.parse_char(b"") if parser.buf_len() > 0 else None
            if parser.buf_len() > 0:
                self._drop_partial_frame()
        return msgs

    def _drop_partial_frame(self) -> None:
        parser = self.master.mav
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.dropped_partial_frames += 1

    def _check_alive(self, now: float) -> None:
        silent_s = now - self.last_vehicle_message_s
        seen = self.last_vehicle_heartbeat_s > -float("inf")
        if self.lost_after_s is None or not seen or silent_s <= self.lost_after_s:
            return
        self.last_vehicle_heartbeat_s = -float("inf")  # wait_vehicle waits for it anew
        self.vehicle_armed = False
        # A restarted vehicle signs from its own clock, which may lag the timestamps its
        # last run had reached; new streams are still held to a minute of our clock.
        self.master.mav.signing.stream_timestamps.clear()
        raise VehicleLostError(
            f"vehicle lost: nothing from system {self.target_system} for {silent_s:.1f} s"
        )

    def _accept(self, msg: Message) -> bool:
        """Whether msg is the vehicle's (the first vehicle HEARTBEAT heard chooses it, unless
        target_system did)."""
        if msg.get_type() == "BAD_DATA":
            return False
        if not self._target_locked and is_vehicle_heartbeat(msg):
            self.target_system, self._target_locked = msg.get_srcSystem(), True
        return msg.get_srcSystem() == self.target_system

    def _note(self, msg: Message, accepted: bool, now: float) -> bool:
        """Track the vehicle's heartbeat, arming and STATUSTEXT, refusals and other
        vehicles; `accepted` (`_accept`) returned."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if msg.reason == SIGNATURE_REFUSED:
                self.refused_frames += 1
                if self.refused_frames == 1:
                    print(f"refused {describe_refused(bytes(msg.data))}", file=sys.stderr)
            return False
        if kind == "STATUSTEXT":
            self.statustext = msg.text
        if is_vehicle_heartbeat(msg):
            if not accepted:
                self._note_other_vehicle(msg.get_srcSystem())
                return False
            self.vehicle_armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.last_vehicle_heartbeat_s = now
        if accepted:
            self.last_vehicle_message_s = now
            self.heard.add(kind)
            if (boot_ms := getattr(msg, "time_boot_ms", None)) is not None:
                self.vehicle_time_s = boot_ms * 1e-3
        return accepted

    def _note_other_vehicle(self, sysid: int) -> None:
        """Another vehicle on the link: never flown, said once per vehicle."""
        if sysid not in self.other_vehicles:
            self.other_vehicles.add(sysid)
            print(
                f"ignoring vehicle {sysid}: flying vehicle {self.target_system} "
                "(--target-system chooses)",
                file=sys.stderr,
            )

    def heartbeat_if_due(self) -> None:
        """Our HEARTBEAT, once HEARTBEAT_PERIOD_S has passed on our clock or the vehicle's
        (or the vehicle's went back: it rebooted)."""
        now = self.clock()
        vehicle_s = self.vehicle_time_s - self._heartbeat_vehicle_s
        if now >= self._next_heartbeat_s or not 0.0 <= vehicle_s < HEARTBEAT_PERIOD_S:
            self.send(controller_heartbeat())
            self._next_heartbeat_s = now + HEARTBEAT_PERIOD_S
            self._heartbeat_vehicle_s = self.vehicle_time_s

    def wait_vehicle(self, timeout_s: float) -> None:
        """Block until a vehicle HEARTBEAT arrives (ours goes out meanwhile)."""
        deadline = self.clock() + timeout_s
        while self.last_vehicle_heartbeat_s == -float("inf"):
            if self.clock() >= deadline:
                refused = (
                    f" ({self.refused_frames} frames refused: unsigned or wrongly signed; "
                    "the same --signing-key on both sides?)"
                    if self.refused_frames
                    else ""
                )
                raise LinkError(
                    f"no vehicle HEARTBEAT on {self.connection} within {timeout_s:g} s{refused}"
                )
            self.poll(min(0.2, deadline - self.clock()))

    def listen(self, duration_s: float, enough: frozenset[str] = frozenset()) -> set[str]:
        """The message types the vehicle sends within duration_s, or until all of `enough`
        have come (its messages are dropped)."""
        self.heard = set()
        deadline = self.clock() + duration_s
        while (remaining := deadline - self.clock()) > 0 and not enough <= self.heard:
            self.poll(min(remaining, 0.05))
        return set(self.heard)

    def command(self, msg: Message, timeout_s: float) -> int:
        """Send a COMMAND_LONG (again every second) until its COMMAND_ACK; the result."""
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            self.send(msg)
            resend = min(deadline, self.clock() + COMMAND_RETRY_S)
            while self.clock() < resend:
                for reply in self.poll(resend - self.clock()):
                    if reply.get_type() == "COMMAND_ACK" and reply.command == msg.command:
                        return int(reply.result)
        raise LinkError(f"no COMMAND_ACK for command {msg.command} within {timeout_s:g} s")

    def set_mode(self, custom_mode: int, timeout_s: float = 5.0) -> None:
        msg = command_long(
            self.target_system,
            mavlink.MAV_CMD_DO_SET_MODE,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            custom_mode,
        )
        if self.command(msg, timeout_s) != mavlink.MAV_RESULT_ACCEPTED:
            raise LinkError(f"the vehicle refused mode {custom_mode} ({self.statustext or '?'})")

    def arm(self, timeout_s: float = 15.0) -> None:
        """Arm, retrying while PreArm checks fail (an AHRS settles in about a second)."""
        deadline = self.clock() + timeout_s
        while self.command(arm_command(self.target_system), timeout_s) != (
            mavlink.MAV_RESULT_ACCEPTED
        ):
            if self.clock() >= deadline:
                raise LinkError(f"the vehicle refused to arm ({self.statustext or '?'})")
            self.poll(COMMAND_RETRY_S)
        self.vehicle_armed = True  # its next HEARTBEAT will say so too

    def disarm(self, timeout_s: float = 2.0) -> bool:
        """Disarm; False when the vehicle did not acknowledge in time."""
        try:
            result = self.command(arm_command(self.target_system, arm=False), timeout_s)
        except LinkError:
            return False
        return result == mavlink.MAV_RESULT_ACCEPTED

    def request_telemetry(self, rate_hz: float) -> None:
        """Ask for the state messages and SERVO_OUTPUT_RAW at rate_hz (in the vehicle's time;
        a real ArduSub denies HIL_STATE_QUATERNION)."""
        for msg_id in TELEMETRY:
            self.send(
                command_long(
                    self.target_system, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz
                )
            )

    def close(self) -> None:
        self.master.close()
