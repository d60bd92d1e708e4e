"""Hardware-in-the-loop runs: the simulator side of the MAVLink lockstep handshake."""
