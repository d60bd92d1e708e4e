"""A third-party lockstep controller in plain pymavlink (docs/lockstep.md): depth hold.

Holds the thesis vehicle at depth 0 with its bottom thrusters U3 (0.145 m ahead of the CG)
and U4 (0.135 m behind), 51.48 N full scale: the lift F = W - B + m (9 z + 6 w), split so
that it makes no pitch moment. In one shell:
    uuv-hil run configs/scenarios/thesis/pd_thrusters_case1.toml --controller external
and in another:  python examples/lockstep_controller.py [udpout:127.0.0.1:14560]
"""

import sys

from pymavlink import mavutil

mav = mavutil.mavlink
link = mavutil.mavlink_connection(
    sys.argv[1] if len(sys.argv) > 1 else "udpout:127.0.0.1:14560", source_system=255
)
z = w = 0.0
while True:
    msg = link.recv_match(
        type=["HEARTBEAT", "LOCAL_POSITION_NED", "HIL_STATE_QUATERNION"], blocking=True, timeout=1.0
    )
    if msg is None or msg.get_type() == "HEARTBEAT":  # say we are here; arm when disarmed
        link.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if msg is not None and not msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED:
            link.mav.command_long_send(msg.get_srcSystem(), 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    elif msg.get_type() == "LOCAL_POSITION_NED":  # comes just before the tick's state
        z, w = msg.z, msg.vz
    else:  # HIL_STATE_QUATERNION: one tick; answer it, echoing its time_usec
        lift = (76.678 + (27.385 + 21.373) * (9.0 * z + 6.0 * w)) / 51.48
        controls = [0.0, 0.0, lift * 0.135 / 0.28, lift * 0.145 / 0.28] + [0.0] * 12
        link.mav.hil_actuator_controls_send(msg.time_usec, controls, 128, 1)
