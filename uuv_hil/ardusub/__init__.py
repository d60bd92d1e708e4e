"""ArduSub imitation: the vehicle as ArduSub shows it on MAVLink, without sockets or clocks.

Time is always passed in as simulated seconds, so tests and lockstep runs are deterministic.
Imports point model <- ardusub <- transport/commands.
"""
