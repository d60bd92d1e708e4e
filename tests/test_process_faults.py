"""Process faults with real processes on 127.0.0.1 UDP: the controller killed, the simulator
killed (and back), SIGKILL and the log, Ctrl-C and SIGTERM and the log.

Waits are bounded; timing assertions hold each measured figure to its spec value plus a
generous margin (FS_PILOT_TIMEOUT 3 s, detection 3 s, 1 s of log), and the figures are
printed (`pytest -s`) for docs/security.md.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink picks its wire protocol

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import ROOT, THESIS_SCENARIOS, VEHICLES
from tests.test_ardusub_support import free_udp_port
from uuv_hil.recording.logfile import is_finalised, open_log, read_info

FS_PILOT_TIMEOUT_S = 3.0  # ArduSub's default, the simulator's too
DETECTION_SPEC_S = 3.0
LOG_LOSS_SPEC_S = 1.0
MARGIN_S = 0.5
PASSPHRASE = "process-fault-test"


class Output:
    """A process's output lines with the wall time each was read (a reader thread)."""

    def __init__(self, stream) -> None:
        self.lines: list[tuple[float, str]] = []
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append((time.monotonic(), line.rstrip()))

    def wait_for(self, text: str, timeout_s: float, after: int = 0) -> tuple[float, int]:
        """(read time, index) of the first line from index `after` on that contains text."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for i, (t, line) in enumerate(self.lines[after:], start=after):
                if text in line:
                    return t, i
            time.sleep(0.01)
        raise AssertionError(f"no {text!r} within {timeout_s} s; got {self.lines[-5:]}")


def start(*args: str) -> tuple[subprocess.Popen, Output]:
    proc = subprocess.Popen(
        [sys.executable, *args], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    return proc, Output(proc.stdout)


def sim(port: int, *args: str) -> tuple[subprocess.Popen, Output]:
    """`uuv-hil sim` with the thesis vehicle (a position estimate, for the PD) on `port`."""
    vehicle = str(VEHICLES / "thesis_uuv.toml")
    return start("-m", "uuv_hil", "sim", "--vehicle", vehicle, "--position-estimate",
                 "--mavlink", f"udpin:127.0.0.1:{port}", *args)  # fmt: skip


def controller(port: int, *args: str) -> tuple[subprocess.Popen, Output]:
    vehicle = str(VEHICLES / "thesis_uuv.toml")
    return start("-m", "firmware_stub", "--connect", f"udpout:127.0.0.1:{port}",
                 "--vehicle", vehicle, "--setpoint", "x=0,y=0,z=0.5", *args)  # fmt: skip


def stop(*procs: subprocess.Popen) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


class Observer:
    """A second ground station (sysid 254) on its own endpoint; heartbeats keep it served."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254)
        self._next_beat = 0.0

    def recv(self, timeout_s: float = 0.1) -> mavlink.MAVLink_message | None:
        if time.monotonic() >= self._next_beat:
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0)
            self._next_beat = time.monotonic() + 0.5
        msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        return None if msg is None or msg.get_type() == "BAD_DATA" else msg

    def wait_for(self, predicate, timeout_s: float) -> tuple[float, mavlink.MAVLink_message]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.recv()
            if msg is not None and predicate(msg):
                return time.monotonic(), msg
        raise AssertionError(f"condition not met within {timeout_s} s")


def first_times(observer: Observer, until_s: float) -> dict[str, float]:
    """When the observer first saw: all thrusters at 1500 us, the failsafe's STATUSTEXTs,
    a disarmed HEARTBEAT (wall clock); stops once it has seen them all."""
    seen: dict[str, float] = {}
    while time.monotonic() < until_s and len(seen) < 4:
        msg = observer.recv()
        kind = msg.get_type() if msg is not None else ""
        if kind == "SERVO_OUTPUT_RAW" and set(servos(msg)) == {1500}:
            seen.setdefault("neutral", time.monotonic())
        elif kind == "STATUSTEXT" and msg.text in ("Lost manual control", "Disarming motors"):
            seen.setdefault(msg.text, time.monotonic())
        elif kind == "HEARTBEAT" and not armed(msg):
            seen.setdefault("disarmed", time.monotonic())
    return seen


def servos(msg: mavlink.MAVLink_message) -> list[int]:
    return [getattr(msg, f"servo{i}_raw") for i in range(1, 5)]


def armed(msg: mavlink.MAVLink_message) -> bool:
    return msg.get_type() == "HEARTBEAT" and bool(msg.base_mode & 128)


@pytest.mark.timeout(120)
def test_controller_killed_simulator_neutralises_and_disarms_within_fs_pilot_timeout(tmp_path):
    control_port, watch_port = free_udp_port(), free_udp_port()
    log = tmp_path / "sim.mcap"
    simulator, _ = sim(control_port, "--mavlink", f"udpin:127.0.0.1:{watch_port}",
                       "--log", str(log))  # fmt: skip
    pilot, pilot_out = controller(control_port)
    observer = Observer(watch_port)
    try:
        pilot_out.wait_for("armed thesis_uuv", timeout_s=60)
        observer.wait_for(
            lambda m: m.get_type() == "SERVO_OUTPUT_RAW" and set(servos(m)) != {1500}, 10
        )
        pilot.send_signal(signal.SIGKILL)
        killed_s = time.monotonic()
        seen = first_times(observer, killed_s + 10.0)
        simulator.send_signal(signal.SIGINT)
        simulator.wait(timeout=20)
    finally:
        observer.conn.close()
        stop(pilot, simulator)
    print(
        "\ncontroller SIGKILL -> " + ", ".join(f"{k} {t - killed_s:.2f} s" for k, t in seen.items())
    )
    assert seen.keys() == {"neutral", "Lost manual control", "Disarming motors", "disarmed"}
    assert seen["neutral"] - killed_s <= FS_PILOT_TIMEOUT_S + MARGIN_S
    for what in ("Lost manual control", "Disarming motors"):
        assert FS_PILOT_TIMEOUT_S - 1.0 <= seen[what] - killed_s <= FS_PILOT_TIMEOUT_S + MARGIN_S
    assert seen["disarmed"] - killed_s <= FS_PILOT_TIMEOUT_S + 1.0 + MARGIN_S  # 1 Hz HEARTBEAT
    with open_log(log) as reader:
        events = [(m.name, m.message) for _, c, _, m in reader.iter_decoded_messages()
                  if c.topic == "/events"]  # fmt: skip
    assert ("STATUSTEXT 1/1 from_vehicle", "Lost manual control") in events, events
    assert ("STATUSTEXT 1/1 from_vehicle", "Disarming motors") in events


@pytest.mark.timeout(180)
def test_simulator_killed_controller_stops_then_rearms_and_the_log_recovers(tmp_path):
    key = tmp_path / "lab.key"
    key.write_text(PASSPHRASE + "\n")
    os.chmod(key, 0o600)
    control_port, watch_port = free_udp_port(), free_udp_port()
    killed_log, fixed_log = tmp_path / "killed.mcap", tmp_path / "fixed.mcap"
    signed = ("--signing-key", str(key))
    first, _ = sim(control_port, "--mavlink", f"udpin:127.0.0.1:{watch_port}",
                   "--log", str(killed_log), *signed)  # fmt: skip
    pilot, pilot_out = controller(control_port, *signed)
    observer = Observer(watch_port)
    second = None
    try:
        _, armed_line = pilot_out.wait_for("armed thesis_uuv", timeout_s=60)
        # Fly a while (the log closes a chunk at least every 0.5 s of wall time).
        last_boot_ms = 0
        flown_until = time.monotonic() + 3.0
        while time.monotonic() < flown_until:
            msg = observer.recv()
            if msg is not None and hasattr(msg, "time_boot_ms"):
                last_boot_ms = max(last_boot_ms, msg.time_boot_ms)
        first.send_signal(signal.SIGKILL)
        killed_s = time.monotonic()
        first.wait(timeout=10)
        # Take the simulator's port to see what the controller still sends.
        watch = mavutil.mavlink_connection(f"udpin:127.0.0.1:{control_port}")
        lost_s, lost_line = pilot_out.wait_for("vehicle lost", timeout_s=10)
        sent_after_loss = []
        until = lost_s + 2.0
        while time.monotonic() < until:
            msg = watch.recv_match(blocking=True, timeout=0.1)
            if msg is not None and time.monotonic() > lost_s + 0.3:
                sent_after_loss.append(msg.get_type())
        watch.close()
        second, _ = sim(control_port, "--no-log", *signed)
        restarted_s = time.monotonic()
        rearmed_s, _ = pilot_out.wait_for("armed thesis_uuv", timeout_s=60, after=lost_line)
        pilot.send_signal(signal.SIGTERM)
        pilot.wait(timeout=20)
    finally:
        observer.conn.close()
        stop(*(p for p in (first, second, pilot) if p is not None))
    print(f"\nsimulator SIGKILL -> controller 'vehicle lost' {lost_s - killed_s:.2f} s; "
          f"simulator restarted -> re-armed {rearmed_s - restarted_s:.2f} s")  # fmt: skip
    assert lost_s - killed_s <= DETECTION_SPEC_S + MARGIN_S
    assert "HEARTBEAT" in sent_after_loss and "HIL_ACTUATOR_CONTROLS" not in sent_after_loss
    assert rearmed_s - restarted_s <= 30.0  # the new simulator compiles its plant first
    assert pilot.returncode == 0
    assert any("neutral, disarmed" in line for _, line in pilot_out.lines)
    assert armed_line < lost_line

    recover = subprocess.run(
        [sys.executable, "-m", "uuv_hil", "log", "recover", str(killed_log), str(fixed_log)],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert recover.returncode == 0, recover.stderr
    with open_log(fixed_log) as reader:
        logged = [m.time_s for _, c, _, m in reader.iter_decoded_messages()
                  if c.topic == "/vehicle/state"]  # fmt: skip
    lost_log_s = last_boot_ms / 1000 - max(logged)
    print(f"SIGKILL log: last state logged at {max(logged):.2f} s, telemetry seen to "
          f"{last_boot_ms / 1000:.2f} s: {lost_log_s:.2f} s lost")  # fmt: skip
    assert lost_log_s <= LOG_LOSS_SPEC_S


def run_scenario_waiting(port: int, log: Path) -> tuple[subprocess.Popen, Output]:
    """`uuv-hil run` waiting for an external controller that never comes."""
    scenario = str(THESIS_SCENARIOS / "pd_thrusters_case1.toml")
    return start("-m", "uuv_hil", "run", scenario, "--controller", "external",
                 "--mavlink", f"udpin:127.0.0.1:{port}", "--connect-timeout", "60",
                 "--log", str(log))  # fmt: skip


@pytest.mark.timeout(90)
@pytest.mark.parametrize("command", ["sim", "run"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_and_sigterm_leave_a_finalised_log(tmp_path, command, signum):
    log = tmp_path / f"{command}.mcap"
    if command == "sim":
        proc, out = sim(free_udp_port(), "--log", str(log))
        out.wait_for("Ctrl-C stops", timeout_s=60)
        time.sleep(1.5)  # running, writing state and telemetry
    else:
        proc, out = run_scenario_waiting(free_udp_port(), log)
        deadline = time.monotonic() + 60
        while not log.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)  # waiting for the controller, inside the lockstep connect
    proc.send_signal(signum)
    try:
        code = proc.wait(timeout=30)
    finally:
        stop(proc)
    assert code == (130 if signum == signal.SIGINT else 143), out.lines
    assert is_finalised(log)
    info = read_info(log)
    assert info.message_count > 0
