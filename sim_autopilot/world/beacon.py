"""The target's GPS beacon, played by the sim (scenario ``target.beacon``).

:class:`BeaconPlayer` makes the beacon's GLOBAL_POSITION_INT: the target's true
position with white noise of ``std_m`` per axis (its own random stream, so adding a
beacon changes no other draw of the run), its ground velocity, and ``time_boot_ms`` on
the beacon's own boot clock, ``clock_offset_s`` ahead of the autopilot's. Reports go
out at the instants ``k / rate_hz``, each when the world first reaches it: at the
physics rate in a free-running sim, at the decision instants in a lockstep or
in-process run (there at most one per step, taken at the step's time, as the radar's
measurements are). Over MAVLink the endpoint sends it from the beacon's system id, as
the autopilot relays a broadcast message of another system
(``MAVLink_routing::check_and_forward()``, ``libraries/GCS_MAVLink/MAVLink_routing.cpp``);
in-process, :class:`~sim_autopilot.runs.inprocess.SimVehicle` decodes the same fields.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from companion.mavlink.messages import global_position_int
from companion.types import UAVState
from companion.vehicle.beacon import TargetSection
from sim_autopilot.world.scenario import Beacon
from sim_autopilot.world.world import World

__all__ = ["BEACON_STREAM", "BeaconPlayer", "target_settings"]

#: Mixed into the run's seed for the beacon's noise stream.
BEACON_STREAM = 0xBEAC0
_EPS = 1e-9


class BeaconPlayer:
    """The beacon of ``world``'s target (see the module docstring)."""

    def __init__(self, world: World, spec: Beacon) -> None:
        self.world = world
        self.spec = spec
        self.frame = world.scenario.origin.frame
        self._rng = np.random.default_rng(np.random.SeedSequence([world.seed, BEACON_STREAM]))
        self._k = 0  # the next report instant is k / rate_hz

    @property
    def sysid(self) -> int:
        return self.spec.sysid

    def due(self) -> dict[str, Any] | None:
        """GLOBAL_POSITION_INT fields of a report due by the world's time, or None."""
        t = self.world.time
        period = 1.0 / self.spec.rate_hz
        if t + _EPS < self._k * period:
            return None
        self._k = int((t + _EPS) / period) + 1  # missed instants are not sent twice
        target = self.world.target
        n, e = target.position + self._rng.standard_normal(2) * self.spec.std_m
        vn, ve = (float(v) for v in target.state[2:4])
        state = UAVState(float(n), float(e), float(np.hypot(vn, ve)), float(np.arctan2(ve, vn)))
        stamp_ms = round((t + self.spec.clock_offset_s) * 1000.0)
        return global_position_int(state, self.frame, stamp_ms, 0.0)


def target_settings(spec: Beacon) -> TargetSection:
    """The companion's ``target`` section for a scenario's beacon: source ``beacon``,
    its system id, and its noise as the configured accuracy (the lockstep demo's
    config says the same: ``companion.demo.scenario_overrides``)."""
    return TargetSection(source="beacon", beacon_system_id=spec.sysid,
                         beacon_std_m=spec.std_m)
