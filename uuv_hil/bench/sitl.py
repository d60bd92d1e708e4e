"""The real ArduSub firmware in the loop: how fast the JSON lockstep runs, and against what.

`sitl_json_realtime_factor`: `uuv-hil sitl` (MCAP log on, 400 Hz frames, `SPEEDUP`) with
the BlueROV2 model; `sitl_builtin_realtime_factor`: the same binary at the same speedup
and SIM_RATE_HZ on its own built-in submarine model (`--model vectored`), the firmware's
cost alone. Both are read the same way, from the firmware's MAVLink: simulated time
(ATTITUDE.time_boot_ms) over wall time, from `WARM_UP_S` of simulated time to the end,
so process start-up does not count; each is the best of ROUNDS runs taken in turns.
`sitl_json_to_builtin_ratio` is their quotient.

The binary: --ardusub's lookup ($UUV_HIL_ARDUSUB), else the copy beside a development
checkout (`DEVELOPMENT_ARDUSUB`, which tests/conftest.py uses too); without one the
measurement says so and gives no figures.
"""

from __future__ import annotations

import socket
import struct
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from uuv_hil.bench.lockstep import ROOT
from uuv_hil.bench.registry import Figures, best_in_turns, measurement, target
from uuv_hil.recording.mavlink_frames import split_frames
from uuv_hil.sitl.firmware import (
    ArduSubProcess,
    FirmwareError,
    FirmwareOptions,
    defaults_beside,
    find_ardusub,
)
from uuv_hil.transport.udp import free_udp_port

# Benchmarks and tests alone may use the binary that sits beside a development checkout.
DEVELOPMENT_ARDUSUB = ROOT.parent / "shared" / "ardupilot" / "ardusub"
SPEEDUP = 100.0
RATE_HZ = 400
WARM_UP_S = 3.0  # simulated seconds before the clock starts
START_TIMEOUT_S = 60.0
MSGID_ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
_TIME_BOOT_MS = struct.Struct("<I")  # ATTITUDE's first field


def simulated_rate(port: int, duration_s: float, running: subprocess.Popen | None) -> float:
    """Simulated over wall seconds, from the ATTITUDE time stamps arriving on udpin:port
    between WARM_UP_S and duration_s of simulated time.

    The listener reads only frame headers and ATTITUDE's time_boot_ms (no pymavlink
    decode of every message): a full parser at 20x real time would take a good part of a
    core from the two processes being timed.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(1.0)
    first: tuple[float, float] | None = None
    last: tuple[float, float] | None = None
    deadline = time.monotonic() + START_TIMEOUT_S + 10 * duration_s
    try:
        while time.monotonic() < deadline:
            try:
                datagram = sock.recv(65535)
            except TimeoutError:
                if running is not None and running.poll() is not None:
                    break
                continue
            stamps = [
                _TIME_BOOT_MS.unpack_from(frame.payload.ljust(4, b"\0"))[0]
                for frame in split_frames(datagram)
                if frame.version and frame.msgid == MSGID_ATTITUDE
            ]
            if not stamps:
                continue
            sample = (stamps[-1] * 1e-3, time.monotonic())
            if sample[0] >= WARM_UP_S and first is None:
                first = sample
            last = sample
            if sample[0] >= duration_s:
                break
    finally:
        sock.close()
    if first is None or last is None or last[1] <= first[1]:
        raise RuntimeError("the firmware's MAVLink stopped before the benchmark could time it")
    return (last[0] - first[0]) / (last[1] - first[1])


def json_run(binary: Path, duration_s: float, workdir: Path) -> float:
    port = free_udp_port()
    sitl = subprocess.Popen(
        [
            *(sys.executable, "-m", "uuv_hil", "sitl", "--ardusub", str(binary)),
            *("--vehicle", str(ROOT / "configs" / "vehicles" / "bluerov2.toml")),
            *("--speedup", f"{SPEEDUP:g}", "--rate-hz", str(RATE_HZ)),
            *("--duration", f"{duration_s + 5:g}", "--log", str(workdir / "sitl.mcap")),
            *("--mavlink", f"udpout:127.0.0.1:{port}"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        return simulated_rate(port, duration_s, sitl)
    finally:
        sitl.terminate()
        sitl.wait(timeout=30)


def builtin_run(binary: Path, duration_s: float) -> float:
    port = free_udp_port()
    options = FirmwareOptions(
        binary=binary,
        speedup=SPEEDUP,
        defaults=defaults_beside(binary),
        serial={0: f"udpclient:127.0.0.1:{port}"},
        rate_hz=RATE_HZ,
    )
    with ArduSubProcess(options):
        return simulated_rate(port, duration_s, None)


@measurement("sitl")
def sitl(quick: bool) -> Figures:
    """Real ArduSub SITL: the JSON lockstep loop and the firmware's built-in model.

    Each is the best of `best_in_turns`' rounds, as the lockstep figures are.
    """
    try:
        binary = find_ardusub(None, fallbacks=(DEVELOPMENT_ARDUSUB,))
    except FirmwareError as exc:
        print(f"uuv-hil bench: sitl skipped: {exc}", file=sys.stderr)
        return {}
    duration_s = 15.0 if quick else 40.0
    with tempfile.TemporaryDirectory() as tmp:
        best = best_in_turns(
            {
                "json": partial(json_run, binary, duration_s, Path(tmp)),
                "builtin": partial(builtin_run, binary, duration_s),
            }
        )
    json_factor, builtin_factor = best["json"], best["builtin"]
    return {
        "sitl_json_realtime_factor": json_factor,
        "sitl_builtin_realtime_factor": builtin_factor,
        "sitl_json_to_builtin_ratio": json_factor / builtin_factor,
    }


target(
    "sitl_json_realtime_factor",
    ">=",
    20.0,
    "the real firmware flies our model at 20x real time or more (400 Hz, log on)",
)
