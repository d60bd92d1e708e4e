"""firmware_stub's lockstep answers over UDP: pymavlink's bytes and sequence numbers, sent
before the link's bookkeeping, which is still done."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import (
    CONTROLLER_COMPID,
    CONTROLLER_SYSID,
    pack_message,
)
from firmware_stub.control_law import PDLaw
from firmware_stub.controller import PDController
from firmware_stub.hil import LockstepController
from firmware_stub.link import VehicleLink
from firmware_stub.mission import Mission, parse_setpoint
from firmware_stub.signing import SigningKey, key_from_passphrase
from firmware_stub.vehicle import load_vehicle
from tests.conftest import VEHICLES
from tests.test_ardusub_support import free_udp_port
from uuv_hil.transport.link import frame_parser

TICKS = 300  # more answers than sequence numbers: they wrap
TICK_USEC = 2000  # 0.6 s of the vehicle's clock: no heartbeat of our own falls due


def _controller() -> LockstepController:
    vehicle = load_vehicle(VEHICLES / "thesis_uuv.toml")
    law = PDLaw(PDController(vehicle, 9.0, 6.0), Mission.hold(parse_setpoint("x=1,z=0.5")))
    return LockstepController(vehicle, law)


def _tick(encoder: mavlink.MAVLink, k: int, rng: np.random.Generator) -> bytes:
    """Tick k as the simulator sends it: a HEARTBEAT each simulated second (disarmed at
    first), LOCAL_POSITION_NED, HIL_STATE_QUATERNION."""
    time_usec = k * TICK_USEC
    x, v = rng.normal(0.0, 2.0, 3), rng.normal(0.0, 0.5, 3)
    q = rng.normal([1.0, 0.0, 0.0, 0.0], 0.1)
    q /= np.linalg.norm(q)
    rates = rng.normal(0.0, 0.3, 3)
    msgs = []
    if k % 50 == 0:
        base_mode = 81 if k == 0 else 209
        msgs.append(mavlink.MAVLink_heartbeat_message(12, 3, base_mode, 19, 4, 3))
    msgs.append(mavlink.MAVLink_local_position_ned_message(time_usec // 1000, *x, *v))
    msgs.append(
        mavlink.MAVLink_hil_state_quaternion_message(
            time_usec, q.tolist(), *rates, 369914000, 353308000, -500, 1, 2, 3, 0, 0, 0, 0, 0
        )
    )
    return b"".join(pack_message(m, encoder) for m in msgs)


@pytest.mark.timeout(30)
def test_answers_are_pymavlinks_frames_in_sequence_and_the_bookkeeping_follows() -> None:
    port = free_udp_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}", clock=lambda: 0.0)
    controller, twin = _controller(), _controller()
    vehicle, other = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 2, 1)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.settimeout(1.0)
    rng = np.random.default_rng(5)
    seen_when_answered = []

    def respond(msg: mavlink.MAVLink_message) -> None:
        if msg.get_type() == "HIL_STATE_QUATERNION":
            seen_when_answered.append(link.vehicle_time_s)
        controller.respond(msg, link)

    expected, frames = [], []
    try:
        for k in range(TICKS):
            datagram = _tick(vehicle, k, rng)
            for msg in frame_parser().parse_buffer(datagram):
                expected += twin.receive(msg)
            sim.sendto(datagram, ("127.0.0.1", port))
            if k == 100:  # another vehicle's tick is neither answered nor noted
                sim.sendto(_tick(other, k, rng), ("127.0.0.1", port))
            while not link.poll(0.5, respond):
                pass
            while len(frames) < len(expected):
                frames.append(sim.recv(1024))
    finally:
        sim.close()
        link.close()

    seqs = [f[4] for f in frames]
    assert seqs == [(seqs[0] + i) % 256 for i in range(len(frames))]
    reference = mavlink.MAVLink(None, CONTROLLER_SYSID, CONTROLLER_COMPID)
    kinds = []
    for frame, msg in zip(frames, expected, strict=True):
        reference.seq = frame[4]
        assert frame == pack_message(msg, reference)
        kinds.append(msg.get_type())
    # a heartbeat tick: our HEARTBEAT (and, disarmed, the arm command) before the answer
    assert kinds[:3] == ["HEARTBEAT", "COMMAND_LONG", "HIL_ACTUATOR_CONTROLS"]
    assert kinds.count("HIL_ACTUATOR_CONTROLS") == TICKS
    assert link.other_vehicles == {2}
    # answered before the tick was noted (the previous tick's clock), noted after
    boot_ms = [k * TICK_USEC // 1000 for k in range(TICKS)]
    assert seen_when_answered[1:] == [ms * 1e-3 for ms in boot_ms[:-1]]
    assert link.vehicle_time_s == boot_ms[-1] * 1e-3
    assert link.vehicle_armed and link.heard >= {"HIL_STATE_QUATERNION", "LOCAL_POSITION_NED"}
    assert link.master.sysid_state[1].messages["HIL_STATE_QUATERNION"].time_usec == (
        (TICKS - 1) * TICK_USEC
    )  # pymavlink's own state (post_message)
    assert link.master.mav.total_packets_sent == len(frames) + 1  # and the first heartbeat


@pytest.mark.timeout(30)
def test_a_signed_link_signs_its_answers() -> None:
    port = free_udp_port()
    key = SigningKey(Path("test.key"), key_from_passphrase("test"))
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", port))
    receiver.settimeout(1.0)
    link = VehicleLink(f"udpout:127.0.0.1:{port}", signing_key=key)
    fields = (20_000, 1, 0.25, -0.5, *([0.0] * 14), 128)
    try:
        link.send_actuator_controls(fields)
        frame = receiver.recv(1024)
    finally:
        receiver.close()
        link.close()
    assert frame[2] & mavlink.MAVLINK_IFLAG_SIGNED
    (msg,) = frame_parser().parse_buffer(frame)
    assert msg.controls[:2] == [0.25, -0.5] and msg.time_usec == 20_000
