"""Logging benchmarks: the Recorder's write rate, and converting a 10-minute log to .rrd.

`mcap_write_msgs_per_s`: a lockstep tick's records (the state, the controller sample and
three MAVLink frames) of pre-computed states, timed around the Recorder calls only.
`replay_10min_log_s`: `uuv-hil replay`'s conversion (read the MCAP, send it to a .rrd) of
the synthetic 10-minute run logged at 50 Hz, without interpreter start-up. With quick the
log is 2 minutes and the time is scaled by 5: the conversion is linear in the states.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.vehicle import load_vehicle
from uuv_hil.bench.registry import Figures, measurement, target
from uuv_hil.hil.lockstep import state_messages
from uuv_hil.model.plant import Motion, Plant
from uuv_hil.recording.recorder import Recorder
from uuv_hil.recording.synthetic import THESIS_VEHICLE, write_synthetic_run

REPLAY_LOG_S = 600.0
LOG_RATE_HZ = 50.0


def write_rate(n_ticks: int, workdir: Path) -> float:
    """Messages per second the Recorder writes for n_ticks lockstep-like ticks."""
    vehicle = load_vehicle(THESIS_VEHICLE)
    plant = Plant(vehicle, fidelity="full", dt_s=1e-3)
    plant.command_thrust([10.0, 10.0, 30.0, 30.0])
    encoder = mavlink.MAVLink(None, 1, 1)
    ticks = []
    for _ in range(n_ticks):
        state = plant.state()
        motion = Motion.of(state)
        frames = [m.pack(encoder) for m in state_messages(motion, round(state.time_s * 1e6))]
        ticks.append((state, vehicle.thrust_curve.pwm(state.thrust_commanded_n), frames))
        plant.advance(1.0 / LOG_RATE_HZ)
    reference = ticks[0][0].eta
    with Recorder(
        workdir / "write_rate.mcap", scenario_name="bench_write", metadata={}, attachments={}
    ) as recorder:
        first = recorder.message_count
        start = time.perf_counter()
        for state, pwm, frames in ticks:
            recorder.state(state, pwm)
            recorder.controller(state.time_s, reference, state.eta - reference, state.forces.thrust)
            for frame in frames:
                recorder.mavlink(state.time_s, "from_vehicle", frame)
            recorder.mavlink(state.time_s, "to_vehicle", frames[-1])
        elapsed = time.perf_counter() - start
        return (recorder.message_count - first) / elapsed


def replay_time(log_s: float, workdir: Path) -> float:
    """Seconds to convert a synthetic log_s-second, 50 Hz run log to .rrd."""
    from uuv_hil.replay.rerun_views import replay  # rerun: ~0.5 s to import, for every command

    log = workdir / "synthetic.mcap"
    write_synthetic_run(log, duration_s=log_s, rate_hz=LOG_RATE_HZ)
    start = time.perf_counter()
    replay(log, rrd=workdir / "synthetic.rrd")
    return time.perf_counter() - start


@measurement("mcap")
def mcap(quick: bool) -> Figures:
    """Recorder write rate and the .rrd conversion time of a 10-minute 50 Hz log."""
    log_s = REPLAY_LOG_S / 5 if quick else REPLAY_LOG_S
    with tempfile.TemporaryDirectory(prefix="uuv-hil-bench-") as workdir:
        rate = write_rate(1_000 if quick else 5_000, Path(workdir))
        replay_s = replay_time(log_s, Path(workdir)) * REPLAY_LOG_S / log_s
    return {"mcap_write_msgs_per_s": rate, "replay_10min_log_s": replay_s}


target("replay_10min_log_s", "<=", 2.0, "a 10-minute 50 Hz log converts to .rrd in 2 s")
