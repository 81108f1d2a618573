"""Fence polygons over UDP, the whole loop as real processes (marked ``sitl``).

The bundled ``polygon`` scenario with ``--fence``: the sim serves its exclusion polygon
and its inclusion fence as MAV_CMD_NAV_FENCE_POLYGON_VERTEX_* items (the obstacle
sensor never reports polygons, so the fence is the only way the companion learns of
them); the companion downloads them at connection and the hierarchical policy keeps out
of the polygon and inside the fence through the encounter.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from companion.mavlink.fence import POLYGON_VERTEX_EXCLUSION, POLYGON_VERTEX_INCLUSION
from companion.mavlink.messages import FENCE_ZONE_BASE
from sim_autopilot.testing.faultproxy import TO_CLIENT
from sim_autopilot.testing.rig import Clock, Rig

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(240)]

#: Past the polygon: the target reaches its far side at about t = 92 s.
DURATION_S = 100.0
MSG_ID_MISSION_ITEM_INT = 73


class FencedRig(Rig):
    """The rig with the sim serving its static obstacles as the fence."""

    async def _spawn(self, args: list[str], log_name: str) -> asyncio.subprocess.Process:
        if log_name == "sim.log":
            args = [*args, "--fence"]
        return await super()._spawn(args, log_name)


async def test_the_polygon_scenario_over_udp_with_the_fence_has_no_no_fly_waypoint(
        tmp_path: Path) -> None:
    async with FencedRig(tmp_path, scenario="polygon", duration_s=DURATION_S,
                         clock=Clock(lockstep=True, decision_timeout_s=2.0),
                         companion={"obstacles.use_fence": True}) as rig:
        await rig.start()
        summary = await rig.wait_sim(timeout=200.0)
        items = [m for _, m in rig.messages(TO_CLIENT, MSG_ID_MISSION_ITEM_INT,
                                            delivered=None)]
        decisions = rig.decisions()
    cmds = sorted({int(m["command"]) for m in items})
    assert cmds == [POLYGON_VERTEX_INCLUSION, POLYGON_VERTEX_EXCLUSION], cmds
    # the companion planned against both fence zones (ids from the first item's seq)
    seen = {int(z["id"]) for d in decisions for z in d.get("obstacles") or []}
    assert {FENCE_ZONE_BASE, FENCE_ZONE_BASE + 5} <= seen, seen
    assert summary["nofly_waypoints"] == 0, summary
    assert summary["fence_waypoints"] == 0, summary
    assert summary["min_nofly_clearance_m"] > 0.0, summary
