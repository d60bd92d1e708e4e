"""The controller's lockstep fast path (`VehicleLink.poll`'s answer_tick, `LockstepController
.answer_tick`) answers exactly as the path through pymavlink's message objects: the same bytes
on the wire, the same estimate, demand and link state after every datagram, whatever comes
(heartbeats, other vehicles, signed, broken or reordered frames, any attitude)."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import LockstepTick, pack_message
from firmware_stub.field import serve_lockstep
from firmware_stub.hil import LockstepController
from firmware_stub.link import VehicleLink
from firmware_stub.signing import SigningKey, key_from_passphrase, new_signing, sign
from tests.test_ardusub_support import free_udp_port
from tests.test_firmware_lockstep_answer import _controller

TICK_USEC = 20_000
KEY = SigningKey(Path("test.key"), key_from_passphrase("fast path"))


def _quaternion(rng: np.random.Generator) -> list[float]:
    """A unit quaternion (scalar first): level-ish, anywhere, or pitched to about +-90 deg."""
    kind = rng.integers(3)
    if kind == 0:
        q = rng.normal([1.0, 0.0, 0.0, 0.0], 0.1)
    elif kind == 1:
        q = rng.normal(0.0, 1.0, 4)
    else:
        theta = rng.choice([-1.0, 1.0]) * (math.pi / 2 - 10.0 ** -rng.uniform(1, 7))
        half = [rng.uniform(-math.pi, math.pi) / 2, theta / 2, rng.uniform(-math.pi, math.pi) / 2]
        (cr, cp, cy), (sr, sp, sy) = np.cos(half), np.sin(half)
        q = np.array(
            [
                cr * cp * cy + sr * sp * sy,
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
            ]
        )
    return (q / np.linalg.norm(q)).tolist()


def _state_messages(rng: np.random.Generator, k: int) -> list[mavlink.MAVLink_message]:
    """Tick k's LOCAL_POSITION_NED and HIL_STATE_QUATERNION, at random (speeds up to tens
    of m/s, rates of rad/s)."""
    time_usec = k * TICK_USEC
    scale = 10.0 if rng.random() < 0.1 else 1.0
    x, v = rng.normal(0.0, 5.0, 3), rng.normal(0.0, scale, 3)
    alt = int(rng.integers(-50_000, 1_000))
    return [
        mavlink.MAVLink_local_position_ned_message(time_usec // 1000, *x, *v),
        mavlink.MAVLink_hil_state_quaternion_message(
            time_usec,
            _quaternion(rng),
            *rng.normal(0.0, scale, 3),
            369914000 + int(rng.integers(-1000, 1000)),
            353308000 + int(rng.integers(-1000, 1000)),
            alt,
            *rng.integers(-3000, 3000, 3).tolist(),
            0,
            0,
            *rng.integers(-1000, 1000, 3).tolist(),
        ),
    ]


def _datagrams(rng: np.random.Generator, n: int, signed: bool) -> list[tuple[str, bytes]]:
    """n datagrams as a lockstep simulator sends them (signed or not), a heartbeat each
    simulated second (disarmed at first), with every kind of datagram that is not a plain
    tick mixed in; each with its kind."""

    def sender(sysid: int, signs: bool) -> mavlink.MAVLink:
        encoder = mavlink.MAVLink(None, sysid, 1)
        return sign(encoder, new_signing(KEY)) if signs else encoder

    vehicle, other, odd = sender(1, signed), sender(7, signed), sender(1, not signed)
    datagrams = []
    for k in range(n):
        msgs = _state_messages(rng, k)
        if k % 50 == 0:
            base_mode = 81 if k < 100 else 209
            msgs.insert(0, mavlink.MAVLink_heartbeat_message(12, 3, base_mode, 19, 4, 3))
        kind, draw = "heartbeat tick" if k % 50 == 0 else "tick", rng.random()
        encoder = other if draw < 0.05 else odd if draw < 0.10 else vehicle
        frames = [pack_message(m, encoder) for m in msgs]
        if draw < 0.05:
            kind = "other vehicle"
        elif draw < 0.10:
            kind = "unsigned" if signed else "signed"
        elif draw < 0.13:
            kind, frames = "reversed", frames[::-1]
        elif draw < 0.16:
            kind, frames = "state alone", frames[-1:]  # answered from the last position
        elif draw < 0.19:
            kind, frames[-1] = "partial", frames[-1][:-4]
        elif draw < 0.21:
            kind, frames[-1] = "bad crc", frames[-1][:-1] + bytes([frames[-1][-1] ^ 1])
        elif draw < 0.23:  # the position from another vehicle: not taken, nor answered from
            kind, frames[-2] = "mixed senders", pack_message(msgs[-2], other)
        datagrams.append((kind, b"".join(frames)))
    return datagrams


def _messages(kept: dict) -> dict[str, bytes]:
    """The last message of each type that pymavlink keeps (`post_message`), as its bytes."""
    return {k: bytes(m.get_msgbuf()) for k, m in kept.items() if hasattr(m, "get_msgbuf")}


def _state(controller: LockstepController, link: VehicleLink) -> list:
    """Everything the controller and the link keep of what they heard, floats bit for bit
    (repr: NaN equal to NaN)."""
    e, d, mav = controller.estimate, controller.last_demand, link.master.mav
    estimate = [
        e.position_ned.tobytes(),
        e.velocity_ned.tobytes(),
        e.euler.tobytes(),
        e.rates.tobytes(),
        e.time_s,
        e.has_attitude,
        repr(e.received_s),
        repr(e._origin),
    ]
    demand = None if d is None else [repr(value) for value in vars(d).values()]
    pymavlink = [_messages(link.master.messages)] + [
        (sysid, _messages(state.messages)) for sysid, state in link.master.sysid_state.items()
    ]
    counters = [
        mav.total_packets_received,
        mav.total_bytes_received,
        mav.total_receive_errors,
        mav.total_packets_sent,
        mav.seq,
    ]
    noted = [
        link.target_system,
        link.other_vehicles,
        link.vehicle_armed,
        link.last_vehicle_heartbeat_s,
        link.last_vehicle_message_s,
        link.refused_frames,
        link.dropped_partial_frames,
        link.heard,
        link.vehicle_time_s,
    ]
    return [estimate, demand, pymavlink, counters, noted]


class _Side:
    """A link and controller, served the fast way or the existing one, and the simulator's
    socket that talks to it."""

    def __init__(
        self, fast: bool, signing_key: SigningKey | None, clock: Callable[[], float] = lambda: 0.0
    ) -> None:
        self.port = free_udp_port()
        self.link = VehicleLink(
            f"udpin:127.0.0.1:{self.port}", clock=clock, signing_key=signing_key
        )
        self.controller = _controller()
        self.fast = fast
        self.fast_ticks = 0
        self.sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sim.settimeout(0.002)  # the answers are sent within poll

    def exchange(self, datagram: bytes) -> tuple[list[bytes], list[bytes]]:
        """The messages the link returns for datagram, and the frames it sent back."""

        def respond(msg: mavlink.MAVLink_message) -> None:
            self.controller.respond(msg, self.link)

        def answer_tick(tick: LockstepTick) -> None:
            self.fast_ticks += 1
            self.controller.answer_tick(tick, self.link)

        self.sim.sendto(datagram, ("127.0.0.1", self.port))
        msgs = self.link.poll(1.0, respond, answer_tick if self.fast else None)
        frames = []
        try:
            while True:
                frames.append(self.sim.recv(1024))
        except TimeoutError:
            pass
        return [bytes(m.get_msgbuf()) for m in msgs], frames

    def close(self) -> None:
        self.sim.close()
        self.link.close()


@pytest.mark.timeout(120)
@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_the_fast_path_answers_and_notes_as_the_message_path(signed: bool) -> None:
    key = KEY if signed else None
    fast, existing = _Side(True, key), _Side(False, key)
    answers: dict[str, list[int]] = {}
    try:
        for kind, datagram in _datagrams(np.random.default_rng(16), 150 if signed else 400, signed):
            got = fast.exchange(datagram)
            assert got == existing.exchange(datagram), kind
            assert _state(fast.controller, fast.link) == _state(
                existing.controller, existing.link
            ), kind
            answer_id = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
            answers.setdefault(kind, []).append(sum(f[7] == answer_id for f in got[1]))
    finally:
        fast.close()
        existing.close()
    assert set(answers["tick"]) == {1} and len(answers["tick"]) > (100 if signed else 250)
    assert set(answers["heartbeat tick"]) == {1}
    # the plain ticks took the fast path, the others the existing one (all on a signed link)
    assert fast.fast_ticks == (0 if signed else len(answers["tick"]))
    assert set(answers["other vehicle"]) == {0}  # another vehicle's ticks go unanswered
    assert set(answers["unsigned" if signed else "signed"]) == ({0} if signed else {1})


def test_serve_lockstep_takes_the_fast_path() -> None:
    """`python -m firmware_stub --lockstep`'s loop hands a plain tick to answer_tick."""
    side = _Side(True, None, clock=time.monotonic)
    ticks = []
    side.controller.answer_tick = lambda tick, replies: ticks.append(tick)  # type: ignore[method-assign]
    datagram = b"".join(
        pack_message(m, mavlink.MAVLink(None, 1, 1))
        for m in _state_messages(np.random.default_rng(1), 1)
    )
    try:
        side.sim.sendto(datagram, ("127.0.0.1", side.port))
        serve_lockstep(side.link, side.controller, duration_s=0.2)
    finally:
        side.close()
    assert len(ticks) == 1 and ticks[0].time_usec == TICK_USEC
