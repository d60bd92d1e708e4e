"""The firmware's MAVLink port, fanned out to our endpoints and logged both ways.

The firmware sends its SERIAL0 to `udpclient:127.0.0.1:PORT` (`serial_device`), a socket
of ours; every datagram from it goes unchanged to every client link (`uuv-hil sim`'s
endpoints: udpout 14550 for a GCS, udpin 14770 for a companion computer), and every
datagram from a client goes unchanged to the firmware, as mavlink-router does on a
BlueROV2's companion computer. Nothing is parsed or repacked: sequence numbers, system
ids and signatures are the firmware's and the clients'. Each datagram passes `on_frame`
(direction, raw, time_s) on its way, for the log.
"""

from __future__ import annotations

import socket
from collections.abc import Sequence

from uuv_hil.transport.frames import FROM_VEHICLE, TO_VEHICLE, FrameHook
from uuv_hil.transport.link import Link

MAX_DATAGRAM = 65535


class MavlinkTap:
    """A transparent proxy between the firmware's MAVLink port and client links."""

    def __init__(
        self, links: list[Link], on_frame: FrameHook | None = None, borrowed: Sequence[Link] = ()
    ) -> None:
        """links are the tap's to close; borrowed ones (a caller's) are served, not closed."""
        self.links = [*links, *borrowed]
        self._owned = links
        # Whether a client link has no socket (a pilot in this process): pump every frame.
        self.in_process = len(self._client_links()) < len(self.links)
        self.on_frame = on_frame
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.setblocking(False)
        self._firmware: tuple[str, int] | None = None
        self.datagrams = {FROM_VEHICLE: 0, TO_VEHICLE: 0}

    @property
    def serial_device(self) -> str:
        """The firmware's --serialN argument that sends that port to this tap."""
        return f"udpclient:127.0.0.1:{self._sock.getsockname()[1]}"

    def filenos(self) -> list[int]:
        """Every socket the tap reads (to wait on together with the physics socket)."""
        return [self._sock.fileno(), *(link.fileno() for link in self._client_links())]

    def _client_links(self) -> list[Link]:
        """Links with a socket to wait on (`fileno`; an in-process link has none)."""
        return [link for link in self.links if hasattr(link, "fileno")]

    def pump(self, time_s: float) -> None:
        """Move every waiting datagram, both ways, stamped with time_s."""
        hook = self.on_frame
        while True:
            try:
                raw, self._firmware = self._sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                break
            self.datagrams[FROM_VEHICLE] += 1
            for link in self.links:
                link.send(raw)
            if hook:
                hook(FROM_VEHICLE, raw, time_s)
        for link in self.links:
            while (raw := link.receive(0.0)) is not None:
                if self._firmware is None:
                    continue  # the firmware has not spoken yet: nowhere to send it
                self._sock.sendto(raw, self._firmware)
                self.datagrams[TO_VEHICLE] += 1
                if hook:
                    hook(TO_VEHICLE, raw, time_s)

    def close(self) -> None:
        for link in self._owned:
            link.close()
        self._sock.close()
