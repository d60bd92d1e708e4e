"""Link faults: the seeded injector itself, and lockstep runs under loss and duplication,
which give the same summary as without faults (ticks are sent again, late answers
ignored) or, at 100 % loss, stop with an error naming the tick."""

from __future__ import annotations

import dataclasses
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.config import ConfigError
from firmware_stub.vehicle import load_vehicle
from tests.conftest import THESIS_SCENARIOS, VEHICLES
from tests.test_ardusub_support import free_udp_port
from uuv_hil.ardusub.router import Router
from uuv_hil.ardusub.vehicle import ArduSubVehicle
from uuv_hil.hil.lockstep import LockstepError, LockstepOptions
from uuv_hil.recording.mavlink_frames import split_frames
from uuv_hil.scenario.config import load_scenario
from uuv_hil.scenario.runner import run_scenario
from uuv_hil.transport.faults import (
    FaultyChannel,
    FaultyLink,
    LinkFaults,
    parse_faults,
)
from uuv_hil.transport.frames import FrameLink
from uuv_hil.transport.memory import MemoryLink
from uuv_hil.transport.udp import UdpLink

N = 20_000
SCENARIO = THESIS_SCENARIOS / "pd_thrusters_case1.toml"


def channel(**settings: float) -> FaultyChannel:
    faults = LinkFaults(**settings)
    return FaultyChannel(faults, np.random.default_rng(faults.seed), time.monotonic)


def drain(c: FaultyChannel) -> list[bytes]:
    out = []
    while (datagram := c.pop_due()) is not None:
        out.append(datagram)
    return out


def within_binomial(count: int, n: int, p: float) -> bool:
    """count is within 5 standard deviations of n p."""
    return abs(count - n * p) <= 5 * (n * p * (1 - p)) ** 0.5


def test_loss_duplication_and_corruption_happen_at_their_rates_and_are_seeded():
    c = channel(loss=0.1, duplicate=0.05, corrupt=0.02, seed=4)
    frames = [np.random.default_rng(i).bytes(16) for i in range(N)]
    for frame in frames:
        c.put(frame)
    out = drain(c)
    assert within_binomial(c.counts["lost"], N, 0.1)
    assert within_binomial(c.counts["duplicated"], N - c.counts["lost"], 0.05)
    assert within_binomial(c.counts["corrupted"], N - c.counts["lost"], 0.02)
    assert len(out) == N - c.counts["lost"] + c.counts["duplicated"]
    known = set(frames)
    corrupted = [d for d in out if d not in known]
    assert c.counts["corrupted"] <= len(corrupted) <= 2 * c.counts["corrupted"]  # + copies
    for bad in corrupted[:20]:  # one bit flipped
        flips = [bin(int.from_bytes(f) ^ int.from_bytes(bad)).count("1") for f in frames]
        assert min(flips) == 1
    again = channel(loss=0.1, duplicate=0.05, corrupt=0.02, seed=4)
    for frame in frames:
        again.put(frame)
    assert drain(again) == out


def test_delay_holds_datagrams_and_reordering_lets_later_ones_overtake():
    c = channel(delay_s=0.05)
    c.put(b"a")
    assert c.pop_due() is None
    time.sleep(0.06)
    assert c.pop_due() == b"a"
    r = channel(reorder=0.5, seed=1)
    for i in range(200):
        r.put(bytes([i]))
    time.sleep(0.02)
    order = [d[0] for d in drain(r)]
    assert sorted(order) == list(range(200)) and order != sorted(order)
    assert r.counts["reordered"] > 50


@pytest.mark.parametrize(
    ("text", "key"),
    [("loss=1.5", "loss"), ("delay=-1", "delay_s"), ("jitter=0.1", "jitter=0.1"), ("loss", "loss")],
)
def test_bad_fault_settings_name_the_key(text, key):
    with pytest.raises(ConfigError) as err:
        parse_faults(text)
    assert err.value.key == key


def test_fault_settings_parse():
    faults = parse_faults("loss=0.05,delay=0.02,seed=3")
    assert faults == LinkFaults(loss=0.05, delay_s=0.02, seed=3)
    assert faults.active and not LinkFaults(seed=3).active
    assert faults.describe() == "loss=0.05,delay_s=0.02,seed=3"


class FrameCounter:
    """A recorder that counts the ticks' HIL_STATE_QUATERNION frames and keeps the events."""

    def __init__(self) -> None:
        self.tick_frames = 0
        self.events: list[str] = []

    def state(self, *args: object) -> None: ...
    def controller(self, *args: object) -> None: ...

    def mavlink(self, time_s: float, direction: str, raw: bytes) -> None:
        """raw: one frame or a datagram of several (a tick's are logged as sent)."""
        if direction == "from_vehicle":
            ids = [frame.msgid for frame in split_frames(raw)]
            self.tick_frames += ids.count(mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION)

    def event(self, time_s: float, level: str, text: str) -> None:
        self.events.append(text)


def lockstep_run(faults: dict | None, recorder: FrameCounter | None = None) -> dict:
    overrides = {"transport": "mavlink-lockstep", "duration_s": 4.0}
    if faults is not None:
        overrides["faults"] = faults
    return run_scenario(load_scenario(SCENARIO, overrides), recorder)


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    "faults",
    [{"loss": 0.05, "seed": 1}, {"duplicate": 0.05, "seed": 2}, {"loss": 0.05, "duplicate": 0.05}],
)
def test_lockstep_under_loss_and_duplication_gives_the_same_summary(faults):
    clean = lockstep_run(None)
    counter = FrameCounter()
    faulty = lockstep_run(faults, counter)
    assert faulty == clean
    ticks = round(4.0 * 50)
    if "loss" in faults:
        assert counter.tick_frames > ticks  # lost ticks and lost answers were sent again
        assert any("ticks sent again" in e for e in counter.events)
    if "duplicate" in faults:
        assert any("answers for other ticks ignored" in e for e in counter.events)


@pytest.mark.timeout(60)
def test_lockstep_under_total_loss_stops_naming_the_tick():
    scenario = load_scenario(SCENARIO, {"transport": "mavlink-lockstep", "faults": {"loss": 1.0}})
    options = LockstepOptions(timeout_s=0.5)
    start = time.monotonic()
    with pytest.raises(LockstepError, match=r"for tick 0 \(t = 0\.000000 s.*within 0\.5 s"):
        run_scenario(scenario, lockstep=options)
    assert time.monotonic() - start < 10


def test_faults_table_is_validated():
    with pytest.raises(ConfigError) as err:
        load_scenario(SCENARIO, {"faults": {"loss": 2.0}})
    assert err.value.key == "faults.loss" and "probability" in err.value.problem
    with pytest.raises(ConfigError) as err:
        load_scenario(SCENARIO, {"faults": {"drop": 0.1}})
    assert err.value.key == "faults.drop"
    scenario = load_scenario(SCENARIO, {"faults": {"loss": 0.1, "delay_s": 0.001, "seed": 7}})
    assert scenario.faults == LinkFaults(loss=0.1, delay_s=0.001, seed=7)
    assert dataclasses.replace(scenario, faults=None).faults is None


@pytest.mark.timeout(30)
def test_faulty_link_over_udp_delays_both_ways():
    port = free_udp_port()
    link = FaultyLink(UdpLink(f"udpin:127.0.0.1:{port}"), LinkFaults(delay_s=0.05))
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        peer.sendto(b"answer", ("127.0.0.1", port))
        start = time.monotonic()
        assert link.receive(0.01) is None  # not due yet
        assert link.receive(2.0) == b"answer"
        assert time.monotonic() - start >= 0.05
        link.send(b"tick")
        peer.settimeout(0.02)
        with pytest.raises(TimeoutError):
            peer.recvfrom(100)
        assert link.receive(0.1) is None  # delivers the tick meanwhile
        peer.settimeout(2.0)
        assert peer.recvfrom(100)[0] == b"tick"
    finally:
        peer.close()
        link.close()


def test_sim_endpoint_with_faults_loses_and_delays_both_ways():
    """`uuv-hil sim --faults`: a FaultyLink under an endpoint's FrameLink, here a MemoryLink."""

    def session(faults: LinkFaults) -> tuple[int, int]:
        """Frames the vehicle took in and messages the client got, from 400 pings."""
        vehicle = ArduSubVehicle(load_vehicle(VEHICLES / "bluerov2.toml"))
        client = MemoryLink()
        router = Router(vehicle, [FrameLink(FaultyLink(client, faults))])
        got = 0
        for i in range(400):
            client.client_send(mavlink.MAVLink_timesync_message(0, i))
            router.pump(0.01 * (i + 1))
            got += len(client.client_receive())
        return vehicle.comm_frames, got

    frames, messages = session(LinkFaults())
    lossy_frames, lossy_messages = session(LinkFaults(loss=0.5, seed=2))
    assert frames == 400 and within_binomial(lossy_frames, 400, 0.5)
    assert 0.35 * messages < lossy_messages < 0.65 * messages
    delayed_frames, delayed_messages = session(LinkFaults(delay_s=60.0))
    assert delayed_frames == 0 and delayed_messages == 0  # nothing due within the test
