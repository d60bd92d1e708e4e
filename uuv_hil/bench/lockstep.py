"""Lockstep speed over loopback UDP, and the floor bare pymavlink sets for the same frames.

`lockstep_ticks_per_s`: `uuv-hil run BENCH --controller external` (MCAP log on, default
telemetry, 50 Hz control, 1 kHz full-model physics) against `python -m firmware_stub
--lockstep` in another process, both with their default `--busy-wait-us` (they poll for
the other's frames before they sleep). The rate is read from the log itself: the wall-clock
publish times of the /vehicle/state records, so process start-up and the connect
handshake do not count, and the figure is what the user's command achieves.

`lockstep_light_controller_ticks_per_s`: the same run against examples/lockstep_controller.py,
a plain pymavlink controller whose per-tick work is about the floor's and which sleeps in
pymavlink's blocking receive.

`pymavlink_floor_ticks_per_s`: two processes that do nothing but the tick's traffic with
pymavlink's own connection objects (mavutil): the simulator side sends LOCAL_POSITION_NED
and HIL_STATE_QUATERNION (a HEARTBEAT once per simulated second) and waits for the
HIL_ACTUATOR_CONTROLS echoing its time_usec, the controller side answers each tick; both
sleep in pymavlink's blocking receive. It runs as many ticks as a lockstep run times, so
both are exposed to the machine's other jobs for a like stretch.

`pymavlink_polling_floor_ticks_per_s`: the same two processes waiting as the lockstep's two
ends do, polling for up to DEFAULT_BUSY_WAIT_US before they sleep
(`firmware_stub.link.busy_wait`); `lockstep_vs_polling_floor` is the like-for-like ratio
(same wait strategy on both sides), `lockstep_vs_floor` the one against bare pymavlink as a
user would write it (docs/performance.md says what moves each).
"""

from __future__ import annotations

import multiprocessing
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from functools import partial
from pathlib import Path

from mcap.reader import make_reader
from pymavlink import mavutil

from firmware_stub.link import DEFAULT_BUSY_WAIT_US, busy_wait
from uuv_hil.bench.registry import Figures, best_in_turns, measurement, target
from uuv_hil.recording.schemas import TOPIC_STATE
from uuv_hil.transport.udp import free_udp_port

ROOT = Path(__file__).resolve().parents[2]
CONTROL_RATE_HZ = 50.0
CONTROLS = [0.1, -0.1, 0.2, 0.2] + [0.0] * 12
FLOOR_START_S = 30.0  # to spawn the floor's controller process
FLOOR_LIFETIME_S = 900.0  # it stops by itself after this, whatever happens

# Hold 0.5 m depth with the PD, full model, realistic thrusters, as a HIL CI job would.
SCENARIO = """
name = "bench_lockstep"
description = "lockstep benchmark: PD depth hold, 50 Hz control, 1 kHz physics"
vehicle = "{vehicle}"
fidelity = "full"
duration_s = {duration_s}
dt_s = 1e-3
control_rate_hz = {rate_hz}
transport = "mavlink-lockstep"

[controller]
kind = "pd"
k1 = 9.0
k2 = 6.0
reference_eta = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
"""


def _state_publish_span(log: Path) -> tuple[int, float]:
    """Ticks from the second to the last /vehicle/state record, and the wall time between.

    The first tick is left out: its plant step loads the compiled kernel (about 0.7 s), a
    once-per-process cost, not a per-tick one.
    """
    with log.open("rb") as stream:
        times = [
            message.publish_time
            for _, _, message in make_reader(stream).iter_messages(topics=[TOPIC_STATE])
        ]
    return len(times) - 2, (times[-1] - times[1]) * 1e-9


def firmware_stub_command(connection: str) -> list[str]:
    """The Pi controller in lockstep mode, holding the scenario's depth."""
    return [
        *(sys.executable, "-m", "firmware_stub", "--connect", connection, "--lockstep"),
        *("--setpoint", "z=0.5", "--rate", f"{CONTROL_RATE_HZ:g}"),
    ]


def light_controller_command(connection: str) -> list[str]:
    """The docs' 20-line pymavlink lockstep controller."""
    return [sys.executable, str(ROOT / "examples" / "lockstep_controller.py"), connection]


def lockstep_run(
    duration_s: float, workdir: Path, controller_command: Callable[[str], list[str]]
) -> tuple[int, float]:
    """Run the two-process lockstep benchmark; (ticks, wall seconds) of its ticking part."""
    scenario = workdir / "bench_lockstep.toml"
    scenario.write_text(
        SCENARIO.format(
            vehicle=ROOT / "configs" / "vehicles" / "thesis_uuv.toml",
            duration_s=duration_s,
            rate_hz=CONTROL_RATE_HZ,
        )
    )
    log = workdir / "bench_lockstep.mcap"
    port = free_udp_port()
    sim = subprocess.Popen(
        [
            *(sys.executable, "-m", "uuv_hil", "run", str(scenario), "--controller", "external"),
            *("--mavlink", f"udpin:127.0.0.1:{port}", "--log", str(log)),
        ],
        stdout=subprocess.DEVNULL,
    )
    controller = subprocess.Popen(
        controller_command(f"udpout:127.0.0.1:{port}"),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
    )
    try:
        sim.wait(timeout=60 + 10 * duration_s)
    finally:
        controller.terminate()
        controller.wait(timeout=10)
        sim.kill()
        sim.wait()
    if sim.returncode not in (0, 1):  # 1: a check failed, the timing still stands
        raise RuntimeError(f"uuv-hil run exited {sim.returncode} in the lockstep benchmark")
    return _state_publish_span(log)


def _receive(
    link: mavutil.mavfile, types: str | list[str], timeout_s: float, busy_wait_s: float
) -> mavutil.mavlink.MAVLink_message | None:
    """pymavlink's blocking receive, after polling for up to busy_wait_s (0: sleep at once)."""
    if busy_wait_s > 0:
        msg = busy_wait(lambda: link.recv_match(type=types, blocking=False), busy_wait_s)
        if msg is not None:
            return msg
    return link.recv_match(type=types, blocking=True, timeout=timeout_s)


def _floor_controller(port: int, busy_wait_s: float) -> None:
    """The floor's controller process: answer every HIL_STATE_QUATERNION until told to stop
    (a HEARTBEAT with custom_mode 0), or FLOOR_LIFETIME_S have passed."""
    link = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    link.mav.heartbeat_send(
        mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
    )
    deadline = time.monotonic() + FLOOR_LIFETIME_S
    while time.monotonic() < deadline:
        msg = _receive(link, ["HEARTBEAT", "HIL_STATE_QUATERNION"], 1.0, busy_wait_s)
        if msg is None:
            continue
        if msg.get_type() == "HEARTBEAT" and msg.custom_mode == 0:
            return
        if msg.get_type() == "HIL_STATE_QUATERNION":
            link.mav.hil_actuator_controls_send(msg.time_usec, CONTROLS, 128, 1)


class PymavlinkFloor(AbstractContextManager["PymavlinkFloor"]):
    """Both ends of the bare pymavlink ping-pong: this process plays the simulator, a
    spawned one the controller, kept between `run`s so each run times only the ticks. Both
    poll for busy_wait_s before they sleep (0: pymavlink's blocking receive alone)."""

    def __init__(self, busy_wait_s: float = 0.0) -> None:
        self.busy_wait_s = busy_wait_s
        port = free_udp_port()
        self.sim = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=1, source_component=1
        )
        self.controller = multiprocessing.get_context("spawn").Process(
            target=_floor_controller, args=(port, busy_wait_s)
        )
        self.controller.start()
        if self.sim.recv_match(type="HEARTBEAT", blocking=True, timeout=FLOOR_START_S) is None:
            self.__exit__()
            raise RuntimeError("pymavlink floor: the controller process did not start")

    def run(self, ticks: int) -> float:
        """Ticks per second over `ticks` exchanges of the lockstep tick's messages."""
        sim = self.sim
        start = time.perf_counter()
        for tick in range(ticks):
            time_usec = round(tick * 1e6 / CONTROL_RATE_HZ)
            if tick % round(CONTROL_RATE_HZ) == 0:
                sim.mav.heartbeat_send(12, 3, 209, 19, 4)
            sim.mav.local_position_ned_send(time_usec // 1000, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
            sim.mav.hil_state_quaternion_send(
                time_usec, [1.0, 0.0, 0.0, 0.0], *(0.0, 0.0, 0.0), *(369914000, 353308000, -500),
                *(0,) * 8,
            )  # fmt: skip
            while True:
                answer = _receive(sim, "HIL_ACTUATOR_CONTROLS", 5.0, self.busy_wait_s)
                if answer is None:
                    raise RuntimeError(f"pymavlink floor: no answer for tick {tick}")
                if answer.time_usec == time_usec:
                    break
        return ticks / (time.perf_counter() - start)

    def __exit__(self, *exc: object) -> None:
        self.sim.mav.heartbeat_send(12, 3, 81, 0, 4)  # custom_mode 0: stop
        self.controller.join(timeout=10)
        if self.controller.is_alive():
            self.controller.kill()
        self.sim.close()


@measurement("lockstep")
def lockstep(quick: bool) -> Figures:
    """Two-process lockstep over loopback UDP (uuv-hil run + firmware_stub) vs pymavlink.

    Each of the four is the best of `best_in_turns`' rounds.
    """
    duration_s = 20.0 if quick else 120.0
    floor_ticks = round(duration_s * CONTROL_RATE_HZ)
    with (
        PymavlinkFloor() as pymavlink,
        PymavlinkFloor(DEFAULT_BUSY_WAIT_US * 1e-6) as polling,
        tempfile.TemporaryDirectory(prefix="uuv-hil-") as tmp,
    ):

        def ticks_per_s(controller_command: Callable[[str], list[str]]) -> float:
            ticks, wall_s = lockstep_run(duration_s, Path(tmp), controller_command)
            return ticks / wall_s

        best = best_in_turns(
            {
                "floor": partial(pymavlink.run, floor_ticks),
                "polling_floor": partial(polling.run, floor_ticks),
                "rate": partial(ticks_per_s, firmware_stub_command),
                "light": partial(ticks_per_s, light_controller_command),
            }
        )
    floor, polling_floor = best["floor"], best["polling_floor"]
    rate, light = best["rate"], best["light"]
    return {
        "lockstep_ticks_per_s": rate,
        "lockstep_realtime_factor": rate / CONTROL_RATE_HZ,
        "pymavlink_floor_ticks_per_s": floor,
        "lockstep_vs_floor": rate / floor,
        "pymavlink_polling_floor_ticks_per_s": polling_floor,
        "lockstep_vs_polling_floor": rate / polling_floor,
        "lockstep_light_controller_ticks_per_s": light,
        "lockstep_light_vs_floor": light / floor,
    }


target("lockstep_vs_floor", ">=", 0.68, "lockstep at least 0.68x the bare pymavlink floor")
