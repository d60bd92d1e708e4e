"""Write one run to one MCAP file: chunked, zstd, flushed often, finalised on every exit.

Durability: a chunk is closed and handed to the OS at least every `FLUSH_INTERVAL_S` of
wall time (a background thread) and whenever it spans 1 s of simulation time, so a run
killed with SIGKILL loses at most its last second; `uuv-hil log recover` rebuilds the
summary and index of such a file. Normal exit, exceptions, Ctrl-C and SIGTERM (with
`uuv_hil.signals.SignalGuard.raise_on_sigterm`) reach `close()`, which writes the summary
and index; given the guard, a signal waits for the record being written.

A log that cannot be written (full disk, EFBIG, an I/O error) never stops the run: the
first failed write is said once on stderr, with the simulated time the file's last whole
chunk reaches (`uuv-hil log recover` makes that part readable); everything after it is
dropped, and `failure` holds the error, so the command exits EXIT_LOG_FAILED at the end. A
log that cannot even be opened is a ConfigError (one line, exit 2) before the run starts.
"""

from __future__ import annotations

import atexit
import json
import math
import shlex
import sys
import threading
import time
from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext, suppress
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.message import Message
from mcap.well_known import MessageEncoding
from mcap.writer import CompressionType
from mcap_protobuf.schema import register_schema

from firmware_stub.config import ConfigError
from firmware_stub.vehicle import Vehicle
from uuv_hil.model.plant import VehicleState
from uuv_hil.recording import encoding, schemas
from uuv_hil.recording.mavlink_frames import FrameEvents, split_frames
from uuv_hil.recording.mcap_writer import ChunkedWriter
from uuv_hil.recording.naming import git_commit, package_version
from uuv_hil.signals import SignalGuard

CHUNK_SIZE_BYTES = 128 * 1024  # uncompressed; Rerun and Foxglove read 64-256 KiB chunks well
FLUSH_INTERVAL_S = 0.5  # wall time between chunk closes (the spec asks for <= 1 s)
MAX_CHUNK_SPAN_NS = 1_000_000_000  # simulation time one chunk may span
HELD_WRITES = 64  # record sets held before they are committed to the writer (a few ticks')
EVENT_SOURCE = "uuv-hil"
STATE_LOG_RATE_HZ = 50.0  # vehicle state samples per simulated second in a session's log
_TOPIC_TYPES: dict[str, Any] = {
    schemas.TOPIC_TF: FrameTransform,
    schemas.TOPIC_POSE: PoseInFrame,
    schemas.TOPIC_STATE: schemas.VehicleStateMsg,
    schemas.TOPIC_THRUSTERS: schemas.ThrusterOutputsMsg,
    schemas.TOPIC_CONTROLLER: schemas.ControllerStateMsg,
    schemas.TOPIC_EVENTS: Log,
    **dict.fromkeys(schemas.TOPIC_MAVLINK.values(), schemas.MavlinkFrameMsg),
}
_MEDIA_TYPES = {".toml": "application/toml", ".json": "application/json"}
EXIT_LOG_FAILED = 3  # the run went to its end, but its log could not be written to the end


def next_sample_s(time_s: float, rate_hz: float = STATE_LOG_RATE_HZ) -> float:
    """The first sampling instant of a rate_hz schedule after time_s (s).

    time_s * rate_hz is rounded first: a time on the schedule that comes out just below it
    (0.58 s = 580 steps * 0.001 s reads 28.999999999999996 samples) would otherwise give
    back itself, and the state be logged twice a step apart.
    """
    return (math.floor(round(time_s * rate_hz, 9)) + 1) / rate_hz


def open_log_file(path: Path) -> IO[bytes]:
    """The log file, made with its folder; a ConfigError when that is impossible."""
    try:
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory")
        path.parent.mkdir(parents=True, exist_ok=True)
        return path.open("wb")
    except OSError as exc:
        raise ConfigError(path, "--log", f"cannot write the log ({exc.strerror})") from None


def open_writer(stream: IO[bytes]) -> ChunkedWriter:
    """An MCAP writer with this project's chunking, compression and indexes, started."""
    writer = ChunkedWriter(stream, chunk_size=CHUNK_SIZE_BYTES, compression=CompressionType.ZSTD)
    writer.start(profile="", library=f"uuv-hil/{package_version()}")
    return writer


class Recorder:
    """The MCAP log of one run; every method is safe to call from any thread."""

    def __init__(
        self,
        path: Path,
        *,
        scenario_name: str,
        metadata: dict[str, str],
        attachments: dict[str, bytes],
        vehicle: Vehicle | None = None,
        signal_guard: SignalGuard | None = None,
        program: str = "uuv-hil",
    ) -> None:
        """Open path and write the run metadata and attachments.

        metadata: seed, command line and anything else the caller knows (strings); the
        scenario, package version, git commit and command line are added when missing.
        attachments: config files by name (e.g. "scenario.toml", "vehicle.toml"); text ones
        are also copied into the `configs` metadata record. vehicle: gives the thruster names,
        geometry (for thrust arrows in replay) and thrust curve (PWM of the forces).
        signal_guard: the process's (`uuv_hil.signals`); a signal then never tears a record.
        program: names the command in the one line said when the log cannot be written.
        """
        self.path = Path(path)
        self.program = program
        self.failure: OSError | None = None  # the write that failed; nothing written after
        self._last_s: float | None = None  # simulated time of the last record committed
        self._on_disk_s: float | None = None  # ... and of the last one in a whole chunk
        self._vehicle = vehicle
        self._lock = threading.RLock()
        self._guard: AbstractContextManager = signal_guard or nullcontext()
        self._closed = False
        self._chunk_start_ns: int | None = None
        self.message_count = 0
        self._frame_events = FrameEvents()
        self._file = open_log_file(self.path)
        try:
            self._writer = open_writer(self._file)
            self._channels = {
                topic: self._register(topic, message_type, self._channel_metadata(topic))
                for topic, message_type in _TOPIC_TYPES.items()
            }
            self._write_run_metadata(scenario_name, metadata, attachments)
        except OSError as exc:  # a disk full before the run: refused like a bad path
            with suppress(OSError):
                self._file.close()
            raise ConfigError(path, "--log", f"cannot write the log ({exc.strerror})") from None
        self._sequence = dict.fromkeys(self._channels.values(), 0)
        self._held: list[tuple[float, int, Sequence[tuple[int, bytes]]]] = []
        self._write(0.0, [self._record(schemas.TOPIC_TF, encoding.static_world_tf())])
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_periodically, daemon=True)
        self._flusher.start()
        atexit.register(self.close)

    def _register(self, topic: str, message_type: Any, metadata: dict[str, str]) -> int:
        schema_id = register_schema(self._writer, message_type)
        return self._writer.register_channel(
            topic=topic,
            message_encoding=MessageEncoding.Protobuf,
            schema_id=schema_id,
            metadata=metadata,
        )

    def _channel_metadata(self, topic: str) -> dict[str, str]:
        if topic != schemas.TOPIC_THRUSTERS or self._vehicle is None:
            return {}
        return {
            "thrusters": json.dumps(
                [
                    {
                        "name": t.name,
                        "position_m": t.position_m.tolist(),
                        "direction": t.direction.tolist(),
                    }
                    for t in self._vehicle.thrusters
                ]
            )
        }

    def _write_run_metadata(
        self, scenario_name: str, metadata: dict[str, str], attachments: dict[str, bytes]
    ) -> None:
        run = {
            "scenario": scenario_name,
            "package_version": package_version(),
            "command_line": shlex.join(sys.argv),
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "log_epoch_utc": schemas.LOG_EPOCH.isoformat(),
        }
        commit = git_commit()
        if commit:
            run["git_commit"] = commit
        if self._vehicle is not None:
            run["vehicle"] = self._vehicle.name
        run |= {str(k): str(v) for k, v in metadata.items()}
        self._writer.add_metadata("run", run)
        configs: dict[str, str] = {}
        for name, data in attachments.items():
            now = time.time_ns()
            media_type = _MEDIA_TYPES.get(Path(name).suffix, "application/octet-stream")
            self._writer.add_attachment(now, schemas.LOG_EPOCH_NS, name, media_type, data)
            try:
                configs[name] = data.decode("utf-8")
            except UnicodeDecodeError:
                continue
        if configs:
            self._writer.add_metadata("configs", configs)

    def _record(self, topic: str, message: Message) -> tuple[int, bytes]:
        """(channel id, serialised message): what `_write` takes."""
        return self._channels[topic], message.SerializeToString()

    def _write(self, time_s: float, records: Sequence[tuple[int, bytes]]) -> None:
        """Hand records over, in order, all at the log time of time_s and one publish time
        (now: records logged together are published together).

        They are held, and committed to the MCAP writer HELD_WRITES calls at a time and
        before every chunk close (`_commit`), so the disk gets what it got before: one pass
        over a few ticks' records, under one signal guard, costs less than a pass per call,
        and a lockstep simulator logs on its every tick.
        """
        with self._lock:
            if self._closed:
                raise RuntimeError(f"{self.path}: recorder is closed")
            if self.failure is not None:
                return
            self._held.append((time_s, time.time_ns(), records))
            self.message_count += len(records)
            if len(self._held) >= HELD_WRITES:
                self._commit()

    def _commit(self) -> None:
        """Write the held records to the MCAP writer (caller holds the lock), a group at a
        time: one signal guard for the lot, so a signal never splits a group (a state's four
        topics), and a chunk never spans over MAX_CHUNK_SPAN_NS of log time."""
        held, self._held = self._held, []
        if self.failure is not None:
            return
        add, sequences, log_time_ns = self._writer.add_messages, self._sequence, schemas.log_time_ns
        start_ns, last_s = self._chunk_start_ns, self._last_s  # kept here, set back at the end
        with self._guard:
            try:
                for time_s, publish_ns, records in held:
                    log_ns = log_time_ns(time_s)
                    if start_ns is None:
                        start_ns = log_ns
                    elif abs(log_ns - start_ns) >= MAX_CHUNK_SPAN_NS:
                        self._last_s = last_s
                        self._close_chunk()
                        start_ns = log_ns
                    add(log_ns, publish_ns, records, sequences)
                    last_s = time_s
            except OSError as exc:
                self._fail(exc)
            self._chunk_start_ns, self._last_s = start_ns, last_s

    def _flush(self) -> None:
        """Commit what is held and put it on disk (caller holds the lock)."""
        self._commit()
        if self.failure is None:
            self._close_chunk()

    def _close_chunk(self) -> None:
        self._writer.close_chunk()
        self._file.flush()
        self._chunk_start_ns = None
        self._on_disk_s = self._last_s

    def _fail(self, exc: OSError) -> None:
        """Stop writing after the first failed write, and say so once."""
        self.failure = exc
        print(f"{self.program}: error: {self.failure_text()}", file=sys.stderr, flush=True)

    def failure_text(self) -> str:
        """What went wrong with the log and where it ends ('' while nothing did)."""
        if self.failure is None:
            return ""
        why = self.failure.strerror or str(self.failure)
        ends = (
            "it holds no record"
            if self._on_disk_s is None
            else f"it ends at t = {self._on_disk_s:.3f} s (`uuv-hil log recover` reads it)"
        )
        return f"cannot write the log {self.path} ({why}): {ends}; the run goes on without it"

    def _flush_periodically(self) -> None:
        while not self._stop.wait(FLUSH_INTERVAL_S) and self.flush():
            pass

    def flush(self) -> bool:
        """Put every record logged so far on disk (done every FLUSH_INTERVAL_S anyway);
        False once the log is closed or could not be written."""
        with self._lock:
            if self._closed or self.failure is not None:
                return False
            try:
                self._flush()
            except OSError as exc:
                self._fail(exc)
            return self.failure is None

    def state(self, state: VehicleState, pwm_us: np.ndarray | None = None) -> None:
        """Log a plant snapshot: /vehicle/state, /tf, /vehicle/pose and /vehicle/thrusters.

        pwm_us: the PWM the vehicle was commanded with (MAVLink servo outputs), if any;
        otherwise the commanded PWM is the thrust curve's inverse of the commanded force.
        """
        channels = self._channels
        tf, pose = encoding.frame_records(state)
        self._write(
            state.time_s,
            [
                (channels[schemas.TOPIC_STATE], encoding.state_record(state)),
                (channels[schemas.TOPIC_TF], tf),
                (channels[schemas.TOPIC_POSE], pose),
                (
                    channels[schemas.TOPIC_THRUSTERS],
                    encoding.thruster_record(state, self._vehicle, pwm_us),
                ),
            ],
        )

    def controller(
        self,
        time_s: float,
        reference_eta: Sequence[float] | np.ndarray,
        error_eta: Sequence[float] | np.ndarray,
        wrench: Sequence[float] | np.ndarray,
    ) -> None:
        """Log the in-process controller: reference eta, error eta and demanded body wrench."""
        data = encoding.controller_record(time_s, reference_eta, error_eta, wrench)
        self._write(time_s, [(self._channels[schemas.TOPIC_CONTROLLER], data)])

    def mavlink(self, time_s: float, direction: str, raw: bytes, endpoint: int = 0) -> None:
        """Log the MAVLink bytes sent one way (one frame or a datagram of several) on one
        endpoint (the link's index).

        STATUSTEXT frames, and the vehicle's arming, mode and state changes its HEARTBEATs
        report, are also written to /events (right after the frame; `FrameEvents`), so
        callers need not log them twice (a STATUSTEXT sent to every endpoint at one instant
        is one event).
        """
        topic = schemas.TOPIC_MAVLINK.get(direction)
        if topic is None:
            raise ValueError(f"direction must be one of {sorted(schemas.TOPIC_MAVLINK)}")
        if self.failure is not None:
            return
        records = []
        channel, event_ids = self._channels[topic], FrameEvents.MSGIDS
        frames = split_frames(raw)
        frame_records = encoding.mavlink_records(time_s, direction, endpoint, frames)
        with self._lock:  # FrameEvents remembers what it saw; events follow their frames
            for frame, data in zip(frames, frame_records, strict=True):
                records.append((channel, data))
                if frame.msgid in event_ids:
                    for level, text, source in self._frame_events.events(frame, direction, time_s):
                        records.append(self._log_record(time_s, level, text, source))
            if records:
                self._write(time_s, records)

    def event(self, time_s: float, level: str, text: str) -> None:
        """Log a run event (scenario phase, check result, warning) to /events.

        level: debug, info, warning, error or fatal.
        """
        self._write(time_s, [self._log_record(time_s, level, text, EVENT_SOURCE)])

    def _log_record(self, time_s: float, level: str, text: str, source: str) -> tuple[int, bytes]:
        return self._record(schemas.TOPIC_EVENTS, encoding.log_message(time_s, level, text, source))

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self, summary: dict | None = None) -> None:
        """Write the `summary` metadata (if given), the MCAP summary and index; idempotent."""
        with self._lock, self._guard:
            if self._closed:
                return
            self._closed = True
            self._stop.set()
            try:
                if self.failure is None:
                    self._flush()  # the summary record follows every message
                    if summary is not None:
                        self._writer.add_metadata("summary", encoding.summary_record(summary))
                    self._writer.finish()
            except OSError as exc:
                self._fail(exc)
            with suppress(OSError):  # the failure was said; what the disk took stays
                self._file.close()
        atexit.unregister(self.close)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
