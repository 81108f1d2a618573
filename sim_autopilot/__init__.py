"""ArduPlane-like software autopilot: vehicle dynamics, the simulated world, an
ArduPlane GUIDED command state machine, its MAVLink endpoint, and the in-process
Monte Carlo campaign."""
