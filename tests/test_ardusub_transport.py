"""Endpoints: connection strings, loopback by default, several clients on one server."""

# ruff: noqa: F811 (pytest fixtures imported from the support module)
from __future__ import annotations

import logging

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.config import ConfigError
from tests.test_ardusub_support import make_harness, of_type  # noqa: F401
from uuv_hil.transport.udp import DEFAULT_ENDPOINTS, normalise


def test_defaults_push_to_14550_and_serve_14770_on_loopback():
    assert DEFAULT_ENDPOINTS == ("udpout:127.0.0.1:14550", "udpin:127.0.0.1:14770")


@pytest.mark.parametrize(
    ("given", "expected"),
    [
        ("udpin::14770", "udpin:127.0.0.1:14770"),
        ("udpin:14770", "udpin:127.0.0.1:14770"),
        ("tcpin::5760", "tcpin:127.0.0.1:5760"),
        ("udpout:192.168.2.1:14550", "udpout:192.168.2.1:14550"),
    ],
)
def test_server_endpoints_bind_loopback_unless_an_address_is_given(given, expected):
    assert normalise(given) == expected


def test_binding_every_interface_is_warned_about(caplog):
    with caplog.at_level(logging.WARNING):
        assert normalise("udpin:0.0.0.0:14770") == "udpin:0.0.0.0:14770"
    assert "every interface" in caplog.text


@pytest.mark.parametrize("bad", ["/dev/ttyACM0", "udpin:127.0.0.1:x", "udpout::14550", "udp"])
def test_bad_connection_strings_are_config_errors(bad):
    with pytest.raises(ConfigError):
        normalise(bad)


def test_two_clients_on_one_endpoint_both_get_streams_and_can_command(make_harness):
    h = make_harness()
    second = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{h.port}", source_system=255, source_component=191
    )
    try:
        second.mav.heartbeat_send(6, 8, 0, 0, 4)
        h.deliver()
        first_beats = of_type(h.advance(2.0), "HEARTBEAT")
        second_beats = []
        while (msg := second.recv_match(blocking=False)) is not None:
            second_beats += [msg] if msg.get_type() == "HEARTBEAT" else []
        assert len(first_beats) >= 2 and len(second_beats) >= 2
        second.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 0, 0, 0, 0, 0, 0)
        h.deliver()
        ack = second.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and h.vehicle.mode == 0
    finally:
        second.close()
