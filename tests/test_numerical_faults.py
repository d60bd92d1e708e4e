"""A run whose state diverges stops with one line naming the simulated time and the state
component, exit code 1, and leaves a finalised MCAP log with the error as an event: under
`direct` and `mavlink-lockstep` in `uuv-hil run`, and in `uuv-hil sim`."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import ROOT, VEHICLES, run_cli
from tests.test_ardusub_support import free_udp_port
from uuv_hil.ardusub.vehicle import FORCE_ARM_MAGIC

DIVERGED = re.compile(
    r"simulation diverged at t = \d+\.\d+ s: state component (x|y|z|q\d|u|v|w|p|q|r) = "
)
# Thrust the 27 kg thesis vehicle cannot take at a 0.1 s step: it leaves every plausible
# range within a step or two.
DIVERGING_SCENARIO = """
name = "diverging"
vehicle = "{vehicle}"
fidelity = "full"
thrusters = "ideal"
duration_s = 10.0
dt_s = 0.1
control_rate_hz = 10.0
transport = "{transport}"

[controller]
kind = "open_loop"
thrust_n = [1e7, -1e7, 1e7, 0.0]
"""


def events(path: Path) -> list[str]:
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [m.message for _, c, _, m in reader.iter_decoded_messages() if c.topic == "/events"]


def assert_finalised_with_error(log: Path) -> list[str]:
    info = run_cli("log", "info", str(log))
    assert info.returncode == 0, info.stderr  # `log info` refuses unfinalised files
    texts = events(log)
    assert any(DIVERGED.search(text) for text in texts), texts
    return texts


@pytest.mark.timeout(60)
@pytest.mark.parametrize("transport", ["direct", "mavlink-lockstep"])
def test_run_that_diverges_stops_with_one_line_and_a_finalised_log(tmp_path, transport):
    scenario = tmp_path / "diverging.toml"
    vehicle = VEHICLES / "thesis_uuv.toml"
    scenario.write_text(DIVERGING_SCENARIO.format(vehicle=vehicle, transport=transport))
    log = tmp_path / "run.mcap"
    result = run_cli("run", str(scenario), "--log", str(log))
    assert result.returncode == 1
    (line,) = result.stderr.strip().splitlines()
    assert DIVERGED.search(line) and str(scenario) in line and "reduce dt_s" in line
    assert "Traceback" not in result.stderr
    assert_finalised_with_error(log)
    assert "result:     FAILED" in run_cli("log", "info", str(log)).stdout


@pytest.mark.timeout(60)
def test_sim_that_diverges_stops_with_one_line_and_a_finalised_log(tmp_path):
    """A vehicle file with absurd thrusters, full HIL_ACTUATOR_CONTROLS, the largest --dt."""
    vehicle = tmp_path / "absurd.toml"
    text = (VEHICLES / "thesis_uuv.toml").read_text()
    vehicle.write_text(text.replace("max_forward_n = 51.48", "max_forward_n = 1e12"))
    log, port = tmp_path / "sim.mcap", free_udp_port()
    sim = subprocess.Popen(
        [sys.executable, "-m", "uuv_hil", "sim", "--vehicle", str(vehicle), "--dt", "0.05",
         "--mavlink", f"udpin:127.0.0.1:{port}", "--duration", "30", "--log", str(log)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    try:
        deadline = time.monotonic() + 30
        while sim.poll() is None and time.monotonic() < deadline:
            client.mav.heartbeat_send(6, 8, 0, 0, 4)
            client.mav.command_long_send(
                1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, FORCE_ARM_MAGIC, 0, 0, 0, 0, 0
            )
            client.mav.hil_actuator_controls_send(0, [1.0] * 16, 128, 0)
            time.sleep(0.05)
        _, stderr = sim.communicate(timeout=30)
    finally:
        client.close()
        if sim.poll() is None:
            sim.kill()
    assert sim.returncode == 1, stderr
    errors = [line for line in stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and DIVERGED.search(errors[0]) and "reduce --dt" in errors[0]
    assert "Traceback" not in stderr
    texts = assert_finalised_with_error(log)
    assert any(re.search(r"MAVLink: \d+ frames in, \d+ bad", text) for text in texts)
