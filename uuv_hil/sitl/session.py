"""The lockstep loop: wait for a servo packet, answer it, then log and move MAVLink.

The firmware blocks until it has our reply, and its clock is the reply's timestamp, so the
loop's only job on the critical path is receive -> advance -> reply. Everything else (the
log, the MAVLink tap, a scripted pilot) runs after the reply is sent, while the firmware
computes its next frame (about 100 us of CPU): the state, PWM and thrust are logged at
STATE_LOG_RATE_HZ of physics time (as `uuv-hil sim` does), the MAVLink is moved only when
one of its sockets has a datagram (one poll(2) per frame) and logged in full.

Waiting for a packet polls the socket for `busy_wait_s` before it sleeps in poll(2) with
the MAVLink sockets: waking a sleeping process on another core costs more than the
frame's work on a virtual machine (`firmware_stub.link.busy_wait`).
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from firmware_stub.config import ConfigError
from firmware_stub.link import busy_wait
from firmware_stub.vehicle import Vehicle
from uuv_hil.hil.lockstep import LockstepError
from uuv_hil.recording.recorder import next_sample_s
from uuv_hil.recording.tee import RunSink, frame_logger
from uuv_hil.sitl.firmware import (
    ArduSubProcess,
    FirmwareError,
    FirmwareOptions,
    free_instance,
    instance_ports,
)
from uuv_hil.sitl.json_protocol import ProtocolError, parse_servo_packet
from uuv_hil.sitl.physics import DEFAULT_RATE_HZ, JsonPhysics, PlantFactory
from uuv_hil.sitl.tap import MavlinkTap
from uuv_hil.transport.link import Link

DEFAULT_BUSY_WAIT_US = 500.0
DEFAULT_HOME = "33.810313,-118.393867,0,185"  # ArduPilot's ArduSub test site, heading 185
# AP_Motors6DOF sub_frame_t: the frames with a motor table (7 CUSTOM has none; this
# project's configs use 0 for "no ArduSub frame", so BLUEROV1 = 0 is not offered).
ARDUSUB_FRAMES = {1: "VECTORED", 2: "VECTORED_6DOF", 3: "VECTORED_6DOF_90DEG"}
ARDUSUB_FRAMES |= {4: "SIMPLEROV_3", 5: "SIMPLEROV_4", 6: "SIMPLEROV_5"}
BOOT_TIMEOUT_S = 30.0  # wall time to the first servo packet
SILENCE_TIMEOUT_S = 10.0  # wall time without a servo packet once the firmware is flying
IDLE_POLL_S = 0.05  # sleep between checks while no packet comes
STOP_ANSWERING_S = 2.0  # wall time the firmware is answered after SIGTERM, to exit cleanly
MAX_DATAGRAM = 2048
FrameCallback = Callable[[float], None]


class SitlError(LockstepError):
    """The firmware died or stopped answering: one line for the user (exit 1); a lockstep
    error, so `uuv-hil run`, sweep and the JUnit report treat it as any broken lockstep."""


def bind_json_port(port: int, host: str = "127.0.0.1") -> socket.socket:
    """The physics socket the firmware sends its servo packets to; one line if it is taken."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise ConfigError(
            f"UDP port {port}",
            "",
            f"cannot serve the JSON physics port ({exc.strerror}): another SITL physics "
            "engine is using it; stop it or pick another --instance",
        ) from None
    sock.setblocking(False)
    return sock


@dataclass
class LoopCounts:
    """What happened on the physics socket (reported at exit and in the log)."""

    packets: int = 0
    bad_packets: int = 0
    wall_s: float = 0.0


class SitlLoop:
    """One firmware session: physics socket, plant, MAVLink tap and log, in lockstep."""

    def __init__(
        self,
        physics: JsonPhysics,
        sock: socket.socket,
        *,
        tap: MavlinkTap | None = None,
        sink: RunSink | None = None,
        firmware: ArduSubProcess | None = None,
        busy_wait_s: float = DEFAULT_BUSY_WAIT_US * 1e-6,
        on_frame: FrameCallback | None = None,
        boot_timeout_s: float = BOOT_TIMEOUT_S,
        silence_timeout_s: float = SILENCE_TIMEOUT_S,
    ) -> None:
        self.physics = physics
        self.sock = sock
        self.tap = tap
        self.sink = sink
        self.firmware = firmware
        self.busy_wait_s = busy_wait_s
        self.on_frame = on_frame
        self.boot_timeout_s = boot_timeout_s
        self.silence_timeout_s = silence_timeout_s
        self.counts = LoopCounts()
        self._next_sample_s = 0.0
        # Waiting: for a servo packet or MAVLink. After a frame: is there MAVLink to move?
        self._poller, self._tap_poller = select.poll(), select.poll()
        self._poller.register(sock, select.POLLIN)
        for fd in tap.filenos() if tap else ():
            self._poller.register(fd, select.POLLIN)
            self._tap_poller.register(fd, select.POLLIN)

    def _receive(self) -> tuple[bytes, tuple[str, int]] | None:
        try:
            return self.sock.recvfrom(MAX_DATAGRAM)
        except BlockingIOError:
            return None

    def run(self, duration_s: float | None = None) -> None:
        """Answer frames until duration_s of physics time (None: until interrupted).

        Raises SitlError when the firmware exits or goes silent.
        """
        physics, tap, sink, counts = self.physics, self.tap, self.sink, self.counts
        started = time.monotonic()
        last_packet = started
        resets = physics.resets
        try:
            while duration_s is None or physics.time_s < duration_s:
                received = busy_wait(self._receive, self.busy_wait_s)
                if received is None:
                    self._poller.poll(IDLE_POLL_S * 1e3)
                    if tap:
                        tap.pump(physics.time_s)
                    self._check_alive(time.monotonic() - last_packet, counts.packets > 0)
                    continue
                data, sender = received
                try:
                    packet = parse_servo_packet(data)
                except ProtocolError as exc:
                    counts.bad_packets += 1
                    if sink:
                        sink.event(physics.time_s, "warning", f"JSON physics: {exc}")
                    continue
                frames = physics.frames
                for reply in physics.answer(packet):
                    self.sock.sendto(reply, sender)
                counts.packets += 1
                last_packet = time.monotonic()
                # Off the critical path: the firmware is computing its next frame.
                if physics.frames != frames:
                    self._after_frame(resets != physics.resets)
                    resets = physics.resets
                elif tap:
                    tap.pump(physics.time_s)

        finally:
            counts.wall_s += time.monotonic() - started

    def _after_frame(self, reset: bool) -> None:
        physics, sink = self.physics, self.sink
        if sink:
            if reset:
                sink.event(0.0, "warning", "JSON physics: firmware restarted, new dive at t = 0")
                self._next_sample_s = 0.0
            if physics.time_s >= self._next_sample_s:
                sink.state(physics.plant.state(), physics.pwm_us)
                self._next_sample_s = next_sample_s(physics.time_s)
        if self.tap and (self.tap.in_process or self._tap_poller.poll(0)):
            self.tap.pump(physics.time_s)
        if self.on_frame:
            self.on_frame(physics.time_s)

    def _check_alive(self, silent_s: float, flying: bool) -> None:
        firmware = self.firmware
        if firmware is not None and (status := firmware.returncode()) is not None:
            raise SitlError(
                f"ArduSub SITL exited with status {status}: {last_line(firmware)}",
                self.physics.time_s,
            )
        limit = self.silence_timeout_s if flying else self.boot_timeout_s
        if silent_s > limit:
            what = "stopped sending servo packets" if flying else "sent no servo packet"
            detail = f": {last_line(firmware)}" if firmware is not None else ""
            raise SitlError(
                f"ArduSub SITL {what} for {silent_s:.0f} s{detail}", self.physics.time_s
            )


def last_line(firmware: ArduSubProcess | None) -> str:
    """The firmware's last line of output, to name what happened."""
    if firmware is None:
        return ""
    lines = [line for line in firmware.output().splitlines() if line.strip()]
    return lines[-1].strip() if lines else "(no output)"


def ardusub_frame(vehicle: Vehicle) -> int:
    """The vehicle's FRAME_CONFIG for the firmware; ConfigError when it has none."""
    frame = vehicle.frame_config
    if frame not in ARDUSUB_FRAMES:
        raise ConfigError(
            vehicle.source,
            "frame.frame_config",
            f"{frame} is no ArduSub frame the firmware can fly: one of "
            + ", ".join(f"{k} ({v})" for k, v in ARDUSUB_FRAMES.items()),
        )
    return frame


def home_heading_rad(home: str) -> float:
    """The initial yaw (rad) of a `LAT,LON,ALT,HDG` home: HDG in degrees, 0 if absent."""
    parts = home.split(",")
    return math.radians(float(parts[3])) if len(parts) > 3 else 0.0


def claim_instance(options: FirmwareOptions) -> tuple[ArduSubProcess, socket.socket]:
    """The firmware (not started) and its bound JSON port. Without a fixed instance, the
    first free one whose JSON port we bind: binding it claims the instance, so sessions
    started at the same moment (a sweep's workers) take different ones."""
    start = 0
    while True:
        chosen = options.instance if options.instance is not None else free_instance(start)
        firmware = ArduSubProcess(replace(options, instance=chosen))
        try:
            return firmware, bind_json_port(firmware.json_port)
        except ConfigError:
            firmware.close()
            if options.instance is not None:
                raise
            start = chosen + 1


@dataclass(frozen=True)
class SitlSetup:
    """How one firmware session runs; binary None attaches to a firmware started elsewhere."""

    vehicle: Vehicle
    binary: Path | None
    defaults: tuple[Path, ...] = ()
    params: Mapping[str, float] = field(default_factory=dict)
    speedup: float = 1.0
    rate_hz: float = DEFAULT_RATE_HZ
    max_step_s: float = 1e-3  # the physics step is the frame period split into steps <= this
    home: str = DEFAULT_HOME
    instance: int | None = None
    busy_wait_s: float = DEFAULT_BUSY_WAIT_US * 1e-6
    pipeline: bool = True  # our physics runs while the firmware computes (sitl.physics)

    def firmware_params(self) -> dict[str, float]:
        """Our parameters on top of the defaults files: the vehicle's frame, then the caller's."""
        return {"FRAME_CONFIG": ardusub_frame(self.vehicle), **self.params}


class SitlSession:
    """The firmware process (unless attached), physics socket, MAVLink tap and loop.

    A context manager: entering starts the firmware, leaving stops it and closes every
    socket; `run(duration_s)` flies it.
    """

    def __init__(
        self,
        setup: SitlSetup,
        make_plant: PlantFactory,
        links: list[Link],
        borrowed: Sequence[Link] = (),
    ) -> None:
        """links: MAVLink clients of the firmware, closed with the session; borrowed: the
        caller's clients (an external controller's link), served but left open."""
        params = setup.firmware_params()
        self.setup = setup
        self.physics = JsonPhysics(
            setup.vehicle, make_plant, setup.rate_hz, setup.max_step_s, int(setup.pipeline)
        )
        self.firmware: ArduSubProcess | None = None
        self.tap: MavlinkTap | None = None
        if setup.binary is None:
            port = instance_ports(setup.instance or 0)["json"][1]
        else:
            self.tap = MavlinkTap(links, borrowed=borrowed)
            options = FirmwareOptions(
                binary=setup.binary,
                model="JSON:127.0.0.1",
                speedup=setup.speedup,
                defaults=setup.defaults,
                params=params,
                serial={0: self.tap.serial_device},
                home=setup.home,
                instance=setup.instance,
                rate_hz=round(setup.rate_hz),
            )
            port = None
        try:
            if port is None:
                self.firmware, self.sock = claim_instance(options)
            else:
                self.sock = bind_json_port(port)
        except (ConfigError, FirmwareError):
            self.close()
            raise
        self.loop = SitlLoop(
            self.physics,
            self.sock,
            tap=self.tap,
            firmware=self.firmware,
            busy_wait_s=setup.busy_wait_s,
            boot_timeout_s=BOOT_TIMEOUT_S if self.firmware else math.inf,
        )

    def on_frame(self, callback: FrameCallback | None) -> None:
        """Call callback(physics time) after every frame (a pilot, a trace); None: nothing."""
        self.loop.on_frame = callback

    def record_to(self, sink: RunSink) -> None:
        """Log every frame's state and PWM, and the MAVLink both ways, to sink."""
        self.loop.sink = sink
        if self.tap is not None:
            self.tap.on_frame = frame_logger(sink)

    @property
    def json_port(self) -> int:
        return self.sock.getsockname()[1]

    def run(self, duration_s: float | None) -> None:
        self.loop.run(duration_s)

    def stop_firmware(self) -> None:
        """SIGTERM the firmware and answer its frames until it exits (within STOP_ANSWERING_S
        of wall time): in lockstep it waits for a reply before it looks at the signal. A
        firmware that never flew is only signalled; close() kills what is left."""
        firmware = self.firmware
        if firmware is None or firmware.returncode() is not None:
            return
        firmware.terminate()
        if self.loop.counts.packets == 0:
            return
        self.loop.on_frame = None  # its callbacks fly the vehicle: that is over
        deadline = time.monotonic() + STOP_ANSWERING_S
        with contextlib.suppress(SitlError):  # its exit, as the loop sees it
            while firmware.returncode() is None and time.monotonic() < deadline:
                self.loop.run(self.physics.time_s + 1.0 / self.physics.rate_hz)

    def close(self) -> None:
        """Stop the firmware, close the tap (and its links) and the physics socket."""
        if self.firmware is not None:
            try:
                self.stop_firmware()
            finally:
                self.firmware.close()
        if self.tap is not None:
            self.tap.close()
        if getattr(self, "sock", None) is not None:
            self.sock.close()

    def __enter__(self) -> SitlSession:
        self.physics.warm_up()
        if self.firmware is not None:
            self.firmware.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
