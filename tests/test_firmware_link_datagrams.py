"""firmware_stub's link parses each UDP datagram on its own: a broken one loses only itself."""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.link import VehicleLink
from tests.test_ardusub_support import free_udp_port


@pytest.mark.timeout(30)
def test_a_truncated_datagram_does_not_swallow_the_next_one() -> None:
    port = free_udp_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    vehicle = mavlink.MAVLink(None, 1, 1)
    heartbeat = bytes(vehicle.heartbeat_encode(12, 3, 81, 19, 3).pack(vehicle))
    status = bytes(vehicle.sys_status_encode(*([0] * 13)).pack(vehicle))
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for _ in range(20):
            sender.sendto(status[:9], ("127.0.0.1", port))  # header says more bytes follow
            sender.sendto(heartbeat, ("127.0.0.1", port))
        received = []
        for _ in range(20):
            received += link.poll(0.1)
            if sum(m.get_type() == "HEARTBEAT" for m in received) == 20:
                break
    finally:
        sender.close()
        link.close()
    assert sum(m.get_type() == "HEARTBEAT" for m in received) == 20
    assert link.dropped_partial_frames >= 20
