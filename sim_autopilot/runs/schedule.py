"""The sensor cadence of every sim run: what is published at each decision step, and
when the radar reports.

For decision step k at autopilot time t = k T: the radar measurements due by t (taken
at their own instants), the zones in obstacle-sensor range, then the UAV position,
which is what triggers the companion's decision; the position is counted as a
waypoint. The lockstep runner publishes to its MAVLink endpoint, the in-process
campaign to :class:`sim_autopilot.runs.inprocess.SimVehicle`; both then advance the world
by T, so a lockstep run and an in-process run of one seed see the same world.

In real time (:meth:`DecisionSchedule.tick`, called at every physics step) the zones
are published and the waypoint counted at each decision instant, and the radar reports
at its own period; the position goes out with the telemetry streams.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Protocol

from companion.types import RadarMeasurement, Zone
from sim_autopilot.world.world import World

__all__ = ["DecisionSchedule", "Publisher"]

_EPS = 1e-9


class Publisher(Protocol):
    """Where a decision step's sensor data goes."""

    def publish_radar(self, measurement: RadarMeasurement) -> None: ...

    def publish_zones(self, zones: Sequence[Zone]) -> None: ...

    def publish_position(self) -> None: ...


class DecisionSchedule:
    """The decision instants of a scenario and what is published at each."""

    def __init__(self, world: World, period: float) -> None:
        self.world = world
        self.period = period
        self._radar_period = world.scenario.radar.period_s
        self._next_radar = 0.0
        self._next_step = 0.0  # real time: the next decision instant
        self.steps = math.floor(world.scenario.duration_s / period + _EPS)

    def instants(self) -> Iterator[float]:
        """t = k T for every decision step k of the scenario."""
        for k in range(self.steps):
            yield round(k * self.period, 9)

    def publish(self, t: float, out: Publisher) -> None:
        """Publish step ``t``'s radar, zones and position to ``out``; count the waypoint."""
        world = self.world
        while self._next_radar <= t + _EPS:
            if self._next_radar < t - _EPS:
                self._next_radar = t  # (radar slower than physics start-up: align)
            out.publish_radar(world.radar_measurement())
            self._next_radar = round(self._next_radar + self._radar_period, 9)
        out.publish_zones(world.reported_zones())
        out.publish_position()
        world.record_waypoint()

    def tick(self, out: Publisher) -> None:
        """Real time, at the world's current time: at a decision instant the zones to
        ``out`` and the waypoint counted; when the radar is due, one measurement."""
        world = self.world
        now = world.time
        if now >= self._next_step - _EPS:
            out.publish_zones(world.reported_zones())
            world.record_waypoint()
            self._next_step = round(self._next_step + self.period, 9)
        if now >= self._next_radar - _EPS:
            out.publish_radar(world.radar_measurement())
            self._next_radar = round(self._next_radar + self._radar_period, 9)
