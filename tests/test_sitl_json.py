"""ArduPilot's JSON physics protocol against a fake firmware written here (any machine).

The fake builds its servo packets with its own struct layouts (ArduPilot
libraries/SITL/SIM_JSON.h: servo_packet_16 / servo_packet_32) and reads our replies the way
SIM_JSON.cpp does: between two newlines, vectors as `"key":[a,b,c]` with no spaces.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from firmware_stub.vehicle import load_vehicle
from tests.conftest import ROOT, VEHICLES, run_cli
from uuv_hil.cli import build_parser
from uuv_hil.commands.sitl import setup_from_args
from uuv_hil.model.current import CurrentModel
from uuv_hil.model.plant import Plant
from uuv_hil.recording.recorder import STATE_LOG_RATE_HZ
from uuv_hil.sitl.json_protocol import ProtocolError, ServoPacket, parse_servo_packet
from uuv_hil.sitl.physics import JsonPhysics
from uuv_hil.sitl.session import SitlError, SitlLoop, bind_json_port
from uuv_hil.transport.udp import free_udp_port

BLUEROV2 = load_vehicle(VEHICLES / "bluerov2.toml")
G = 9.80665
RATE_HZ = 400.0
FLOAT_DIGITS = 5e-9  # relative: nine significant digits


def packet16(count: int, pwm: list[int], rate: int = 1200) -> bytes:
    return struct.pack("<HHI16H", 18458, rate, count, *pwm)


def packet32(count: int, pwm: list[int], rate: int = 1200) -> bytes:
    return struct.pack("<HHI32H", 29569, rate, count, *pwm)


def read_reply(data: bytes) -> dict:
    """As SIM_JSON.cpp: one object between newlines, compact vectors."""
    assert data.startswith(b"\n{") and data.endswith(b"}\n"), data[:40]
    text = data.decode()
    assert " " not in text, "a space breaks ArduPilot's vector parser"
    for key in ("gyro", "accel_body", "position", "velocity", "quaternion"):
        assert re.search(rf'"{key}":\[[^\]]+\]', text), key
    return json.loads(text)


def physics(eta0=None, lead_frames: int = 0) -> JsonPhysics:
    return JsonPhysics(
        BLUEROV2, lambda dt: Plant(BLUEROV2, dt_s=dt, eta0=eta0), RATE_HZ, lead_frames=lead_frames
    )


NEUTRAL = [1500] * 16


def test_servo_packets_of_both_sizes_parse_and_junk_is_refused():
    pwm16 = list(range(1100, 1900, 50))
    p = parse_servo_packet(packet16(7, pwm16, rate=400))
    assert (p.frame_rate_hz, p.frame_count, p.pwm_us) == (400, 7, tuple(pwm16))
    pwm32 = list(range(1000, 2000, 31))[:32]
    p = parse_servo_packet(packet32(2**32 - 1, pwm32))
    assert (p.frame_count, p.pwm_us) == (2**32 - 1, tuple(pwm32))
    for junk in (b"", b"\x1a\x48", packet16(1, NEUTRAL)[:-2], packet32(1, [1500] * 32) + b"\0"):
        with pytest.raises(ProtocolError):
            parse_servo_packet(junk)
    with pytest.raises(ProtocolError, match="magic"):
        parse_servo_packet(struct.pack("<HHI16H", 1234, 400, 0, *NEUTRAL))


def test_reply_at_rest_is_compact_json_with_gravity_and_home_pose():
    sim = physics(eta0=np.array([1.0, -2.0, 3.0, 0.0, 0.0, np.pi / 2]))
    reply = read_reply(*sim.answer(ServoPacket(400, 0, tuple(NEUTRAL))))
    assert reply["timestamp"] == pytest.approx(1 / RATE_HZ, abs=1e-12)
    state = sim.plant.state()
    # Specific force: gravity up in body axes, plus the (tiny, buoyant) acceleration. The
    # firmware reads it as floats: nine significant digits (position and time: doubles).
    assert reply["imu"]["accel_body"] == pytest.approx(
        (state.nu_dot[:3] - [0, 0, G]).tolist(), rel=FLOAT_DIGITS, abs=1e-12
    )
    assert reply["imu"]["accel_body"][2] == pytest.approx(-G, abs=0.2)
    assert reply["position"] == pytest.approx(state.eta[:3].tolist(), abs=1e-12)
    assert reply["quaternion"] == pytest.approx(
        state.quaternion.tolist(), rel=FLOAT_DIGITS, abs=1e-12
    )
    # A pure 90 deg yaw: [cos 45, 0, 0, sin 45].
    assert reply["quaternion"][0] == pytest.approx(reply["quaternion"][3], abs=1e-3)


def test_velocity_is_ned_and_rates_are_body():
    nu0 = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    sim = JsonPhysics(
        BLUEROV2,
        lambda dt: Plant(BLUEROV2, dt_s=dt, eta0=np.array([0, 0, 5, 0, 0, np.pi / 2]), nu0=nu0),
        RATE_HZ,
    )
    reply = read_reply(*sim.answer(ServoPacket(400, 0, tuple(NEUTRAL))))
    north, east, _ = reply["velocity"]
    assert east == pytest.approx(sim.plant.state().nu[0], rel=0.02) and abs(north) < 0.05
    assert reply["imu"]["gyro"][2] == pytest.approx(sim.plant.state().nu[5], rel=FLOAT_DIGITS)


def test_pwm_drives_the_thrusters_in_ardupilot_motor_order_through_the_curve():
    sim = physics(eta0=np.array([0, 0, 5.0, 0, 0, 0]))
    pwm = list(NEUTRAL)
    pwm[4] = 1900  # motor 5: vertical right
    pwm[0] = 1300  # motor 1: front right
    pwm[8] = 1900  # channel 9: no thruster of the BlueROV2
    sim.answer(ServoPacket(400, 0, tuple(pwm)))
    thrust = sim.plant.state().thrust_commanded_n
    curve = BLUEROV2.thrust_curve
    assert thrust[4] == pytest.approx(float(curve.thrust(1900.0)))
    assert thrust[0] == pytest.approx(float(curve.thrust(1300.0))) and thrust[0] < 0
    assert np.all(thrust[[1, 2, 3, 5]] == 0.0)
    sim.answer(ServoPacket(400, 1, (0,) * 16))  # no pulse: the ESCs stop
    assert np.all(sim.plant.state().thrust_commanded_n == 0.0)


def test_downward_thrust_sinks_the_vehicle():
    sinking, resting = (
        physics(eta0=np.array([0, 0, 5.0, 0, 0, 0])),
        physics(eta0=np.array([0, 0, 5.0, 0, 0, 0])),
    )
    down = list(NEUTRAL)
    down[4] = down[5] = 1800
    for n in range(200):
        sinking.answer(ServoPacket(400, n, tuple(down)))
        resting.answer(ServoPacket(400, n, tuple(NEUTRAL)))
    assert sinking.plant.state().eta[2] > resting.plant.state().eta[2] + 0.05


def test_resend_repeats_the_reply_and_a_restart_starts_a_new_dive():
    sim = physics(eta0=np.array([0, 0, 5.0, 0, 0, 0]))
    down = list(NEUTRAL)
    down[4] = down[5] = 1800
    replies = [reply for n in range(100) for reply in sim.answer(ServoPacket(400, n, tuple(down)))]
    (again,) = sim.answer(ServoPacket(400, 99, tuple(down)))
    assert again == replies[-1] and sim.frames == 100 and sim.resends == 1
    stamps = [read_reply(r)["timestamp"] for r in replies]
    assert np.all(np.diff(stamps) > 0) and stamps[-1] == pytest.approx(100 / RATE_HZ)
    depth_before = sim.plant.state().eta[2]
    fresh = read_reply(*sim.answer(ServoPacket(400, 0, tuple(NEUTRAL))))
    assert sim.resets == 1 and fresh["timestamp"] == pytest.approx(1 / RATE_HZ)
    assert fresh["position"][2] == pytest.approx(5.0, abs=1e-4)
    assert depth_before > 5.0 + 1e-2


def test_pipelined_physics_is_exact_physics_one_frame_later():
    """lead_frames 1: the first frame is answered twice, and the replies are byte for byte
    those of exact physics fed each frame's PWM a frame late (PWM seeded, varying)."""
    rng = np.random.default_rng(11)
    pwms = [tuple(int(v) for v in rng.integers(1100, 1901, 16)) for _ in range(60)]
    pipelined, exact = (physics(np.array([0, 0, 5.0, 0, 0, 0]), lead) for lead in (1, 0))
    first = pipelined.answer(ServoPacket(400, 0, pwms[0]))
    stamps = [read_reply(reply)["timestamp"] for reply in first]
    assert stamps == pytest.approx([1 / RATE_HZ, 2 / RATE_HZ])
    got = first + [
        reply
        for n, pwm in enumerate(pwms[1:], 1)
        for reply in pipelined.answer(ServoPacket(400, n, pwm))
    ]
    late = [pwms[0], *pwms]  # frame n + 1 flies the PWM of packet n - 1
    want = [reply for n, pwm in enumerate(late) for reply in exact.answer(ServoPacket(400, n, pwm))]
    assert got == want and pipelined.frames == len(pwms) + 1
    (again,) = pipelined.answer(ServoPacket(400, len(pwms) - 1, pwms[-1]))  # a resend
    assert again == got[-1] and pipelined.resends == 1


def test_lead_frames_is_zero_or_one():
    with pytest.raises(ValueError, match="lead_frames"):
        physics(lead_frames=2)


class FakeFirmware:
    """The firmware's side over loopback UDP: send a servo packet, wait for the reply."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(5.0)
        self.sock.connect(("127.0.0.1", port))

    def exchange(self, packet: bytes) -> dict:
        return read_reply(self.exchange_raw(packet))

    def exchange_raw(self, packet: bytes) -> bytes:
        self.sock.send(packet)
        return self.sock.recv(4096)

    def close(self) -> None:
        self.sock.close()


@contextmanager
def serving(sim: JsonPhysics, frames: int) -> Iterator[tuple[SitlLoop, FakeFirmware]]:
    """A SitlLoop answering `frames` frames on a thread, and the fake firmware that drives
    it; leaving the block waits for the loop to finish (it must, within 10 s)."""
    sock = bind_json_port(free_udp_port())
    loop = SitlLoop(sim, sock, busy_wait_s=0.0)
    runner = threading.Thread(target=loop.run, args=(frames / RATE_HZ,))
    runner.start()
    fake = FakeFirmware(sock.getsockname()[1])
    try:
        yield loop, fake
        runner.join(timeout=10)
        assert not runner.is_alive()
    finally:
        fake.close()
        sock.close()


@pytest.mark.timeout(30)
def test_the_loop_answers_a_fake_firmware_over_udp_both_packet_sizes():
    sim = physics(eta0=np.array([0, 0, 5.0, 0, 0, 0]))
    frames = 60
    stamps = []
    with serving(sim, frames) as (loop, fake):
        for n in range(frames // 2):
            stamps.append(fake.exchange(packet16(n, NEUTRAL))["timestamp"])
        stamps.append(fake.exchange(packet16(frames // 2 - 1, NEUTRAL))["timestamp"])  # resend
        fake.sock.send(b"not a servo packet")  # dropped, counted
        for n in range(frames // 2, frames):
            stamps.append(fake.exchange(packet32(n, [1500] * 32))["timestamp"])
    assert np.all(np.diff(stamps) >= 0)
    assert stamps[frames // 2] == stamps[frames // 2 - 1]
    assert stamps[-1] == pytest.approx(frames / RATE_HZ)
    assert (sim.frames, sim.resends, loop.counts.bad_packets) == (frames, 1, 1)


@pytest.mark.timeout(30)
def test_pipelined_loop_has_each_reply_waiting_before_the_firmware_asks():
    """Over UDP: once a packet is answered, the reply to the next one is already on its way,
    so the firmware never waits on our physics."""
    sim = physics(np.array([0, 0, 5.0, 0, 0, 0]), lead_frames=1)
    frames = 40
    stamps = []
    with serving(sim, frames) as (_, fake):
        for n in range(frames - 1):
            fake.sock.send(packet16(n, NEUTRAL))
            if n == 0:
                stamps.append(read_reply(fake.sock.recv(4096))["timestamp"])
            # the reply for packet n + 1, before it is sent: within 2 s of wall time
            fake.sock.settimeout(2.0)
            stamps.append(read_reply(fake.sock.recv(4096))["timestamp"])
    assert stamps == pytest.approx([(n + 1) / RATE_HZ for n in range(frames)])


def test_a_firmware_that_goes_silent_is_one_error():
    sim = physics()
    sock = bind_json_port(free_udp_port())
    fake = FakeFirmware(sock.getsockname()[1])
    fake.sock.send(packet16(0, NEUTRAL))
    loop = SitlLoop(sim, sock, busy_wait_s=0.0, silence_timeout_s=0.3)
    try:
        with pytest.raises(SitlError, match="stopped sending servo packets"):
            loop.run(10.0)
    finally:
        fake.close()
        sock.close()
    assert sim.frames == 1


def test_a_busy_json_port_is_one_line_exit_2():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as squatter:
        squatter.bind(("127.0.0.1", 9002 + 10 * 37))
        result = run_cli(
            "sitl",
            "--vehicle",
            str(VEHICLES / "bluerov2.toml"),
            "--attach",
            "--instance",
            "37",
            "--no-log",
        )
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "9372" in lines[0] and "Traceback" not in result.stderr


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["--ardusub", "/no/such/ardusub"], "does not exist"),
        (["--vehicle", str(VEHICLES / "thesis_uuv.toml")], "frame_config: 0 is no ArduSub frame"),
        (["--home", "33,-118,0"], "--home"),
        (["--speedup", "0"], "--speedup"),
    ],
)
def test_bad_input_is_one_line_exit_2(args: list[str], problem: str, tmp_path: Path):
    fake = tmp_path / "ardusub"
    fake.write_text("#!/bin/sh\nexit 3\n")
    fake.chmod(0o755)
    argv = ["--vehicle", str(VEHICLES / "bluerov2.toml"), "--ardusub", str(fake), "--no-log"]
    result = run_cli("sitl", *argv, *args, timeout=30)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0] and "Traceback" not in result.stderr


def test_a_non_executable_binary_is_exit_2_and_a_dying_one_exit_1(tmp_path: Path):
    script = tmp_path / "ardusub"
    script.write_text("#!/bin/sh\necho 'SITL: out of cheese'\nexit 3\n")
    argv = ["sitl", "--vehicle", str(VEHICLES / "bluerov2.toml"), "--ardusub", str(script)]
    argv += ["--mavlink", f"udpin:127.0.0.1:{free_udp_port()}"]
    result = run_cli(*argv, "--no-log", timeout=30)
    assert result.returncode == 2 and "is not executable" in result.stderr
    script.chmod(0o755)
    log = tmp_path / "run.mcap"
    result = run_cli(*argv, "--log", str(log), timeout=30)
    assert result.returncode == 1, result.stderr
    assert "exited with status 3: SITL: out of cheese" in result.stderr
    assert "Traceback" not in result.stderr
    info = run_cli("log", "info", str(log))
    assert info.returncode == 0 and "/events" in info.stdout  # the log is whole


FAKE_FIRMWARE = """#!{python}
# A firmware stand-in: JSON servo packets to port 9002 + 10 I, one per reply; on SIGTERM it
# notes that it was stopped. FAKE_FRAMES > 0: it goes silent after that many frames.
import os, signal, socket, struct, sys, time
instance = int(sys.argv[sys.argv.index("-I") + 1])
marker = os.environ["FAKE_MARKER"]
frames = int(os.environ.get("FAKE_FRAMES", "0"))
def stop(signum, frame):
    open(marker, "a").write("stopped\\n")
    sys.exit(0)
signal.signal(signal.SIGTERM, stop)
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.settimeout(1.0)
n = 0
while not frames or n < frames:
    packet = struct.pack("<HHI16H", 18458, 400, n, *[1500] * 16)
    sock.sendto(packet, ("127.0.0.1", 9002 + 10 * instance))
    try:
        sock.recv(4096)
    except TimeoutError:
        continue
    n += 1
    if n == 400:
        open(marker, "a").write("flying\\n")
time.sleep(600)
"""


def _fake_firmware(tmp_path: Path) -> Path:
    path = tmp_path / "ardusub"
    path.write_text(FAKE_FIRMWARE.format(python=sys.executable))
    path.chmod(0o755)
    return path


def _sitl(tmp_path: Path, *args: str, **env: str) -> subprocess.Popen:
    """`uuv-hil sitl` on the fake firmware, logging to tmp_path/run.mcap."""
    argv = ["sitl", "--vehicle", str(VEHICLES / "bluerov2.toml")]
    argv += ["--ardusub", str(_fake_firmware(tmp_path)), "--log", str(tmp_path / "run.mcap")]
    argv += ["--mavlink", f"udpin:127.0.0.1:{free_udp_port()}", "--speedup", "1000", *args]
    return subprocess.Popen(
        [sys.executable, "-m", "uuv_hil", *argv],
        cwd=ROOT,
        env={**os.environ, "FAKE_MARKER": str(tmp_path / "marker"), **env},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _marker(tmp_path: Path) -> str:
    path = tmp_path / "marker"
    return path.read_text() if path.exists() else ""


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_ctrl_c_and_sigterm_stop_the_firmware_and_finalise_the_log(
    signum: int, code: int, tmp_path: Path
):
    sitl = _sitl(tmp_path)
    try:
        deadline = time.monotonic() + 40
        while "flying" not in _marker(tmp_path) and time.monotonic() < deadline:
            assert sitl.poll() is None, sitl.communicate()
            time.sleep(0.05)
        sitl.send_signal(signum)
        _, err = sitl.communicate(timeout=20)
    finally:
        sitl.kill()
    assert sitl.returncode == code, err
    assert "stopped" in _marker(tmp_path)  # the firmware got its SIGTERM
    assert "Traceback" not in err and "uuv-hil sitl: log" in err
    info = run_cli("log", "info", str(tmp_path / "run.mcap"))
    assert info.returncode == 0, info.stderr
    states = int(re.search(r"/vehicle/state\s+(\d+)", info.stdout)[1])
    assert states >= 400 // (RATE_HZ // STATE_LOG_RATE_HZ)  # 1 s of physics at least


@pytest.mark.timeout(60)
def test_a_firmware_that_stops_answering_is_one_line_exit_1(tmp_path: Path):
    sitl = _sitl(tmp_path, FAKE_FRAMES="500")
    try:
        _, err = sitl.communicate(timeout=50)
    finally:
        sitl.kill()
    assert sitl.returncode == 1, err
    errors = [line for line in err.splitlines() if "error" in line]
    assert errors == [
        "uuv-hil sitl: error: ArduSub SITL stopped sending servo packets for 10 s: (no output)"
    ]
    assert run_cli("log", "info", str(tmp_path / "run.mcap")).returncode == 0


def test_same_frames_in_same_states_out_over_udp():
    """Determinism of our side: two loops fed the same frames (PWM varying, seeded) give the
    same replies byte for byte, and a different ocean-current seed does not."""
    rng = np.random.default_rng(3)
    packets = [packet16(n, list(rng.integers(1100, 1901, 16))) for n in range(400)]

    def fly(seed: int) -> list[bytes]:
        sim = JsonPhysics(
            BLUEROV2,
            lambda dt: Plant(BLUEROV2, dt_s=dt, current=CurrentModel(sigma_m_s=0.05, seed=seed)),
            RATE_HZ,
        )
        with serving(sim, len(packets)) as (_, fake):
            return [fake.exchange_raw(p) for p in packets]

    first = fly(seed=1)
    assert fly(seed=1) == first
    assert fly(seed=2) != first


def test_the_imu_acceleration_is_the_snapshots_in_a_varying_current():
    """reply_for's nu_dot (the IMU's specific force) is state().nu_dot, current rate and all."""
    plant = Plant(BLUEROV2, dt_s=1e-3, current=CurrentModel(sigma_m_s=0.2, seed=4))
    plant.command_thrust(np.array([10.0, -5.0, 3.0, 0.0, 8.0, 8.0]))
    for _ in range(5):
        plant.advance(0.01)
        assert np.array_equal(plant.nu_dot(), plant.state().nu_dot)


def test_a_busy_mavlink_endpoint_is_one_line_exit_2(tmp_path: Path):
    """The firmware is not started when its MAVLink endpoint cannot be served."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as squatter:
        squatter.bind(("127.0.0.1", 0))
        port = squatter.getsockname()[1]
        argv = ["--vehicle", str(VEHICLES / "bluerov2.toml"), "--no-log"]
        argv += ["--ardusub", str(_fake_firmware(tmp_path)), "--mavlink", f"udpin:127.0.0.1:{port}"]
        result = run_cli("sitl", *argv, timeout=30)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{port}" in lines[0] and "already in use" in lines[0]
    assert not (tmp_path / "marker").exists()


def test_the_loop_is_pipelined_unless_told_no_pipeline():
    for flags, pipelined in (([], True), (["--no-pipeline"], False)):
        args = build_parser().parse_args(
            ["sitl", "--vehicle", str(VEHICLES / "bluerov2.toml"), "--attach", *flags]
        )
        assert setup_from_args(args, BLUEROV2).pipeline is pipelined
