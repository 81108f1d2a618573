"""The paper's reference scenarios fly as they did before the ArduPlane-like response and wind
existed: a scripted GUIDED flight of each (forced rolls, speed changes, the 3 s lapse into
the autopilot's own loiter) ends in the state pinned here, computed before those models
were added (the autopilot's loiter re-pinned when it became ``AP_L1_Control::update_loiter()``).
A scenario that sets none of ``uav.response``, ``wind`` keeps today's model.
"""

from __future__ import annotations

import math

import pytest

from companion.mavlink import constants as mc
from companion.mavlink.messages import attitude_target_fields, change_speed_params
from sim_autopilot.world.airframe import GuidedAirframe, mode_machine_for
from sim_autopilot.world.scenario import load_scenario
from sim_autopilot.world.world import World


def scripted_flight(name: str, seed: int = 3) -> tuple[float, ...]:
    """(north, east, speed, course, bank) of the vehicle after a 16 s scripted flight."""
    scenario = load_scenario(name)
    world = World(scenario, seed)
    modes = mode_machine_for(world, scenario.uav.speed)
    airframe = GuidedAirframe(world, modes)
    lim = scenario.uav.limits
    for k in range(10):
        bank = math.radians(20.0 if k < 5 else -25.0)
        modes.set_attitude_target(attitude_target_fields(bank, k * 1000), world.time)
        if k in (0, 6):
            target = lim.speed_max if k == 0 else lim.speed_min
            modes.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED,
                          change_speed_params(target, 0.5 * lim.accel_max), world.time)
        airframe.advance_to(k + 1.0)
    airframe.advance_to(16.0)  # the forced roll lapses at 12 s: the autopilot's loiter
    v = world.vehicle
    return v.north, v.east, v.speed, v.course, v.bank


#: The reference's end state: ellipse and fast-obstacle fly the same UAV from the same start.
_REFERENCE_END = (-194.81872546149532, 188.24429212868893, 13.999999999999892,
        -0.5935133228414378, -0.5752615294566953)
PINNED = {
    'corridor': (-54.346640358941315, 59.97278911258292, 13.999999999999892,
        -1.117112098439729, -0.5752615294566956),
    'crossing': (-100.11161115198531, 137.06131001957573, 13.999999999999892,
        -0.768046248040867, -0.5752615294566955),
    'ellipse': _REFERENCE_END,
    'fast-obstacle': _REFERENCE_END,
    'reference': _REFERENCE_END,
    'standoff': (-189.2761372170836, 189.1859820701323, 18.0,
        -0.46569472498021147, -0.6108652381980153),
    'start-inside': (-215.77628163594886, 186.28231147001867, 13.999999999999892,
        -0.5935133228414378, -0.5752615294566958),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_reference_scenarios_fly_as_before(name: str) -> None:
    assert scripted_flight(name) == pytest.approx(PINNED[name], rel=1e-12, abs=1e-9)


def test_the_papers_reference_scenarios_are_pinned() -> None:
    assert set(PINNED) == {"reference", "crossing", "corridor", "ellipse", "fast-obstacle",
                           "start-inside", "standoff"}
