"""UDP links: a lockstep server socket, and pymavlink endpoints for `uuv-hil sim`.

`UdpLink` listens on udpin:HOST:PORT and answers whoever sent the last datagram: the
simulator side of a lockstep run with an external controller. `EndpointLink` is one
pymavlink connection string (udpin, udpout, udp, udpbcast, tcp, tcpin) read and written
as raw bytes. Defaults of `uuv-hil sim`: push to udpout:127.0.0.1:14550, where
QGroundControl, MAVProxy and the ArduSub examples listen, and serve udpin:127.0.0.1:14770
for companion controllers. A server endpoint without an address binds loopback; binding
0.0.0.0 is warned about. A udpin endpoint answers every client that has sent to it
(pymavlink's client set).

Server sockets bind exclusively: pymavlink's udpin sets SO_REUSEADDR, with which, on Linux,
a second local program that sets it too can bind the same port and take every datagram
sent to the simulator (the last binder gets them). Ours never set it, so such a bind fails,
and a port already taken is refused with one line.
"""

from __future__ import annotations

import errno
import logging
import select
import socket

from pymavlink import mavutil

from firmware_stub.codec import VEHICLE_COMPID, VEHICLE_SYSID
from firmware_stub.config import ConfigError
from firmware_stub.link import busy_wait

DEFAULT_ENDPOINTS = ("udpout:127.0.0.1:14550", "udpin:127.0.0.1:14770")
DEFAULT_EXTERNAL_CONNECTION = "udpin:127.0.0.1:14560"  # lockstep: where the simulator listens
LOOPBACK = "127.0.0.1"
SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
SERVER_SCHEMES = ("udpin", "udp", "tcpin")
MAX_DATAGRAM = 65535
# A udpin client silent this long (wall clock, s) stops getting telemetry, unless it is the
# only one.
CLIENT_TIMEOUT_S = 10

log = logging.getLogger(__name__)


def free_udp_port(host: str = LOOPBACK) -> int:
    """A UDP port on host that nothing holds right now (the kernel's pick), for a server
    endpoint a peer is then told about."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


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


def distinct(connections: list[str]) -> list[str]:
    """The connection strings, normalised; the same endpoint given twice is refused."""
    seen: list[str] = []
    for connection in connections:
        endpoint = normalise(connection)
        if endpoint in seen:
            raise ConfigError("--mavlink", "", f"{endpoint} given twice")
        seen.append(endpoint)
    return seen


def bind_exclusive(address: tuple[str, int], connection: str) -> socket.socket:
    """A UDP socket bound to address without SO_REUSEADDR (no one can bind beside it);
    a port already taken or an address not ours is a ConfigError."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            problem = "port already in use (another simulator, SITL or program listens there)"
        else:
            problem = f"cannot listen there ({exc.strerror})"
        raise ConfigError("--mavlink", connection, problem) from None
    return sock


class _ExclusiveUdpServer(mavutil.mavudp):
    """pymavlink's udpin (its client set and client timeout) on an exclusive socket."""

    def __init__(self, connection: str, timeout_s: float) -> None:
        host, _, port = connection.partition(":")[2].rpartition(":")
        sock = bind_exclusive((host, int(port)), connection)
        # Made as udpout, which binds nothing; then the bound socket takes its place.
        super().__init__(
            f"{host}:{port}",
            input=False,
            source_system=VEHICLE_SYSID,
            source_component=VEHICLE_COMPID,
            timeout=timeout_s,
        )
        self.port.close()
        sock.setblocking(False)
        self.port, self.fd, self.udp_server = sock, sock.fileno(), True


def _udp_address(connection: str) -> tuple[str, int]:
    kind, _, rest = connection.partition(":")
    host, _, port = rest.rpartition(":")
    if kind not in ("udpin", "udp") or not host or not port.isdigit():
        raise ConfigError(
            "--mavlink", connection, "expected udpin:HOST:PORT (the simulator listens there)"
        )
    warn_if_every_interface(kind, host)
    return host, int(port)


class UdpLink:
    """Listens on udpin:HOST:PORT and answers whoever sent the last datagram.

    `receive` polls for up to busy_wait_s before it sleeps (`firmware_stub.link.busy_wait`).
    """

    lossless = False

    def __init__(
        self, connection: str = DEFAULT_EXTERNAL_CONNECTION, busy_wait_s: float = 0.0
    ) -> None:
        address = _udp_address(connection)
        self.connection = connection
        self.busy_wait_s = busy_wait_s
        self._socket = bind_exclusive(address, connection)
        self.peer: tuple[str, int] | None = None

    @property
    def port(self) -> int:
        return self._socket.getsockname()[1]

    def send(self, datagram: bytes) -> None:
        if self.peer is not None:
            self._socket.sendto(datagram, self.peer)

    def fileno(self) -> int:
        """The socket, to wait on with others (select/poll)."""
        return self._socket.fileno()

    def receive(self, timeout_s: float) -> bytes | None:
        if timeout_s <= 0:
            self._nonblocking()
            return self._receive_now()
        busy_s = min(self.busy_wait_s, timeout_s)
        if busy_s > 0:
            self._nonblocking()
            data = busy_wait(self._receive_now, busy_s)
            if data is not None or busy_s >= timeout_s:
                return data
            timeout_s -= busy_s
        self._socket.settimeout(max(timeout_s, 1e-4))
        try:
            data, self.peer = self._socket.recvfrom(MAX_DATAGRAM)
        except TimeoutError:
            return None
        return data

    def _nonblocking(self) -> None:
        """The socket non-blocking: one fcntl only when a timed wait left it blocking (a
        lockstep tick's receive is non-blocking, the syscall would be on every tick)."""
        if self._socket.gettimeout() != 0.0:
            self._socket.setblocking(False)

    def _receive_now(self) -> bytes | None:
        """A datagram that has arrived, or None (the socket is non-blocking)."""
        try:
            data, self.peer = self._socket.recvfrom(MAX_DATAGRAM)
        except BlockingIOError:
            return None
        return data

    def close(self) -> None:
        self._socket.close()


class EndpointLink:
    """One pymavlink endpoint, read and written as raw bytes (`datagrams`: UDP, not TCP)."""

    lossless = False

    def __init__(self, connection: str) -> None:
        self.connection = normalise(connection)
        self.datagrams = self.connection.startswith("udp")
        if self.connection.startswith(("udpin:", "udp:")):
            self.conn = _ExclusiveUdpServer(self.connection, CLIENT_TIMEOUT_S)
            return
        try:
            self.conn = mavutil.mavlink_connection(
                self.connection,
                source_system=VEHICLE_SYSID,
                source_component=VEHICLE_COMPID,
                udp_timeout=CLIENT_TIMEOUT_S,
            )
        except OSError as exc:
            raise ConfigError("--mavlink", "", f"cannot open {self.connection}: {exc}") from None

    def fileno(self) -> int:
        """The connection's socket, to wait on with others (select/poll)."""
        return self.conn.fd

    def send(self, datagram: bytes) -> None:
        self.conn.write(datagram)

    def receive(self, timeout_s: float) -> bytes | None:
        """A datagram (or the bytes a stream has waiting); waits up to timeout_s for one."""
        data = self._receive_now()
        if data is None and timeout_s > 0:
            select.select([self.conn.fd], [], [], timeout_s)
            data = self._receive_now()
        return data

    def _receive_now(self) -> bytes | None:
        try:
            data = self.conn.recv()
        except OSError:
            return None
        return bytes(data) if data else None

    def close(self) -> None:
        self.conn.close()
