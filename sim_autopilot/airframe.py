"""The simulated aircraft as a client sees it: the world's vehicle flown by the
ArduPlane-like GUIDED mode machine.

Both the MAVLink runner and the in-process campaign advance time through
:class:`GuidedAirframe`, so a setpoint has the same effect on either path.
"""

from __future__ import annotations

from sim_autopilot.modes import GuidedModeMachine, ModeLimits
from sim_autopilot.world import World

_EPS = 1e-9


def mode_machine_for(world: World, cruise_airspeed: float) -> GuidedModeMachine:
    """A GUIDED mode machine with the world's vehicle limits, flying at its current speed."""
    lim = world.limits
    return GuidedModeMachine(
        ModeLimits(
            roll_limit=lim.bank_max,
            airspeed_min=lim.speed_min,
            airspeed_max=lim.speed_max,
            airspeed_cruise=cruise_airspeed,
            accel_max=lim.accel_max,
        ),
        initial_airspeed=world.vehicle.speed,
    )


class GuidedAirframe:
    """Integrates the world, re-evaluating the GUIDED demands at the mode's own events."""

    def __init__(self, world: World, modes: GuidedModeMachine) -> None:
        self.world = world
        self.modes = modes

    def advance_to(self, t_end: float) -> None:
        """Integrate to ``t_end``, splitting at the forced-roll timeout if it falls inside."""
        world = self.world
        while world.time < t_end - _EPS:
            self.apply_setpoint()
            event = self.modes.next_event()
            seg_end = event if world.time + _EPS < event < t_end - _EPS else t_end
            world.advance(seg_end - world.time)
            self.on_segment()
        self.apply_setpoint()

    def apply_setpoint(self) -> None:
        sp = self.modes.update(self.world.time, self.world.vehicle.speed)
        self.world.vehicle.command_bank(sp.bank)
        # No wind in the simulated world: the airspeed demand is the ground-speed demand.
        self.world.vehicle.command_speed(sp.airspeed, sp.accel)

    def on_segment(self) -> None:
        """Hook called after each integrated segment (the runner records truth here)."""
