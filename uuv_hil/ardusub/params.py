"""A typed, range-checked subset of ArduSub's parameters.

Names, defaults and ranges from ArduSub/Parameters.cpp, AP_Motors6DOF/AP_MotorsMulticopter,
AC_AttitudeControl, AC_PosControl and GCS_MAVLink's SRn_ groups. The onboard loop gains
are tuned for this simulator's plant (see docs/ardusub.md), not copied.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.vehicle import Vehicle
from uuv_hil.ardusub.streams import N_STREAM_PARAM_SETS, STREAM_GROUPS

# SERVOn_FUNCTION values: Motor1..8 = 33..40, Motor9..12 = 82..85, RCIN1..16 = 51..66.
SERVO_FUNCTION_RCIN1 = 51
SERVO_FUNCTION_RCIN16 = 66
MAX_THRUSTERS = 12


def motor_function(index: int) -> int:
    """SERVOn_FUNCTION value of motor `index` (0-based)."""
    return 33 + index if index < 8 else 82 + index - 8


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default, inclusive range, integer or float, and whether GCS may set it."""

    name: str
    default: float
    minimum: float
    maximum: float
    integer: bool = False
    read_only: bool = False

    @property
    def mav_type(self) -> int:
        if not self.integer:
            return mavlink.MAV_PARAM_TYPE_REAL32
        if self.minimum >= -128 and self.maximum <= 127:
            return mavlink.MAV_PARAM_TYPE_INT8
        if self.minimum >= -32768 and self.maximum <= 32767:
            return mavlink.MAV_PARAM_TYPE_INT16
        return mavlink.MAV_PARAM_TYPE_INT32


class ParamRefusedError(ValueError):
    """A PARAM_SET that ArduSub would not apply (read-only or out of range)."""


def _gains() -> list[ParamSpec]:
    specs = [ParamSpec(f"ATC_ANG_{axis}_P", 6.0, 0.0, 20.0) for axis in ("RLL", "PIT", "YAW")]
    for axis, p, i, d in (("RLL", 0.3, 0.1, 0.01), ("PIT", 0.3, 0.1, 0.01), ("YAW", 0.3, 0.1, 0.0)):
        specs += [
            ParamSpec(f"ATC_RAT_{axis}_P", p, 0.0, 2.0),
            ParamSpec(f"ATC_RAT_{axis}_I", i, 0.0, 2.0),
            ParamSpec(f"ATC_RAT_{axis}_D", d, 0.0, 0.5),
            ParamSpec(f"ATC_RAT_{axis}_IMAX", 0.5, 0.0, 1.0),
        ]
    return [
        *specs,
        ParamSpec("PSC_POSZ_P", 1.0, 0.0, 10.0),
        ParamSpec("PSC_VELZ_P", 3.0, 0.0, 20.0),
        ParamSpec("PSC_VELZ_I", 1.5, 0.0, 20.0),
        ParamSpec("PSC_VELZ_IMAX", 0.6, 0.0, 1.0),
    ]


def param_specs(vehicle: Vehicle) -> list[ParamSpec]:
    """The parameter table of one vehicle, in PARAM_VALUE index order."""
    n = min(vehicle.n_thrusters, MAX_THRUSTERS)
    specs = [
        ParamSpec("SYSID_THISMAV", 1, 1, 255, integer=True, read_only=True),
        ParamSpec("SYSID_MYGCS", 255, 1, 255, integer=True),
        # ArduPilot's default is 0 (only pilot input is checked); the simulator enforces.
        ParamSpec("SYSID_ENFORCE", 1, 0, 1, integer=True),
        ParamSpec("FRAME_CONFIG", vehicle.frame_config, 0, 7, integer=True, read_only=True),
        ParamSpec("ARMING_CHECK", 1, 0, 1, integer=True),
        ParamSpec("FS_PILOT_INPUT", 2, 0, 2, integer=True),
        ParamSpec("FS_PILOT_TIMEOUT", 3.0, 0.1, 3.0),
        ParamSpec("FS_GCS_ENABLE", 2, 0, 4, integer=True),
        ParamSpec("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0),
        ParamSpec("BARO_SPEC_GRAV", 1.0, 0.98, 1.05),
        ParamSpec("JS_GAIN_DEFAULT", 0.5, 0.1, 1.0),
        ParamSpec("MOT_PWM_MIN", 1100, 1000, 1500, integer=True),
        ParamSpec("MOT_PWM_MAX", 1900, 1500, 2000, integer=True),
        ParamSpec("MOT_FV_CPLNG_K", 1.0, 0.0, 1.5),
        ParamSpec("ACRO_RP_P", 4.5, 1.0, 10.0),
        ParamSpec("ACRO_YAW_P", 4.5, 1.0, 10.0),
        ParamSpec("ANGLE_MAX", 8000, 1000, 8000, integer=True),
        ParamSpec("PILOT_SPEED_UP", 50, 10, 500, integer=True),
        ParamSpec("PILOT_SPEED_DN", 50, 10, 500, integer=True),
        ParamSpec("BATT_CAPACITY", 18000, 0, 100000, integer=True),
        *_gains(),
    ]
    specs += [
        ParamSpec(f"SERVO{i + 1}_FUNCTION", motor_function(i), 0, 94, integer=True)
        for i in range(n)
    ]
    specs += [
        ParamSpec(f"SR{link}_{group}", default_hz, 0, 50, integer=True)
        for link in range(N_STREAM_PARAM_SETS)
        for group, (_, _, default_hz) in STREAM_GROUPS.items()
    ]
    return specs


class Parameters:
    """Parameter values by name, with ArduSub's range and read-only checks on set."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self.specs = {s.name: s for s in specs}
        self.names = [s.name for s in specs]
        self._values = {s.name: float(s.default) for s in specs}

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def index(self, name: str) -> int:
        return self.names.index(name)

    def set(self, name: str, value: float) -> float:
        """Apply a GCS PARAM_SET; returns the stored value (integers rounded)."""
        spec = self.specs[name]
        if spec.read_only:
            raise ParamRefusedError(f"{name} is read-only")
        if not spec.minimum <= value <= spec.maximum:
            raise ParamRefusedError(f"{name} {value:g} outside {spec.minimum:g}..{spec.maximum:g}")
        stored = float(round(value)) if spec.integer else float(value)
        self._values[name] = stored
        return stored

    def set_internal(self, name: str, value: float) -> None:
        """Set a value the firmware itself changes (e.g. SRn_ rates on REQUEST_DATA_STREAM)."""
        spec = self.specs[name]
        self._values[name] = float(min(max(value, spec.minimum), spec.maximum))
