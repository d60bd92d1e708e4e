"""MAVLink telemetry messages built from one snapshot of the simulated vehicle.

Field contents as ArduSub's senders in libraries/GCS_MAVLink/GCS_Common.cpp and
ArduSub/GCS_Mavlink.cpp (send_scaled_pressure2 for the Bar30, send_vfr_hud with depth as
negative altitude, send_servo_output_raw port 0, send_rc_channels); HIL_STATE_QUATERNION
is ground truth. Pure functions: no clock, no randomness (the snapshot carries the noise).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.codec import MG_PER_M_S2, hil_state_fields, hil_state_message, int16
from uuv_hil.ardusub.modes import Mode, base_mode, system_status
from uuv_hil.model.kinematics import rotation_from_quaternion
from uuv_hil.model.plant import VehicleState

# ArduSub 4.7.0-dev: major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE_DEV
FLIGHT_SW_VERSION = (4 << 24) | (7 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)
# Health bits of absent sensors read healthy: MAVProxy announces "fence breach" whenever the
# geofence health bit is clear, present or not.
SENSORS_HEALTH = SENSORS | mavlink.MAV_SYS_STATUS_GEOFENCE
TEMPERATURE_CDEG = 1500  # 15 degC water
MAG_FIELD_NED_MGAUSS = np.array([200.0, 0.0, 400.0])


@dataclass(frozen=True)
class Battery:
    voltage_v: float
    current_a: float
    consumed_mah: float
    remaining_pct: int


@dataclass(frozen=True)
class Snapshot:
    """Everything telemetry reports at one instant (sensor noise already drawn)."""

    time_s: float
    state: VehicleState
    mode: Mode
    armed: bool
    failsafe: bool
    pwm: np.ndarray
    channels: np.ndarray
    pilot_gain: float
    depth_m: float  # ArduSub's estimate from the Bar30, positive down
    bar30_pa: float
    internal_baro_pa: float
    imu: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]  # (accel, gyro) x2
    lat_lon_deg: tuple[float, float] | None  # the estimate (home unless has_position); None
    # before the EKF has an origin: no altitude, lat/lon 0, as ArduSub
    home_lat_lon_deg: tuple[float, float]  # the origin of the ground truth's lat/lon
    surface_alt_m: float
    has_position: bool
    battery: Battery
    comm_errors: int
    comm_frames: int
    refused_frames: int = 0
    prearm_ok: bool = True  # SYS_STATUS MAV_SYS_STATUS_PREARM_CHECK health: arming would pass

    @property
    def boot_ms(self) -> int:
        return int(self.time_s * 1000) & 0xFFFFFFFF

    @property
    def usec(self) -> int:
        return int(self.time_s * 1e6)

    @property
    def euler(self) -> np.ndarray:
        e = self.state.eta[3:6].copy()
        e[2] = math.remainder(e[2], 2 * math.pi)
        return e

    @property
    def velocity_ned(self) -> np.ndarray:
        return rotation_from_quaternion(self.state.quaternion) @ self.state.nu[:3]

    @property
    def heading_deg(self) -> float:
        return math.degrees(self.euler[2]) % 360.0


def heartbeat(s: Snapshot) -> list:
    return [
        mavlink.MAVLink_heartbeat_message(
            type=mavlink.MAV_TYPE_SUBMARINE,
            autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode=base_mode(s.mode, s.armed),
            custom_mode=int(s.mode),
            system_status=system_status(s.armed, s.failsafe),
            mavlink_version=3,
        )
    ]


def sys_status(s: Snapshot) -> list:
    total = s.comm_errors + s.comm_frames
    drop = int(10000 * s.comm_errors / total) if total else 0
    # AP_Arming: the pre-arm bit is present and enabled, healthy while the checks pass
    # (QGroundControl's "ready to arm", MAVSDK's is_armable).
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    return [
        mavlink.MAVLink_sys_status_message(
            onboard_control_sensors_present=SENSORS | prearm,
            onboard_control_sensors_enabled=SENSORS | prearm,
            onboard_control_sensors_health=SENSORS_HEALTH | (prearm if s.prearm_ok else 0),
            load=100,
            voltage_battery=int(s.battery.voltage_v * 1000),
            current_battery=int(s.battery.current_a * 100),
            battery_remaining=s.battery.remaining_pct,
            drop_rate_comm=drop,
            errors_comm=min(s.comm_errors, 65535),
            errors_count1=0,
            errors_count2=0,
            errors_count3=0,
            errors_count4=0,
        )
    ]


def _mag(s: Snapshot) -> np.ndarray:
    return rotation_from_quaternion(s.state.quaternion).T @ MAG_FIELD_NED_MGAUSS


def _imu_fields(accel: np.ndarray, gyro: np.ndarray, mag: np.ndarray) -> dict[str, int]:
    mg = accel * MG_PER_M_S2
    mrad = gyro * 1000.0
    fields = {}
    for i, axis in enumerate("xyz"):
        fields[f"{axis}acc"] = int16(mg[i])
        fields[f"{axis}gyro"] = int16(mrad[i])
        fields[f"{axis}mag"] = int16(mag[i])
    return fields


def raw_imu(s: Snapshot) -> list:
    fields = _imu_fields(*s.imu[0], _mag(s))
    return [
        mavlink.MAVLink_raw_imu_message(
            time_usec=s.usec, **fields, id=0, temperature=TEMPERATURE_CDEG
        )
    ]


def scaled_imu2(s: Snapshot) -> list:
    fields = _imu_fields(*s.imu[1], _mag(s))
    return [
        mavlink.MAVLink_scaled_imu2_message(
            time_boot_ms=s.boot_ms, **fields, temperature=TEMPERATURE_CDEG
        )
    ]


def _pressure(message: type, s: Snapshot, pressure_pa: float, temperature_cdeg: int) -> list:
    return [
        message(
            time_boot_ms=s.boot_ms,
            press_abs=pressure_pa / 100.0,
            press_diff=0.0,
            temperature=temperature_cdeg,
            temperature_press_diff=0,
        )
    ]


def scaled_pressure(s: Snapshot) -> list:
    """Baro instance 0: the flight controller's own sensor inside the dry enclosure."""
    return _pressure(mavlink.MAVLink_scaled_pressure_message, s, s.internal_baro_pa, 2500)


def scaled_pressure2(s: Snapshot) -> list:
    """Baro instance 1: the Bar30 in the water (ArduSub's depth sensor)."""
    return _pressure(mavlink.MAVLink_scaled_pressure2_message, s, s.bar30_pa, TEMPERATURE_CDEG)


def servo_output_raw(s: Snapshot) -> list:
    """The 16 outputs as SRV_Channel's uint16 pulses: an int16 parameter below 0 (a
    SERVOn_TRIM, MOT_PWM_MIN) wraps as C's conversion does."""
    pwm = [int(p) & 0xFFFF for p in s.pwm[:16]] + [0] * (16 - min(len(s.pwm), 16))
    servos = {f"servo{i + 1}_raw": pwm[i] for i in range(16)}
    return [
        mavlink.MAVLink_servo_output_raw_message(time_usec=s.usec & 0xFFFFFFFF, port=0, **servos)
    ]


def rc_channels(s: Snapshot) -> list:
    chans = {f"chan{i + 1}_raw": int(s.channels[i]) for i in range(18)}
    return [
        mavlink.MAVLink_rc_channels_message(time_boot_ms=s.boot_ms, chancount=18, **chans, rssi=255)
    ]


# GCS_MAVLINK_Sub::send_info's named values, in its order. PilotGain (None here) is the
# joystick gain; the imitation has nothing behind the others, sent at SITL's values with
# sub.parm: no camera mount or lights output (0.5 is their centre), no tether turns, input
# hold and roll/pitch mode off, no SURFTRAK rangefinder target (-1 cm).
NAMED_VALUES = (
    (b"CamTilt", 0.5),
    (b"CamPan", 0.5),
    (b"TetherTrn", 0.0),
    (b"Lights1", 0.5),
    (b"Lights2", 0.5),
    (b"PilotGain", None),
    (b"InputHold", 0.0),
    (b"RollPitch", 0.0),
    (b"RFTarget", -0.01),
)


def named_value_float(s: Snapshot) -> list:
    """ArduSub's named values; REFUSED (frames refused by signing or sysid enforcement) once any."""
    values = [(name, s.pilot_gain if value is None else value) for name, value in NAMED_VALUES]
    if s.refused_frames:
        values.append((b"REFUSED", float(s.refused_frames)))
    return [
        mavlink.MAVLink_named_value_float_message(time_boot_ms=s.boot_ms, name=name, value=value)
        for name, value in values
    ]


def _origin_fields(s: Snapshot) -> tuple[int, int, float]:
    """lat, lon (1e-7 deg) and altitude MSL (m): zeros before the EKF has an origin."""
    if s.lat_lon_deg is None:
        return 0, 0, 0.0
    lat, lon = s.lat_lon_deg
    return round(lat * 1e7), round(lon * 1e7), s.surface_alt_m - s.depth_m


def global_position_int(s: Snapshot) -> list:
    lat, lon, alt_m = _origin_fields(s)
    v = s.velocity_ned * 100.0 if s.has_position else np.zeros(3)
    return [
        mavlink.MAVLink_global_position_int_message(
            time_boot_ms=s.boot_ms,
            lat=lat,
            lon=lon,
            alt=round(alt_m * 1000),
            relative_alt=round(-s.depth_m * 1000),
            vx=int16(v[0]),
            vy=int16(v[1]),
            vz=int16(v[2]),
            hdg=round(s.heading_deg * 100) % 36000,
        )
    ]


def local_position_ned(s: Snapshot) -> list:
    if not s.has_position or s.lat_lon_deg is None:
        return []
    x, y, z = s.state.eta[:3]
    v = s.velocity_ned
    return [
        mavlink.MAVLink_local_position_ned_message(
            time_boot_ms=s.boot_ms, x=x, y=y, z=z, vx=v[0], vy=v[1], vz=v[2]
        )
    ]


def system_time(s: Snapshot) -> list:
    # No GPS, so no UTC: ArduPilot sends time_unix_usec = 0 until it has one.
    return [mavlink.MAVLink_system_time_message(time_unix_usec=0, time_boot_ms=s.boot_ms)]


def ahrs(s: Snapshot) -> list:
    return [
        mavlink.MAVLink_ahrs_message(
            omegaIx=0.0,
            omegaIy=0.0,
            omegaIz=0.0,
            accel_weight=0.0,
            renorm_val=0.0,
            error_rp=0.0,
            error_yaw=0.0,
        )
    ]


def battery_status(s: Snapshot) -> list:
    b = s.battery
    return [
        mavlink.MAVLink_battery_status_message(
            id=0,
            battery_function=mavlink.MAV_BATTERY_FUNCTION_ALL,
            type=mavlink.MAV_BATTERY_TYPE_LION,
            temperature=32767,
            voltages=[int(b.voltage_v * 1000)] + [65535] * 9,
            current_battery=int(b.current_a * 100),
            current_consumed=int(b.consumed_mah),
            energy_consumed=-1,
            battery_remaining=b.remaining_pct,
        )
    ]


def attitude(s: Snapshot) -> list:
    roll, pitch, yaw = s.euler
    p, q, r = s.state.nu[3:]
    return [
        mavlink.MAVLink_attitude_message(
            time_boot_ms=s.boot_ms,
            roll=roll,
            pitch=pitch,
            yaw=yaw,
            rollspeed=p,
            pitchspeed=q,
            yawspeed=r,
        )
    ]


def ahrs2(s: Snapshot) -> list:
    roll, pitch, yaw = s.euler
    lat, lon, alt_m = _origin_fields(s)
    return [mavlink.MAVLink_ahrs2_message(roll, pitch, yaw, altitude=alt_m, lat=lat, lng=lon)]


def vfr_hud(s: Snapshot) -> list:
    v = s.velocity_ned
    throttle = round(abs(s.channels[2] - 1500) / 4.0)
    return [
        mavlink.MAVLink_vfr_hud_message(
            airspeed=0.0,
            groundspeed=float(np.hypot(v[0], v[1])) if s.has_position else 0.0,
            heading=int(s.heading_deg) % 360,
            throttle=min(throttle, 100),
            alt=-s.depth_m if s.lat_lon_deg is not None else 0.0,  # Sub::get_alt_msl()
            climb=-float(v[2]),
        )
    ]


def attitude_quaternion(s: Snapshot) -> list:
    q = s.state.quaternion
    p, qr, r = s.state.nu[3:]
    return [
        mavlink.MAVLink_attitude_quaternion_message(
            time_boot_ms=s.boot_ms,
            q1=q[0],
            q2=q[1],
            q3=q[2],
            q4=q[3],
            rollspeed=p,
            pitchspeed=qr,
            yawspeed=r,
            repr_offset_q=[0.0, 0.0, 0.0, 0.0],
        )
    ]


def hil_state_quaternion(s: Snapshot) -> list:
    """Ground truth: position from the plant, not from the (GPS-free) estimate."""
    st = s.state
    fields = hil_state_fields(
        s.usec,
        st.quaternion.tolist(),
        st.nu[3:].tolist(),
        st.eta[:3].tolist(),
        s.velocity_ned.tolist(),
        st.nu_dot[:3].tolist(),
        s.home_lat_lon_deg,
        s.surface_alt_m,
    )
    return [hil_state_message(fields)]


def autopilot_version(s: Snapshot) -> list:
    return [
        mavlink.MAVLink_autopilot_version_message(
            capabilities=CAPABILITIES,
            flight_sw_version=FLIGHT_SW_VERSION,
            middleware_sw_version=0,
            os_sw_version=0,
            board_version=0,
            flight_custom_version=[0] * 8,
            middleware_custom_version=[0] * 8,
            os_custom_version=[0] * 8,
            vendor_id=0,
            product_id=0,
            uid=0,
        )
    ]


BUILDERS: dict[int, Callable[[Snapshot], list]] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink.MAVLINK_MSG_ID_RAW_IMU: raw_imu,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU2: scaled_imu2,
    mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE: scaled_pressure,
    mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE2: scaled_pressure2,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    mavlink.MAVLINK_MSG_ID_RC_CHANNELS: rc_channels,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: named_value_float,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mavlink.MAVLINK_MSG_ID_AHRS: ahrs,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink.MAVLINK_MSG_ID_AHRS2: ahrs2,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: hil_state_quaternion,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}
