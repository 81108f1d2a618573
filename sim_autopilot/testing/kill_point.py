"""When to kill the companion so that its fallback matters, read from the sim's stream.

The companion's fallback (the safe loiter point it keeps with DO_REPOSITION) is only
tested by a kill at a moment when the autopilot's own fallback would be unsafe: once the
UAV has passed the zone and the straight line back to where GUIDED was entered (its
first position, where ArduPlane's guided waypoint stays) crosses the no-fly zone. Used
by ``tests/system/test_fallback.py`` and the ``sigkill-fallback`` row of
``benchmarks/fault_matrix.py``, so both kill by the same rule.
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

from companion.mavlink import constants as mc
from sim_autopilot.testing.faultproxy import TO_CLIENT
from sim_autopilot.testing.rig import Rig

__all__ = ["EARLIEST_KILL_S", "await_kill_point", "line_back_crosses_nofly", "sim_time"]

#: The reference scenario's UAV has passed the zone by then.
EARLIEST_KILL_S = 100.0
#: The line must pass within this fraction of the no-fly radius of the zone's centre
#: (through its inner half: a clear crossing, not a graze).
INNER_FRACTION = 0.5


def sim_time(rig: Rig) -> float:
    """The sim's time (s) of the newest GLOBAL_POSITION_INT it sent (0 before any)."""
    msgs = rig.messages(TO_CLIENT, mc.MSG_ID_GLOBAL_POSITION_INT, delivered=None)
    return int(msgs[-1][1]["time_boot_ms"]) * 1e-3 if msgs else 0.0


def line_back_crosses_nofly(rig: Rig) -> bool:
    """Whether the segment from the UAV now to its first position (the GUIDED entry
    point) passes within :data:`INNER_FRACTION` of the no-fly radius of the zone's centre."""
    frame = rig.scenario.origin.frame
    pos = rig.messages(TO_CLIENT, mc.MSG_ID_GLOBAL_POSITION_INT, delivered=None)
    zones = rig.messages(TO_CLIENT, mc.MSG_ID_NO_FLY_ZONE, delivered=None)
    if not pos or not zones:
        return False

    def ned(m: Any) -> tuple[float, float]:
        n, e, _ = frame.to_ned(m["lat"] * 1e-7, m["lon"] * 1e-7)
        return n, e

    (an, ae), (bn, be), (cn, ce) = ned(pos[-1][1]), ned(pos[0][1]), ned(zones[-1][1])
    dn, de = bn - an, be - ae
    u = max(0.0, min(1.0, ((cn - an) * dn + (ce - ae) * de) / max(dn * dn + de * de, 1e-9)))
    gap = math.hypot(an + u * dn - cn, ae + u * de - ce)
    return gap < INNER_FRACTION * float(zones[-1][1]["radius_nofly"])


async def await_kill_point(rig: Rig, *, latest_s: float, earliest_s: float = EARLIEST_KILL_S,
                           timeout_s: float = 120.0) -> float:
    """Wait (polling the capture) until the sim time is past ``earliest_s`` and the line
    back crosses the zone; the sim time then. AssertionError if the sim ends, the wall
    time passes ``timeout_s`` or the sim time passes ``latest_s`` first."""
    deadline = time.monotonic() + timeout_s
    while not (sim_time(rig) >= earliest_s and line_back_crosses_nofly(rig)):
        assert time.monotonic() < deadline, rig.log_tail("sim.log")
        assert rig.sim is not None and rig.sim.returncode is None, rig.log_tail("sim.log")
        assert sim_time(rig) < latest_s, "the line back never crossed the zone"
        await asyncio.sleep(0.05)
    return sim_time(rig)
