"""`uuv-hil sitl`: the real ArduSub firmware (ArduPilot SITL) flies our vehicle model.

The firmware runs with `--model JSON` in a temporary directory and our plant answers its
servo packets in lockstep (uuv_hil/sitl); its MAVLink port is exposed on the endpoints
`uuv-hil sim` serves. The run's MCAP log holds the physics states with the PWM and thrust
of every frame, and every MAVLink frame both ways (docs/ardupilot-sitl.md).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from firmware_stub.config import ConfigError
from firmware_stub.vehicle import Vehicle, load_vehicle
from uuv_hil.commands.options import (
    add_log_options,
    checked_number,
    parse_duration,
    parse_seed,
)
from uuv_hil.model.current import CurrentModel
from uuv_hil.model.hull import floating_depth
from uuv_hil.model.plant import DivergenceError, Plant
from uuv_hil.recording.naming import default_log_path
from uuv_hil.recording.recorder import Recorder
from uuv_hil.scenario.config import Autopilot
from uuv_hil.sitl.firmware import ARDUSUB_ENV, FirmwareError, defaults_beside, find_ardusub
from uuv_hil.sitl.session import (
    DEFAULT_BUSY_WAIT_US,
    DEFAULT_HOME,
    SitlError,
    SitlSession,
    SitlSetup,
    home_heading_rad,
)
from uuv_hil.transport.udp import DEFAULT_ENDPOINTS, EndpointLink

MAX_SPEEDUP = 1000.0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sitl",
        help="fly the vehicle model with the real ArduSub firmware (ArduPilot SITL, JSON)",
        description="Start the ArduSub SITL binary with --model JSON and answer its servo "
        "packets with this vehicle's 6-DOF model, in lockstep (the firmware's clock is the "
        "physics time). Its MAVLink is served on the endpoints `uuv-hil sim` uses "
        f"({' and '.join(DEFAULT_ENDPOINTS)}) and logged both ways. Ctrl-C or --duration stops.",
    )
    p.add_argument(
        "--vehicle", required=True, type=Path, metavar="NAME.toml", help="vehicle config file"
    )
    p.add_argument(
        "--ardusub",
        metavar="PATH",
        help=f"ArduSub SITL binary (default ${ARDUSUB_ENV}; build one with "
        "`./waf configure --board sitl && ./waf sub`)",
    )
    p.add_argument(
        "--defaults",
        action="append",
        type=Path,
        metavar="FILE",
        help="ArduPilot parameter file(s) under ours (default: sub.parm beside the binary); "
        "repeat for several",
    )
    p.add_argument(
        "--speedup", default="1", metavar="S", help="at most S times real time (default 1)"
    )
    p.add_argument(
        "--rate-hz",
        default="400",
        metavar="HZ",
        help="physics frames per simulated second; the firmware follows it (default 400)",
    )
    p.add_argument(
        "--mavlink",
        action="append",
        metavar="CONN",
        help="endpoint for the firmware's MAVLink (pymavlink connection string); repeat "
        "for several clients; server endpoints without an address bind 127.0.0.1",
    )
    p.add_argument("--duration", metavar="S", help="stop after S simulated seconds")
    add_log_options(p, "MCAP log of the session (default logs/<UTC timestamp>_sitl_<vehicle>.mcap)")
    p.add_argument(
        "--home",
        default=DEFAULT_HOME,
        metavar="LAT,LON,ALT,HDG",
        help="dive site: latitude, longitude (deg), surface altitude (m) and the vehicle's "
        f"initial heading (deg) (default {DEFAULT_HOME})",
    )
    p.add_argument("--seed", default="0", metavar="N", help="ocean-current seed (default 0)")
    p.add_argument(
        "--attach",
        action="store_true",
        help="start no firmware: serve the JSON physics port for one started elsewhere "
        "(sim_vehicle.py -v ArduSub --model JSON); its MAVLink is then not ours to log",
    )
    p.add_argument(
        "--instance",
        metavar="N",
        help="SITL instance (ports + 10 N); default: the first free one (0 with --attach)",
    )
    p.add_argument(
        "--busy-wait-us",
        default=f"{DEFAULT_BUSY_WAIT_US:g}",
        metavar="US",
        help="poll for each servo packet this long before sleeping "
        f"(default {DEFAULT_BUSY_WAIT_US:g}; 0 sleeps at once)",
    )
    p.add_argument(
        "--pipeline",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="send each frame's reply before the firmware asks, so our physics runs while "
        "it computes: the PWM of a frame acts from the next one, one frame (2.5 ms at "
        "400 Hz) of actuator latency (default); --no-pipeline applies it at once, and the "
        "firmware waits for our physics every frame (about half the speed)",
    )
    p.set_defaults(func=main)


def parse_home(text: str) -> str:
    """`LAT,LON,ALT,HDG` checked, in the form the firmware's --home takes."""
    parts = text.split(",")
    if len(parts) != 4:
        raise ConfigError("--home", "", f"expected LAT,LON,ALT,HDG, got {text!r}")
    limits = ((-90.0, 90.0), (-180.0, 180.0), (-500.0, 9000.0), (-360.0, 360.0))
    values = [
        checked_number("--home", v, float, lo, hi)
        for v, (lo, hi) in zip(parts, limits, strict=True)
    ]
    return ",".join(f"{v:.9g}" for v in values)


def plant_factory(vehicle: Vehicle, home: str, seed: int):
    """Plants at rest at home, floating at the waterline as a real vehicle boots (ArduSub's
    depth zero is there), heading as --home says (the firmware's initial yaw)."""
    eta0 = np.array([0.0, 0.0, floating_depth(vehicle), 0.0, 0.0, home_heading_rad(home)])
    eta0[5] = math.atan2(math.sin(eta0[5]), math.cos(eta0[5]))
    return lambda dt_s: Plant(vehicle, dt_s=dt_s, eta0=eta0, current=CurrentModel(seed=seed))


def setup_from_args(args: argparse.Namespace, vehicle: Vehicle) -> SitlSetup:
    """The session the options describe; ConfigError (exit 2) for anything wrong."""
    binary = None
    defaults: tuple[Path, ...] = ()
    if not args.attach:
        try:
            binary = find_ardusub(args.ardusub)
        except FirmwareError as exc:
            raise ConfigError("--ardusub", "", str(exc)) from None
        defaults = tuple(args.defaults) if args.defaults else defaults_beside(binary)
        for path in defaults:
            if not path.is_file():
                raise ConfigError(path, "", "no such parameter file (--defaults)")
    instance = (
        None
        if args.instance is None
        else int(checked_number("--instance", args.instance, int, 0, 39))
    )
    return SitlSetup(
        vehicle=vehicle,
        binary=binary,
        defaults=defaults,
        speedup=checked_number("--speedup", args.speedup, float, 0.01, MAX_SPEEDUP),
        rate_hz=checked_number("--rate-hz", args.rate_hz, float, 50.0, 2000.0),
        home=parse_home(args.home),
        instance=instance,
        busy_wait_s=checked_number("--busy-wait-us", args.busy_wait_us, float, 0.0, 1e6) * 1e-6,
        pipeline=args.pipeline,
    )


def open_log(args: argparse.Namespace, setup: SitlSetup, seed: int) -> Recorder | None:
    if args.no_log:
        return None
    vehicle = setup.vehicle
    name = f"sitl_{vehicle.name}"
    params = "".join(f"{k} {v:.9g}\n" for k, v in setup.firmware_params().items())
    return Recorder(
        args.log or default_log_path(name),
        scenario_name=name,
        metadata={
            "seed": str(seed),
            "autopilot": Autopilot.ARDUSUB_SITL.value,
            "firmware": str(setup.binary) if setup.binary else "attached",
            "speedup": f"{setup.speedup:g}",
            "rate_hz": f"{setup.rate_hz:g}",
            "home": setup.home,
        },
        attachments={"vehicle.toml": args.vehicle.read_bytes(), "uuv-hil.parm": params.encode()},
        vehicle=vehicle,
        signal_guard=args.signal_guard,
    )


def main(args: argparse.Namespace) -> int:
    if args.attach and (args.ardusub or args.defaults or args.mavlink):
        raise ConfigError("--attach", "", "starts no firmware: drop --ardusub/--defaults/--mavlink")
    duration, seed = parse_duration(args.duration), parse_seed(args.seed)
    vehicle = load_vehicle(args.vehicle)
    setup = setup_from_args(args, vehicle)
    links = [] if args.attach else [EndpointLink(c) for c in args.mavlink or DEFAULT_ENDPOINTS]
    recorder = None
    failure: str | None = None
    session: SitlSession | None = None
    try:
        session = SitlSession(setup, plant_factory(vehicle, setup.home, seed), links)
        links = []  # the session owns them now
        recorder = open_log(args, setup, seed)
        if recorder:
            session.record_to(recorder)
        print(
            describe(setup, session, [c for c in args.mavlink or DEFAULT_ENDPOINTS]),
            file=sys.stderr,
        )
        with args.signal_guard.raise_on_sigterm(), session:
            session.run(duration)
            stopped = stop_line(session)  # before the firmware is answered to its exit
    except FirmwareError as exc:  # the binary is there but cannot be executed
        raise ConfigError("--ardusub", "", str(exc)) from None
    except (SitlError, DivergenceError) as exc:
        failure = str(exc)
        if recorder:
            recorder.event(session.physics.time_s if session else 0.0, "error", failure)
    finally:
        for link in links:
            link.close()
        if session is not None:
            session.close()
        if recorder:
            if session is not None:
                recorder.event(session.physics.time_s, "info", counts(session))
            recorder.close()
            print(f"uuv-hil sitl: log {recorder.path}", file=sys.stderr)
    if failure:
        print(f"uuv-hil sitl: error: {failure}", file=sys.stderr)
        return 1
    print(stopped)
    return 0


def stop_line(session: SitlSession) -> str:
    physics = session.physics
    eta = physics.plant.state().eta if physics.plant else np.zeros(6)
    return (
        f"uuv-hil sitl: stopped at t = {physics.time_s:.3f} s, position "
        f"({eta[0]:+.3f}, {eta[1]:+.3f}, {eta[2]:+.3f}) m, {counts(session)}"
    )


def describe(setup: SitlSetup, session: SitlSession, endpoints: list[str]) -> str:
    vehicle = setup.vehicle
    frame = setup.firmware_params()["FRAME_CONFIG"]
    port = session.json_port
    if setup.binary is None:
        return (
            f"uuv-hil sitl: attached: serving JSON physics for {vehicle.name} on UDP "
            f"127.0.0.1:{port}; start the firmware with `sim_vehicle.py -v ArduSub --model "
            f"JSON` and FRAME_CONFIG {frame}; its MAVLink is not tapped (not logged). "
            "Ctrl-C stops"
        )
    return (
        f"uuv-hil sitl: {setup.binary.name} (SITL instance {session.firmware.instance}, "
        f"FRAME_CONFIG {frame}) flies {vehicle.name} at {setup.rate_hz:g} Hz, speedup "
        f"{setup.speedup:g}; MAVLink on {', '.join(endpoints)}; Ctrl-C stops"
    )


def counts(session: SitlSession) -> str:
    physics, loop = session.physics, session.loop
    rate = physics.time_s / loop.counts.wall_s if loop.counts.wall_s else 0.0
    text = (
        f"{physics.frames} frames ({physics.resends} resends, {physics.resets} firmware "
        f"restarts, {loop.counts.bad_packets} bad packets), {rate:.1f}x real time"
    )
    if session.tap is not None:
        d = session.tap.datagrams
        text += f", MAVLink datagrams {d['from_vehicle']} out, {d['to_vehicle']} in"
    return text
