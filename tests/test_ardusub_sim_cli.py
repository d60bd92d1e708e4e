"""`uuv-hil sim` as a user runs it: bad input, a pymavlink client, and MAVProxy from PyPI
(connect, `mode STABILIZE`, `arm throttle`, `rc 5 1700`) driving the vehicle forward.

These run the real-time loop, so they wait on the wall clock, but only ever for a
condition, with a bound; no assertion depends on how long something took.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import ROOT, run_cli
from tests.test_ardusub_support import CONFIGS, free_udp_port, servos

# MAVProxy comes with the test extra; its script sits beside this interpreter.
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["--vehicle", "no_such.toml"], "no_such.toml: file not found"),
        (["--vehicle", str(CONFIGS / "bluerov2.toml"), "--mavlink", "serial0"], "--mavlink"),
        (["--vehicle", str(CONFIGS / "bluerov2.toml"), "--duration", "-2"], "--duration"),
        (["--vehicle", str(CONFIGS / "bluerov2.toml"), "--seed", "x"], "--seed"),
        (["--vehicle", str(CONFIGS / "bluerov2.toml"), "--home", "91,0"], "--home"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, problem):
    result = run_cli("sim", *args, timeout=30)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0] and "Traceback" not in result.stderr


def start_sim(vehicle: str, *args: str) -> subprocess.Popen:
    """`uuv-hil sim --vehicle configs/vehicles/VEHICLE.toml ARGS --no-log` in the background
    (these tests read the MAVLink, not the log; the repository's logs/ stays clean)."""
    config = str(CONFIGS / f"{vehicle}.toml")
    return subprocess.Popen(
        [sys.executable, "-m", "uuv_hil", "sim", "--vehicle", config, *args, "--no-log"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_sim_serves_a_pymavlink_client_and_stops_after_duration():
    port = free_udp_port()
    sim = start_sim("bluerov2", "--mavlink", f"udpin:127.0.0.1:{port}", "--duration", "4")
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    try:
        beat = wait_for(client, lambda m: m.get_type() == "HEARTBEAT", poke=True)
        assert (beat.get_srcSystem(), beat.type, beat.custom_mode) == (1, 12, 19)
        out, err = sim.communicate(timeout=30)
    finally:
        client.close()
        if sim.poll() is None:
            sim.kill()
    assert sim.returncode == 0, err
    assert "stopped at t = 4.000 s" in out


def wait_for(conn, predicate, timeout_s: float = 30.0, poke: bool = False):
    """The first message satisfying predicate; poke = keep sending heartbeats (udpin peers)."""
    deadline = time.monotonic() + timeout_s
    next_poke = 0.0
    while time.monotonic() < deadline:
        if poke and time.monotonic() >= next_poke:
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0)
            next_poke = time.monotonic() + 0.5
        msg = conn.recv_match(blocking=True, timeout=0.1)
        if msg is not None and predicate(msg):
            return msg
    raise AssertionError("condition not met before the timeout")


class Output:
    """Lines a subprocess prints, collected by a thread."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip())

    def wait_for(self, text: str, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not any(text in line for line in self.lines):
            assert time.monotonic() < deadline, f"{text!r} never printed: {self.lines[-20:]}"
            time.sleep(0.05)


class Mavproxy:
    """MAVProxy (from the test extra) driven through its stdin, as a user types commands."""

    def __init__(self, master: str, cwd: Path) -> None:
        script = MAVPROXY if MAVPROXY.exists() else Path(shutil.which("mavproxy.py") or "")
        assert script.exists(), "install the test extra: pip install -e '.[test]'"
        self.process = subprocess.Popen(
            [sys.executable, str(script), f"--master={master}"],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.output = Output(self.process.stdout)

    def say(self, command: str) -> None:
        self.process.stdin.write(command + "\n")
        self.process.stdin.flush()


def stop(*processes: subprocess.Popen) -> None:
    """Terminate the processes; kill what has not exited 10 s later."""
    for process in processes:
        process.terminate()
    for process in processes:
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()


@pytest.mark.timeout(150)
def test_mavproxy_drives_the_vehicle_forward(tmp_path):
    gcs_port, companion_port = free_udp_port(), free_udp_port()
    sim = start_sim(
        "bluerov2_heavy",
        "--mavlink",
        f"udpout:127.0.0.1:{gcs_port}",
        "--mavlink",
        f"udpin:127.0.0.1:{companion_port}",
        "--position-estimate",
        "--duration",
        "120",
    )
    proxy = Mavproxy(f"udpin:127.0.0.1:{gcs_port}", tmp_path)
    # A second client, not the GCS, watches the vehicle on the companion endpoint.
    observer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{companion_port}", source_system=254)

    try:
        proxy.output.wait_for("online system 1", timeout_s=60)
        proxy.say("mode STABILIZE")
        wait_for(observer, lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 0, poke=True)
        proxy.say("arm throttle")
        wait_for(observer, lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & 128, poke=True)
        proxy.say("rc 5 1700")
        servo = wait_for(
            observer,
            lambda m: m.get_type() == "SERVO_OUTPUT_RAW" and m.servo3_raw > 1600,
            poke=True,
        )
        front, rear = servos(servo, 4)[:2], servos(servo, 4)[2:]
        assert all(p < 1400 for p in front) and all(p > 1600 for p in rear)
        moved = wait_for(
            observer, lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.x > 1.0, poke=True
        )
        assert moved.vx > 0.2 and abs(moved.y) < 0.5  # forward is north: it started facing 0
        proxy.output.wait_for("ARMED")
    finally:
        observer.close()
        stop(proxy.process, sim)
