"""UDP (and TCP) endpoints from pymavlink connection strings.

Defaults as the issue: push to udpout:127.0.0.1:14550, where QGroundControl, MAVProxy and
the ArduSub examples listen, and serve udpin:127.0.0.1:14770 for companion controllers.
A server endpoint without an address binds loopback; binding 0.0.0.0 is warned about.
A udpin endpoint answers every client that has sent to it (pymavlink's client set).
"""

from __future__ import annotations

import logging

from pymavlink import mavutil

from firmware_stub.config import ConfigError
from uuv_hil.transport.frames import VEHICLE_COMPID, VEHICLE_SYSID, FrameHook, FrameLink

DEFAULT_ENDPOINTS = ("udpout:127.0.0.1:14550", "udpin:127.0.0.1:14770")
LOOPBACK = "127.0.0.1"
SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
SERVER_SCHEMES = ("udpin", "udp", "tcpin")
# A udpin client silent this long (wall clock, s) stops getting telemetry, unless it is the
# only one.
CLIENT_TIMEOUT_S = 10

log = logging.getLogger(__name__)


def normalise(connection: str) -> str:
    """Check a connection string; give server endpoints without an address loopback."""
    scheme, _, rest = connection.partition(":")
    if scheme not in SCHEMES or not rest:
        raise ConfigError(
            "--mavlink",
            "",
            f"{connection!r} is not a connection string like udpin:127.0.0.1:14770 "
            f"(schemes: {', '.join(SCHEMES)})",
        )
    host, _, port = rest.rpartition(":")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError("--mavlink", "", f"{connection!r}: port must be 1..65535")
    if not host:
        if scheme not in SERVER_SCHEMES:
            raise ConfigError("--mavlink", "", f"{connection!r}: {scheme} needs a host")
        host = LOOPBACK
    warn_if_every_interface(scheme, host)
    return f"{scheme}:{host}:{port}"


def warn_if_every_interface(scheme: str, host: str) -> None:
    """A server endpoint on 0.0.0.0 is reachable from the network: say so."""
    if host == "0.0.0.0" and scheme in SERVER_SCHEMES:
        log.warning("%s binds every interface: the vehicle is reachable from the network", scheme)


class UdpLink(FrameLink):
    """One pymavlink endpoint, read and written as raw bytes."""

    def __init__(self, link_id: int, connection: str, on_frame: FrameHook | None = None) -> None:
        self.connection = normalise(connection)
        super().__init__(link_id, on_frame, datagrams=self.connection.startswith("udp"))
        try:
            self.conn = mavutil.mavlink_connection(
                self.connection,
                source_system=VEHICLE_SYSID,
                source_component=VEHICLE_COMPID,
                udp_timeout=CLIENT_TIMEOUT_S,
            )
        except OSError as exc:
            raise ConfigError("--mavlink", "", f"cannot open {self.connection}: {exc}") from None

    def _read(self) -> bytes:
        try:
            data = self.conn.recv()
        except OSError:
            return b""
        return bytes(data) if data else b""

    def _write(self, raw: bytes) -> None:
        self.conn.write(raw)

    def close(self) -> None:
        self.conn.close()
