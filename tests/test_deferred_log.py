"""The run's log is queued and written while the controller works (DeferredSink): records
keep their order, reach the sink only when drained, and none is lost when a run fails."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from firmware_stub.codec import VEHICLE_SYSID, decode_tick
from firmware_stub.hil import LockstepController
from tests.conftest import ROOT, VEHICLES
from tests.test_numerical_faults import DIVERGING_SCENARIO
from uuv_hil.model.plant import DivergenceError
from uuv_hil.recording.tee import DeferredSink
from uuv_hil.scenario.config import load_scenario
from uuv_hil.scenario.runner import build_law, run_scenario
from uuv_hil.transport.memory import InProcessLink

SCENARIO = ROOT / "configs" / "scenarios" / "thesis" / "pd_thrusters_case1.toml"


class Capture:
    """A RunSink that keeps what it is told, as (kind, time_s)."""

    def __init__(self) -> None:
        self.records: list[tuple[str, float]] = []
        self.summary: dict | None = None

    def state(self, state, pwm_us=None) -> None:
        self.records.append(("state", state.time_s))

    def controller(self, time_s, reference_eta, error_eta, wrench) -> None:
        self.records.append(("controller", time_s))

    def mavlink(self, time_s, direction, raw) -> None:
        self.records.append((direction, time_s))

    def event(self, time_s, level, text) -> None:
        self.records.append(("event", time_s))

    def close(self, summary=None) -> None:
        self.summary = summary


def test_records_reach_the_sink_in_order_only_when_drained() -> None:
    sink = Capture()
    deferred = DeferredSink(sink)
    deferred.mavlink(0.0, "from_vehicle", b"x")
    deferred.event(0.0, "info", "start")
    deferred.controller(0.02, [0] * 6, [0] * 6, [0] * 6)
    assert sink.records == []
    deferred.drain()
    assert sink.records == [("from_vehicle", 0.0), ("event", 0.0), ("controller", 0.02)]
    deferred.event(1.0, "info", "end")
    deferred.close({"passed": True})
    assert sink.records[-1] == ("event", 1.0) and sink.summary == {"passed": True}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("transport", ["direct", "mavlink-lockstep"])
def test_every_tick_is_logged_with_its_state_first(transport: str) -> None:
    scenario = replace(load_scenario(SCENARIO), duration_s=1.0, transport=transport)
    sink = Capture()
    run_scenario(scenario, sink)
    ticks = round(scenario.duration_s * scenario.control_rate_hz)
    states = [t for kind, t in sink.records if kind == "state"]
    assert len(states) == ticks + 1  # every tick, and the final state
    assert len([k for k, _ in sink.records if k == "controller"]) == ticks
    for time_s in states[:-1]:  # a tick's state precedes its controller sample
        kinds = [kind for kind, t in sink.records if t == time_s]
        assert kinds.index("state") < kinds.index("controller")
        if transport == "mavlink-lockstep":
            assert kinds.index("from_vehicle") < kinds.index("to_vehicle")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("transport", ["direct", "mavlink-lockstep"])
def test_a_failing_run_logs_every_tick_it_had(tmp_path: Path, transport: str) -> None:
    path = tmp_path / "diverging.toml"
    path.write_text(
        DIVERGING_SCENARIO.format(vehicle=VEHICLES / "thesis_uuv.toml", transport=transport)
    )
    scenario = load_scenario(path)
    sink = Capture()
    with pytest.raises(DivergenceError) as failure:
        run_scenario(scenario, sink)
    states = [t for kind, t in sink.records if kind == "state"]
    period = 1.0 / scenario.control_rate_hz
    assert states == pytest.approx([k * period for k in range(len(states))])
    assert states[-1] == pytest.approx(failure.value.time_s - scenario.dt_s)  # the last good one
    if transport == "mavlink-lockstep":  # the answer to the last tick, queued when it failed
        assert ("to_vehicle", states[-1]) in sink.records


class _SendFailsAt(InProcessLink):
    """The in-process controller's pipe, whose send raises from the tick at time_usec on."""

    def __init__(self, scenario, time_usec: int) -> None:
        super().__init__(LockstepController(scenario.vehicle, build_law(scenario)))
        self.time_usec = time_usec

    def send(self, datagram: bytes) -> None:
        tick = decode_tick(datagram, VEHICLE_SYSID)
        if tick is not None and tick.time_usec >= self.time_usec:
            raise OSError(101, "Network is unreachable")
        super().send(datagram)


@pytest.mark.timeout(60)
def test_a_tick_that_cannot_be_sent_still_logs_its_state() -> None:
    """A lockstep tick's state is built once its frames are sent; when sending fails, the
    log still gets the state the tick would have sent."""
    scenario = replace(load_scenario(SCENARIO), duration_s=1.0, transport="mavlink-lockstep")
    sink = Capture()
    period = scenario.control_period_s
    with pytest.raises(OSError, match="unreachable"):
        run_scenario(scenario, sink, link=_SendFailsAt(scenario, round(10 * period * 1e6)))
    states = [t for kind, t in sink.records if kind == "state"]
    assert states == pytest.approx([k * period for k in range(11)])  # ticks 0..10, 10 unsent
