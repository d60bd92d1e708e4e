"""A logging run survives its end: SIGKILL loses at most a second, SIGTERM and Ctrl-C finalise."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from uuv_hil.recording import Recorder
from uuv_hil.recording.logfile import is_finalised, read_info, recover
from uuv_hil.recording.synthetic import THESIS_VEHICLE
from uuv_hil.signals import SignalGuard

# The child logs one state per loop and prints "<sim time> <wall time>" after each.
CHILD = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    import numpy as np
    from firmware_stub.vehicle import load_vehicle
    from uuv_hil.model.plant import Plant
    from uuv_hil.recording import Recorder
    from uuv_hil.signals import SignalGuard

    path, sim_step_s = Path(sys.argv[1]), float(sys.argv[2])
    vehicle = load_vehicle(sys.argv[3])
    plant = Plant(vehicle, fidelity="thesis", dt_s=1e-3)
    plant.command_thrust(np.full(vehicle.n_thrusters, 5.0))
    guard = SignalGuard()
    with guard.raise_on_sigterm(), Recorder(
        path, scenario_name="child", metadata={}, attachments={}, vehicle=vehicle,
        signal_guard=guard,
    ) as recorder:
        while True:
            recorder.state(plant.state())
            print(plant.time_s, time.time(), flush=True)
            plant.advance(sim_step_s)
            time.sleep(0.01)
    """
)


def start_child(tmp_path: Path, sim_step_s: float) -> tuple[subprocess.Popen, Path]:
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    log = tmp_path / "child.mcap"
    child = subprocess.Popen(
        [sys.executable, str(script), str(log), str(sim_step_s), str(THESIS_VEHICLE)],
        stdout=subprocess.PIPE,
        text=True,
    )
    return child, log


def run_until(child: subprocess.Popen, wall_s: float) -> list[tuple[float, float]]:
    """The (sim time, wall time) lines the child printed during about wall_s of logging."""
    lines: list[tuple[float, float]] = []
    deadline = time.monotonic() + 30.0
    assert child.stdout is not None
    while time.monotonic() < deadline:
        line = child.stdout.readline()
        assert line, "the child stopped early"
        t, wall = map(float, line.split())
        lines.append((t, wall))
        if wall - lines[0][1] >= wall_s:
            return lines
    raise AssertionError("the child logged too slowly")


def finish(child: subprocess.Popen, sig: int, lines: list[tuple[float, float]]) -> int:
    child.send_signal(sig)
    out, _ = child.communicate(timeout=20)
    lines += [tuple(map(float, line.split())) for line in out.splitlines() if line.strip()]
    return child.returncode


@pytest.mark.parametrize(
    "sim_step_s",
    [0.01, 0.001],
    ids=["sim-as-fast-as-wall", "sim-10x-slower-than-wall"],
)
def test_sigkill_run_recovers_losing_at_most_one_second(tmp_path: Path, sim_step_s: float) -> None:
    child, log = start_child(tmp_path, sim_step_s)
    lines = run_until(child, 2.5)
    assert finish(child, signal.SIGKILL, lines) == -signal.SIGKILL
    assert not is_finalised(log)

    result = recover(log, tmp_path / "fixed.mcap")
    assert not result.was_finalised
    assert result.end_s is not None
    last_t, last_wall = lines[-1]
    kept_wall = max(wall for t, wall in lines if t <= result.end_s + 1e-9)
    assert last_t - result.end_s <= 1.0, "lost more than 1 s of simulation time"
    assert last_wall - kept_wall <= 1.0, "lost more than 1 s of wall time"
    info = read_info(tmp_path / "fixed.mcap")
    states = next(t.count for t in info.topics if t.topic == "/vehicle/state")
    assert states == sum(t <= result.end_s + 1e-9 for t, _ in lines)
    assert info.metadata["recovery"]["source"] == str(log)


@pytest.mark.parametrize(
    ("sig", "returncode"), [(signal.SIGTERM, 128 + signal.SIGTERM), (signal.SIGINT, None)]
)
def test_sigterm_and_ctrl_c_leave_a_finalised_log(
    tmp_path: Path, sig: int, returncode: int | None
) -> None:
    child, log = start_child(tmp_path, 0.01)
    lines = run_until(child, 1.0)
    code = finish(child, sig, lines)
    assert code != 0 if returncode is None else code == returncode
    assert is_finalised(log)
    info = read_info(log)
    states = next(t.count for t in info.topics if t.topic == "/vehicle/state")
    assert states == len(lines)
    assert info.end_s == pytest.approx(lines[-1][0])


@pytest.mark.parametrize(
    ("sig", "raised"), [(signal.SIGTERM, SystemExit), (signal.SIGINT, KeyboardInterrupt)]
)
def test_a_signal_during_a_write_waits_for_the_record_to_be_whole(
    tmp_path: Path, sig: int, raised: type[BaseException]
) -> None:
    guard = SignalGuard()
    recorder = Recorder(
        tmp_path / "x.mcap", scenario_name="x", metadata={}, attachments={}, signal_guard=guard
    )
    add_messages = recorder._writer.add_messages

    def signalled_mid_write(*records: object) -> None:
        os.kill(os.getpid(), sig)  # its handler runs before the record is written
        add_messages(*records)

    recorder._writer.add_messages = signalled_mid_write
    with pytest.raises(raised), guard.raise_on_sigterm():
        recorder.event(0.25, "info", "written whole")
        recorder.flush()  # records are held, then written to the MCAP writer together
    recorder.close()
    with (tmp_path / "x.mcap").open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        events = [
            m.message for _, c, _, m in reader.iter_decoded_messages() if c.topic == "/events"
        ]
    assert events == ["written whole"]


@pytest.mark.parametrize(
    ("sig", "raised"), [(signal.SIGTERM, SystemExit), (signal.SIGINT, KeyboardInterrupt)]
)
def test_a_signal_inside_compiled_code_leaves_as_the_signal(
    sig: int, raised: type[BaseException]
) -> None:
    """A numba kernel that was boxing its result when the handler raised returns a
    SystemError caused by the signal's exception (as force_terms_compiled did under a
    SIGTERM in tests/test_sitl_json.py); the guard's block ends with the signal's own."""
    guard = SignalGuard()

    def unpickle_interrupted() -> None:
        try:
            os.kill(os.getpid(), sig)
        except BaseException as exc:
            raise SystemError("_numba_unpickle returned a result with an exception set") from exc

    def kernel_interrupted() -> None:
        try:
            unpickle_interrupted()
        except SystemError as exc:
            raise SystemError("CPUDispatcher returned a result with an exception set") from exc

    for interrupted in (unpickle_interrupted, kernel_interrupted):  # wrapped once, twice
        with pytest.raises(raised) as caught, guard.raise_on_sigterm():
            interrupted()
        assert caught.value.__cause__ is None
        if raised is SystemExit:
            assert caught.value.code == 128 + sig
    with pytest.raises(SystemError), guard.raise_on_sigterm():
        raise SystemError("any other SystemError stays one")
