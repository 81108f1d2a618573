"""The companion's own fallback, the whole loop as real processes (marked ``sitl``).

The reference scenario for 260 s; the companion is SIGKILLed once the UAV has passed the
zone (t >= 100 s) and the straight line back to where GUIDED was entered (the start)
crosses the no-fly zone (through its inner half), as read from the sim's own stream.
ArduPlane (the sim) then drops the forced roll after 3 s and flies to its guided
waypoint: with ``fallback.reposition`` (the default) the safe loiter point near the
target the companion kept there, clear of the zone; without it the GUIDED entry point,
back across the zone (deep into its danger zone, and through or metres past its no-fly
core, as the turn about falls).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from companion.mavlink import constants as mc
from sim_autopilot.testing.faultproxy import TO_SERVER
from sim_autopilot.testing.kill_point import await_kill_point
from sim_autopilot.testing.rig import Clock, Rig

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(240)]

DURATION_S = 260.0
#: Lockstep, so the kill lands on the same decision every time; a short decision
#: timeout, so the 144 s without a companion pass quickly.
CLOCK = Clock(lockstep=True, decision_timeout_s=0.25)


async def run_kill(workdir: Path, *, reposition: bool) -> tuple[Rig, dict[str, Any]]:
    """The kill run; the rig (for its capture) and the sim's summary."""
    async with Rig(workdir, duration_s=DURATION_S, clock=CLOCK,
                   companion={"fallback.reposition": reposition}) as rig:
        await rig.start()
        await await_kill_point(rig, latest_s=DURATION_S - 60.0)
        rig.kill_companion()
        await rig.companions[0].wait()
        summary = await rig.wait_sim(timeout=60 + DURATION_S * (CLOCK.decision_timeout_s + 0.5))
        return rig, summary


def repositions(rig: Rig) -> list[Any]:
    return [m for _, m in rig.messages(TO_SERVER, mc.MSG_ID_COMMAND_INT, delivered=None)
            if int(m["command"]) == mc.MAV_CMD_DO_REPOSITION]


async def test_companion_killed_over_the_zone_loiters_clear_of_it(tmp_path: Path) -> None:
    rig, s = await run_kill(tmp_path / "on", reposition=True)
    assert s["sim_time_s"] == pytest.approx(DURATION_S)
    sent = repositions(rig)
    # The target drives 15 m/s and a point moved by 30 m (half the loiter radius) is sent:
    # one every 2 s or so, not one per decision.
    assert sent and len(sent) <= DURATION_S / 2
    assert all(m["frame"] == mc.MAV_FRAME_GLOBAL_INT and m["param1"] == -1.0 for m in sent)
    print("fallback on:", s["nofly_waypoints"], s["min_nofly_clearance_m"],
          s["min_danger_clearance_m"])
    assert s["nofly_waypoints"] == 0
    assert s["min_nofly_clearance_m"] > 0.0
    assert s["min_danger_clearance_m"] > -1.0  # the loiter point keeps the danger zone too


async def test_without_the_fallback_the_autopilot_flies_back_through_the_zone(
        tmp_path: Path) -> None:
    """The control: ArduPlane's own way back (the turn about, then to its loiter circle
    about the entry point) crosses the zone. Whether it clips the no-fly core or passes
    it by metres depends on the turn (the straight line back crosses the core's inner
    half, the flown path is offset by the turn and the loiter circle's tangent); it
    always goes deep into the danger zone, which the fallback keeps out of."""
    rig, s = await run_kill(tmp_path / "off", reposition=False)
    assert not repositions(rig)
    print("fallback off:", s["nofly_waypoints"], s["min_nofly_clearance_m"],
          s["min_danger_clearance_m"])
    assert s["min_danger_clearance_m"] < -10.0
