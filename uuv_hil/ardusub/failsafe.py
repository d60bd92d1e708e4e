"""Pilot-input and ground-station-heartbeat failsafes, as ArduSub/failsafe.cpp.

failsafe_pilot_input_check(): no RC override or MANUAL_CONTROL for FS_PILOT_TIMEOUT ->
once, "Lost manual control", neutral controls, disarm if FS_PILOT_INPUT = 2.
failsafe_gcs_check(): no heartbeat from SYSID_MYGCS for FS_GCS_TIMEOUT after one was
seen -> once, "MYGCS: n, heartbeat lost", disarm if FS_GCS_ENABLE = 2 and armed.
"""

from __future__ import annotations

from dataclasses import dataclass

FS_DISABLED, FS_WARN_ONLY, FS_DISARM = 0, 1, 2


@dataclass(frozen=True)
class FailsafeAction:
    """What a newly triggered failsafe asks of the vehicle."""

    text: str
    neutral_controls: bool
    disarm: bool


@dataclass
class Failsafes:
    """Failsafe flags; `check` triggers each one once per loss."""

    pilot_input: bool = False
    gcs: bool = False
    last_gcs_heartbeat_s: float | None = None

    @property
    def active(self) -> bool:
        return self.pilot_input or self.gcs

    def check_pilot_input(
        self, now_s: float, last_input_s: float, fs_pilot_input: int, timeout_s: float
    ) -> FailsafeAction | None:
        if fs_pilot_input == FS_DISABLED or now_s < last_input_s + timeout_s:
            self.pilot_input = False
            return None
        if self.pilot_input:
            return None
        self.pilot_input = True
        return FailsafeAction(
            "Lost manual control", neutral_controls=True, disarm=fs_pilot_input == FS_DISARM
        )

    def check_gcs(
        self, now_s: float, fs_gcs_enable: int, timeout_s: float, mygcs: int, armed: bool
    ) -> FailsafeAction | None:
        last = self.last_gcs_heartbeat_s
        if fs_gcs_enable == FS_DISABLED or last is None or now_s < last + timeout_s:
            self.gcs = False
            return None
        if self.gcs:
            return None
        self.gcs = True
        return FailsafeAction(
            f"MYGCS: {mygcs}, heartbeat lost",
            neutral_controls=False,
            disarm=armed and fs_gcs_enable == FS_DISARM,
        )
