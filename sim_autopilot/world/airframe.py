"""The simulated aircraft as a client sees it: the world's vehicle flown by the
ArduPlane-like GUIDED mode machine.

Both the MAVLink runner and the in-process campaign advance time through
:class:`GuidedAirframe`, so a setpoint has the same effect on either path, and both
build the machine with :func:`mode_machine_for`: ArduPlane's parameter defaults with the
scenario's overrides on top (:meth:`Scenario.autopilot_overrides`,
:mod:`sim_autopilot.autopilot.params`).
"""

from __future__ import annotations

from companion.mavlink.messages import f32
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.autopilot.navigation import NavState
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.vehicle.dynamics import ArduPlaneTuning
from sim_autopilot.world.world import World

_EPS = 1e-9


def mode_machine_for(
    world: World, initial_airspeed: float | None = None, *, system_id: int = 1
) -> GuidedModeMachine:
    """The GUIDED mode machine of ``world``'s vehicle.

    Parameters: ArduPlane's defaults, the simulator's own (``SIM_ROLL_TC``,
    ``SIM_ACCEL_MAX`` from the airframe; ``SYSID_THISMAV``), then the scenario's
    ``autopilot_params``. ``initial_airspeed`` is the airspeed demand the sim starts
    with (the speed it was flying when it "entered" GUIDED; None = AIRSPEED_CRUISE);
    the first mode change resets it to AIRSPEED_CRUISE, as ``Mode::enter()`` does.
    """
    params = autopilot_params(
        world.scenario.autopilot_overrides(),
        SYSID_THISMAV=system_id,
        SIM_ROLL_TC=world.vehicle.roll_time_constant,
        SIM_ACCEL_MAX=world.limits.accel_max,
    )
    return GuidedModeMachine(params, frame=world.scenario.origin.frame,
                             initial_airspeed=initial_airspeed,
                             reposition_radius=world.scenario.reposition_radius)


def nav_state(world: World) -> NavState:
    """What the autopilot's navigation sees of the world's vehicle: the ground track
    (course and ground speed, what ``AP_AHRS::groundspeed_vector()`` gives), the true
    airspeed and heading (equal to them in calm air), the scenario's altitude above home."""
    v = world.vehicle
    return NavState(v.north, v.east, v.course, v.speed, world.scenario.uav.altitude_m,
                    airspeed=v.airspeed, heading=v.heading)


class GuidedAirframe:
    """Integrates the world, re-evaluating the GUIDED demands at the mode's own events
    (forced-roll expiry; the 10 Hz navigation and fence ticks while they run)."""

    def __init__(self, world: World, modes: GuidedModeMachine) -> None:
        self.world = world
        self.modes = modes

    def advance_to(self, t_end: float) -> None:
        """Integrate to ``t_end``, splitting at the mode machine's events inside it."""
        world = self.world
        while world.time < t_end - _EPS:
            self.apply_setpoint()
            event = self.modes.next_event()
            seg_end = event if world.time + _EPS < event < t_end - _EPS else t_end
            world.advance(seg_end - world.time)
            self.on_segment()
        self.apply_setpoint()

    def apply_setpoint(self) -> None:
        sp = self.modes.update(self.world.time, nav_state(self.world))
        vehicle = self.world.vehicle
        roll_tc = self.modes.params.value("SIM_ROLL_TC")
        if roll_tc != f32(vehicle.roll_time_constant):  # changed by PARAM_SET
            vehicle.roll_time_constant = max(0.0, roll_tc)
        if vehicle.tuning is not None:  # uav.response: arduplane, tuned live by PARAM_SET
            vehicle.tuning = ArduPlaneTuning.from_params(self.modes.params.value)
        vehicle.command_bank(sp.bank)
        vehicle.command_speed(sp.airspeed, sp.accel)  # an airspeed, as ArduPlane's

    def on_segment(self) -> None:
        """Hook called after each integrated segment (the runner records truth here)."""
