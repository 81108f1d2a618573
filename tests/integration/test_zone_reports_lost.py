"""A zone whose reports stop while the aircraft is beside it is still avoided.

The companion runs on an in-process bus against a fake autopilot that flies what it is
commanded (the bank as a coordinated turn, the airspeed held at the start's); the
obstacle sensor reports a static zone around the target at 1 Hz, then falls silent for
the rest of the minute. The policy flies without the shield (``guidance.shield``).
Before the zone book kept unseen zones it forgot the zone `obstacles.zone_timeout_s`
after its last report and flew over the target, through it.
"""

from __future__ import annotations

import math

import pytest

from companion.mavlink.messages import quaternion_bank
from companion.testing.fake_autopilot import attitude
from companion.testing.harness import make_config
from companion.testing.harness import on_bus as running
from companion.types import UAVState, Zone

pytestmark = pytest.mark.timeout(240)

G = 9.80665
ZONE = Zone(1, 0.0, 0.0, 80.0, 150.0)  # around the target, which stays at the origin
REPORTED_S = 12  # reports at 0..11 s, then none
RUN_S = 60
SUBSTEPS = 10


def flown(uav: UAVState, bank: float, dt: float) -> UAVState:
    """``uav`` after ``dt`` s of a coordinated turn at ``bank`` (constant airspeed)."""
    course = uav.course + G * math.tan(bank) / uav.speed * dt
    mid = 0.5 * (uav.course + course)
    return UAVState(uav.north + uav.speed * dt * math.cos(mid),
                    uav.east + uav.speed * dt * math.sin(mid), uav.speed, course)


@pytest.mark.parametrize("policy", ["hierarchical", "penalty", "constrained"])
async def test_a_zone_whose_reports_stop_beside_the_aircraft_is_still_avoided(policy: str
                                                                             ) -> None:
    # The shield off: its releases hand the aircraft to ArduPlane's loiter, which this
    # fake does not fly; the policy alone must keep out of a zone it still knows.
    cfg = make_config(**{"guidance.policy": policy, "guidance.shield": False})
    uav = UAVState(-400.0, -60.0, 20.0, 0.0)  # west of the zone, heading north past it
    nofly: list[float] = []
    danger: list[float] = []
    async with running(cfg, heartbeat=True) as (service, ap):
        for k in range(RUN_S):
            t_ms = k * 1000
            if k < REPORTED_S:
                ap.zone(t_ms, ZONE)
            ap.step(t_ms, uav)
            # generous: a first decision may compile the kernels (not a timing test)
            bank = quaternion_bank((await ap.expect(attitude(t_ms), 60.0))["q"])
            for _ in range(SUBSTEPS):
                uav = flown(uav, bank, 1.0 / SUBSTEPS)
                d = math.hypot(uav.north - ZONE.north, uav.east - ZONE.east)
                nofly.append(d - ZONE.r_nofly)
                danger.append(d - ZONE.r_danger)
        last = service.last_record
    assert min(nofly) > 0.0, f"entered the no-fly zone: {min(nofly):.1f} m"
    assert min(danger) > 0.0, f"entered the danger zone: {min(danger):.1f} m"
    assert last is not None and [z.zone_id for z in last.zones] == [1]  # still avoided
