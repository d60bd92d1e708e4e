"""The ArduSub SITL process: found or refused in one line, started, parameters on top, stopped."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from firmware_stub.vehicle import load_vehicle
from tests.conftest import ROOT, VEHICLES, run_cli
from uuv_hil.model.current import CurrentModel
from uuv_hil.model.hull import floating_depth
from uuv_hil.model.plant import Plant
from uuv_hil.recording.recorder import STATE_LOG_RATE_HZ
from uuv_hil.sitl.firmware import (
    ArduSubProcess,
    FirmwareError,
    FirmwareOptions,
    find_ardusub,
    free_instance,
    instance_ports,
)
from uuv_hil.sitl.json_protocol import ServoPacket
from uuv_hil.sitl.physics import JsonPhysics
from uuv_hil.sitl.pilot import PilotPlan, ScriptedPilot
from uuv_hil.sitl.session import SitlSession, SitlSetup
from uuv_hil.transport.memory import MemoryLink
from uuv_hil.transport.udp import free_udp_port


def test_find_ardusub_names_what_was_tried(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("UUV_HIL_ARDUSUB", raising=False)
    missing = tmp_path / "ardusub"
    with pytest.raises(FirmwareError, match=r"does not exist.*waf configure --board sitl"):
        find_ardusub(missing)
    missing.write_text("#!/bin/sh\n")
    with pytest.raises(FirmwareError, match="is not executable"):
        find_ardusub(missing)
    missing.chmod(0o755)
    assert find_ardusub(missing) == missing.resolve()
    monkeypatch.setenv("UUV_HIL_ARDUSUB", str(missing))
    assert find_ardusub(None, fallbacks=(tmp_path / "other",)) == missing.resolve()
    monkeypatch.delenv("UUV_HIL_ARDUSUB")
    with pytest.raises(FirmwareError, match="no ArduSub SITL binary given"):
        find_ardusub(None)


def test_free_instance_skips_a_busy_port():
    first = free_instance()
    kind, port = instance_ports(first)["json"]
    with socket.socket(socket.AF_INET, kind) as squatter:
        squatter.bind(("0.0.0.0", port))
        assert free_instance(first) > first


@pytest.mark.timeout(60)
def test_real_firmware_starts_takes_our_parameters_and_stops(ardusub_binary, ardusub_defaults):
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    options = FirmwareOptions(
        binary=ardusub_binary,
        defaults=ardusub_defaults,
        params={"SURFACE_DEPTH": -0.25, "PILOT_SPEED": 123},
        serial={0: f"udpclient:127.0.0.1:{port}"},
        speedup=5,
    )
    try:
        with ArduSubProcess(options) as firmware:
            assert gcs.wait_heartbeat(timeout=30) is not None, firmware.output()
            assert (
                gcs.messages["HEARTBEAT"].autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            )
            values = {}
            deadline = time.monotonic() + 20
            while len(values) < 2 and time.monotonic() < deadline:
                for name in ("SURFACE_DEPTH", "PILOT_SPEED"):
                    if name not in values:
                        gcs.mav.param_request_read_send(1, 1, name.encode(), -1)
                msg = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
                if msg is not None and msg.param_id in ("SURFACE_DEPTH", "PILOT_SPEED"):
                    values[msg.param_id] = msg.param_value
            assert values == pytest.approx({"SURFACE_DEPTH": -0.25, "PILOT_SPEED": 123})
            workdir = firmware.workdir
            assert (workdir / "eeprom.bin").exists()
            assert firmware.returncode() is None
        assert firmware.returncode() is not None
        assert not workdir.exists()
    finally:
        gcs.close()


def test_a_file_that_cannot_run_is_one_error(tmp_path: Path):
    fake = tmp_path / "ardusub"
    fake.write_bytes(b"\x7fELF-not-really")
    fake.chmod(0o755)
    firmware = ArduSubProcess(FirmwareOptions(binary=fake))
    with pytest.raises(FirmwareError, match="cannot start"):
        firmware.start()
    assert not firmware.workdir.exists()
    assert os.access(fake, os.X_OK)


@pytest.mark.timeout(180)
def test_real_ardusub_takes_the_floating_vehicle_down_to_1m_in_alt_hold_deterministically(
    ardusub_binary, ardusub_defaults
):
    """The acceptance test: boot floating at the waterline, arm, ALT_HOLD, sticks neutral,
    depth target 1 m, at speedup 200 (as fast as the round trip goes). Then the same frames
    into a fresh plant give the same replies, byte for byte: same frames in, same states out."""
    vehicle = load_vehicle(VEHICLES / "bluerov2.toml")
    z_float = floating_depth(vehicle)
    assert z_float > 0.1  # it has a hull and floats (+2 N)
    eta0 = np.array([0.0, 0.0, z_float, 0.0, 0.0, 0.0])
    link = MemoryLink()
    pilot = ScriptedPilot(link, PilotPlan(mode="ALT_HOLD", depth_m=1.0))
    depths: list[tuple[float, float]] = []
    setup = SitlSetup(vehicle, ardusub_binary, ardusub_defaults, speedup=200)

    def make_plant(dt_s: float) -> Plant:
        return Plant(vehicle, dt_s=dt_s, eta0=eta0, current=CurrentModel(seed=7))

    session = SitlSession(setup, make_plant, [link])
    physics = session.physics
    exchanges: list[tuple[ServoPacket, bytes]] = []
    answer = physics.answer

    def recorded(packet: ServoPacket) -> bytes:
        exchanges.append((packet, answer(packet)))
        return exchanges[-1][1]

    physics.answer = recorded  # what the firmware sent, what it got

    def on_frame(time_s: float) -> None:
        pilot(time_s)
        depths.append((time_s, float(physics.plant.x[2])))

    session.on_frame(on_frame)
    with session:
        session.run(30.0)
        flown = physics.frames  # stopping, the firmware is answered until it exits
    assert pilot.armed and pilot.custom_mode == 2, pilot.texts[-5:]
    assert pilot.armed_at_s < 10.0
    t, z = np.array(depths).T
    assert np.all(np.abs(z[t < pilot.armed_at_s] - z_float) < 1e-3)  # afloat until armed
    holding = z[t >= 20.0]
    # ArduSub's 1 m is below where it floated at boot: AP_Baro::calibrate sets depth 0 there
    assert np.all(np.abs(holding - (z_float + 1.0)) < 0.1), (holding.min(), holding.max())
    assert abs(pilot.depth_m - holding[-1]) < 0.1  # the firmware sees the depth we report
    assert physics.resends == 0 and flown == 30 * 400
    replay = JsonPhysics(vehicle, make_plant, setup.rate_hz, lead_frames=int(setup.pipeline))
    assert all(replay.answer(packet) == reply for packet, reply in exchanges)
    assert len({pwm for packet, _ in exchanges for pwm in packet.pwm_us[:6]}) > 50


@pytest.mark.timeout(120)
def test_sitl_command_serves_mavlink_and_logs_both_ways(ardusub_binary, tmp_path: Path):
    port = free_udp_port()
    log = tmp_path / "sitl.mcap"
    sitl = subprocess.Popen(
        [
            *(sys.executable, "-m", "uuv_hil", "sitl", "--ardusub", str(ardusub_binary)),
            *("--vehicle", str(VEHICLES / "bluerov2.toml"), "--speedup", "20"),
            *("--mavlink", f"udpin:127.0.0.1:{port}", "--duration", "20", "--log", str(log)),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    try:
        heartbeat = None
        deadline = time.monotonic() + 60
        while heartbeat is None and time.monotonic() < deadline and sitl.poll() is None:
            gcs.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS, no autopilot
            heartbeat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert heartbeat is not None and heartbeat.type == mavutil.mavlink.MAV_TYPE_SUBMARINE
        frame = None
        while frame is None and time.monotonic() < deadline and sitl.poll() is None:
            gcs.mav.param_request_read_send(1, 1, b"FRAME_CONFIG", -1)
            reply = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            frame = reply if reply is not None and reply.param_id == "FRAME_CONFIG" else None
        assert frame is not None and frame.param_value == 1  # the vehicle config's frame
        out, err = sitl.communicate(timeout=90)
    finally:
        sitl.kill()
        gcs.close()
    assert sitl.returncode == 0, err
    assert "stopped at t = 20.000 s" in out
    info = run_cli("log", "info", str(log)).stdout
    counts = dict(re.findall(r"^\s+(/\S+)\s+(\d+)", info, re.MULTILINE))
    # a state every 1/STATE_LOG_RATE_HZ of physics time, t = 0 and t = 20 s included
    assert int(counts["/vehicle/state"]) == 20 * STATE_LOG_RATE_HZ + 1
    assert int(counts["/mavlink/to_vehicle"]) > 0 and int(counts["/mavlink/from_vehicle"]) > 0
