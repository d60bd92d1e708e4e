"""MAVLink links to the ArduSub vehicle: UDP endpoints, an in-process link, and a router.

Every raw frame in and out passes `on_frame(direction, raw, time_s)` with direction
"to_vehicle" or "from_vehicle", so a logger can record both directions.
"""
