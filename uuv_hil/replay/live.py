"""Stream a running simulation to Rerun with the replay's entities and blueprint.

For `uuv-hil run --rerun`: the runner hands a LiveViewer the same calls it makes on a
Recorder (state, controller, event, mavlink, close), so it can feed either or both.
Samples are sent in batches with `send_columns` every `batch_s` of wall time.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from firmware_stub.vehicle import Vehicle
from uuv_hil.model.plant import VehicleState
from uuv_hil.recording.mavlink_frames import MSGID_STATUSTEXT, split_frames, statustext
from uuv_hil.replay.rerun_views import open_stream, send_series, send_trajectory
from uuv_hil.replay.series import SeriesBuffer, Thrusters


class LiveViewer:
    """Rerun view of a run as it goes; the runner calls it like a Recorder.

    Sink: spawn a viewer (default; raises ConfigError at once when there is no display),
    connect=ADDR for a running viewer (`rerun` listens on 127.0.0.1:9876), or rrd=PATH.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        *,
        name: str = "live",
        spawn: bool = True,
        connect: str | None = None,
        rrd: Path | None = None,
        batch_s: float = 0.2,
    ) -> None:
        self.thrusters = Thrusters.of(vehicle)
        live_spawn = spawn and connect is None and rrd is None
        self._rec = open_stream(name, self.thrusters, rrd=rrd, spawn=live_spawn, connect=connect)
        self._buffer = SeriesBuffer()
        self._positions: list[np.ndarray] = []
        self._batch_s = batch_s
        self._last_send = time.monotonic()
        self._time_s = 0.0
        self._closed = False

    def state(self, state: VehicleState, pwm_us: np.ndarray | None = None) -> None:
        """Vehicle pose, thrusters, depth and eta plots (pwm_us is not shown)."""
        self._buffer.state(state)
        self._positions.append(state.eta[:3])
        self._advance_to(state.time_s)

    def controller(
        self,
        time_s: float,
        reference_eta: Sequence[float] | np.ndarray,
        error_eta: Sequence[float] | np.ndarray,
        wrench: Sequence[float] | np.ndarray,
    ) -> None:
        """The reference lines of the eta plots."""
        self._buffer.controller(time_s, np.asarray(reference_eta, dtype=float))
        self._advance_to(time_s)

    def event(self, time_s: float, level: str, text: str) -> None:
        self._buffer.event(time_s, level, text)
        self._advance_to(time_s)

    def mavlink(self, time_s: float, direction: str, raw: bytes) -> None:
        """Only STATUSTEXT is shown (in the event log), as the Recorder mirrors it."""
        for frame in split_frames(raw):
            if frame.version and frame.msgid == MSGID_STATUSTEXT:
                level, text = statustext(frame)
                self._buffer.event(time_s, level, f"[STATUSTEXT {direction}] {text}")

    def _advance_to(self, time_s: float) -> None:
        """Note the latest simulation time seen; send the batch when it is due."""
        self._time_s = max(self._time_s, time_s)
        if time.monotonic() - self._last_send >= self._batch_s:
            self.send()

    def send(self) -> None:
        """Send what was gathered since the last batch."""
        self._last_send = time.monotonic()
        if len(self._buffer):
            send_series(self._rec, self._buffer.drain(), self.thrusters)
            send_trajectory(self._rec, np.array(self._positions))

    def close(self, summary: dict | None = None) -> None:
        """Send the rest (and the verdict as an event) and close the stream; idempotent."""
        if self._closed:
            return
        if summary is not None and "passed" in summary:
            verdict = "PASSED" if summary["passed"] else "FAILED"
            level = "info" if summary["passed"] else "error"
            self._buffer.event(self._time_s, level, f"run {verdict}")
        self.send()
        self._closed = True
        self._rec.flush(timeout_sec=10.0)
        self._rec.disconnect()
