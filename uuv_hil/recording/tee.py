"""Hand one run's records to several sinks at once (an MCAP Recorder and a live viewer)."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from uuv_hil.model.plant import VehicleState


class RunSink(Protocol):
    """What a run tells whatever records or shows it (Recorder and LiveViewer implement it)."""

    def state(self, state: VehicleState, pwm_us: np.ndarray | None = None) -> None: ...
    def controller(
        self, time_s: float, reference_eta: Any, error_eta: Any, wrench: Any
    ) -> None: ...
    def mavlink(self, time_s: float, direction: str, raw: bytes) -> None: ...
    def event(self, time_s: float, level: str, text: str) -> None: ...
    def close(self, summary: dict | None = None) -> None: ...


class Tee:
    """Forward every record to each sink, in order."""

    def __init__(self, sinks: list[RunSink]) -> None:
        self.sinks = sinks

    def state(self, state: VehicleState, pwm_us: np.ndarray | None = None) -> None:
        for sink in self.sinks:
            sink.state(state, pwm_us)

    def controller(self, time_s: float, reference_eta: Any, error_eta: Any, wrench: Any) -> None:
        for sink in self.sinks:
            sink.controller(time_s, reference_eta, error_eta, wrench)

    def mavlink(self, time_s: float, direction: str, raw: bytes) -> None:
        for sink in self.sinks:
            sink.mavlink(time_s, direction, raw)

    def event(self, time_s: float, level: str, text: str) -> None:
        for sink in self.sinks:
            sink.event(time_s, level, text)

    def close(self, summary: dict | None = None) -> None:
        for sink in self.sinks:
            sink.close(summary)
