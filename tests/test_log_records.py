"""/vehicle/state serialised by hand (`encoding.state_record`) is byte for byte upb's."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from uuv_hil.model.dynamics import ForceTerms
from uuv_hil.model.plant import VehicleState
from uuv_hil.recording.encoding import state_message, state_record

SPECIAL = (0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324)


def _doubles(rng: np.random.Generator, n: int) -> np.ndarray:
    """n doubles of every magnitude, often one proto3 treats specially (0.0 is left out,
    -0.0 is not) or a non-finite one."""
    values = rng.normal(0.0, 1.0, n) * 10.0 ** rng.integers(-8, 9, n)
    special = rng.random(n) < 0.25
    values[special] = rng.choice(SPECIAL, int(special.sum()))
    return values


def _state(rng: np.random.Generator) -> VehicleState:
    forces = _doubles(rng, 30).reshape(5, 6)  # rows of one array, as the plant hands them on
    return VehicleState(
        time_s=float(_doubles(rng, 1)[0]),
        eta=_doubles(rng, 6),
        nu=_doubles(rng, 6),
        nu_dot=_doubles(rng, 6),
        quaternion=_doubles(rng, 4),
        thrust_commanded_n=_doubles(rng, 4),
        thrust_actual_n=_doubles(rng, 4),
        forces=ForceTerms(*forces),
        current_ned_m_s=_doubles(rng, 3),
    )


def test_state_records_are_upbs_bytes() -> None:
    rng = np.random.default_rng(31)
    for _ in range(3000):
        state = _state(rng)
        assert state_record(state) == state_message(state).SerializeToString()


def test_other_sizes_fall_back_to_protobufs_layout() -> None:
    state = _state(np.random.default_rng(32))
    for changed in (
        dataclasses.replace(state, eta=state.eta[:5]),
        dataclasses.replace(state, quaternion=np.concatenate([state.quaternion, [1.0, 2.0]])),
        dataclasses.replace(state, current_ned_m_s=np.zeros(0)),
        # as many doubles as the model's, laid out otherwise
        dataclasses.replace(state, eta=np.zeros(7), current_ned_m_s=np.ones(2)),
    ):
        assert state_record(changed) == state_message(changed).SerializeToString()
