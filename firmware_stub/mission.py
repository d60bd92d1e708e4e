"""Setpoints and missions: what the controller should hold, and from when.

A setpoint is `x=5,y=0,z=1,yaw=0` (m, rad; DOFs not given are 0). A mission is a TOML
file with a list of timed setpoints; each holds from its `time_s` until the next one:

    [[setpoints]]
    time_s = 0.0
    z = 1.0

    [[setpoints]]
    time_s = 20.0
    x = 5.0
    z = 1.0
    yaw = 1.5708
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware_stub.config import ConfigError, TableReader, load_toml
from firmware_stub.controller import Reference
from firmware_stub.vehicle_math import DOF_NAMES


def parse_setpoint(text: str) -> np.ndarray:
    """eta_r from `x=5,y=0,z=0,yaw=0`; raises ConfigError naming the bad part."""
    eta = np.zeros(6)
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or name not in DOF_NAMES:
            raise ConfigError(
                "--setpoint",
                name or part,
                f"expected NAME=VALUE with NAME in {', '.join(DOF_NAMES)}",
            )
        try:
            eta[DOF_NAMES.index(name)] = float(value)
        except ValueError:
            raise ConfigError("--setpoint", name, f"{value.strip()!r} is not a number") from None
        if not np.isfinite(eta[DOF_NAMES.index(name)]):
            raise ConfigError("--setpoint", name, "must be finite")
    return eta


@dataclass(frozen=True)
class Mission:
    """Piecewise-constant setpoints: setpoint i holds from times_s[i] (the first from 0)."""

    times_s: tuple[float, ...]
    setpoints: tuple[np.ndarray, ...]
    _references: tuple[Reference, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # built once: `reference` runs every control tick
        references = tuple(Reference(eta=eta) for eta in self.setpoints)
        object.__setattr__(self, "_references", references)

    @classmethod
    def hold(cls, eta: np.ndarray) -> Mission:
        """A mission of one setpoint, held for ever."""
        return cls((0.0,), (np.asarray(eta, dtype=float),))

    def reference(self, time_s: float) -> Reference:
        """The reference at time_s (steps: no rate or acceleration feed-forward)."""
        index = max(0, bisect.bisect_right(self.times_s, time_s) - 1)
        return self._references[index]


def load_mission(path: str | Path) -> Mission:
    """Read a mission TOML file; times must start at 0 and increase."""
    top = TableReader(load_toml(path), path)
    times: list[float] = []
    setpoints: list[np.ndarray] = []
    for entry in top.tables("setpoints"):
        time_s = entry.number("time_s", non_negative=True)
        if times and time_s <= times[-1]:
            raise entry.error("time_s", f"{time_s:g} must be later than the previous {times[-1]:g}")
        if not times and time_s != 0.0:
            raise entry.error("time_s", "the first setpoint must start at time_s = 0")
        times.append(time_s)
        setpoints.append(np.array([entry.number(name, 0.0) for name in DOF_NAMES]))
        entry.done()
    top.done()
    if not times:
        raise top.error("setpoints", "a mission needs at least one [[setpoints]] entry")
    return Mission(tuple(times), tuple(setpoints))
