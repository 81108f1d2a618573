"""The simulated world: vehicle, target, obstacles, radar and obstacle sensor, metrics
(the target's truth in :mod:`~sim_autopilot.world.target`, the scoring in
:mod:`~sim_autopilot.world.scoring`).

Every random draw comes from the run's seed through independent streams (initial
perturbations, target noise, radar noise), so two policies flown with the same seed
meet the same perturbations and the same noise sequence (common random numbers,
as Table I pairs its runs).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from companion.maths.angles import wrap_pi
from companion.types import RadarMeasurement, UAVState, Zone
from companion.zones import danger_shape, nofly_shape
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.vehicle import DYNAMICS
from sim_autopilot.vehicle.dynamics import ArduPlaneTuning, VehicleDynamics, VehicleSetup
from sim_autopilot.world.nav_error import NavigationError, navigation_rng
from sim_autopilot.world.scenario import Scenario
from sim_autopilot.world.scoring import ClearanceZone, RunMetrics
from sim_autopilot.world.target import TargetTruth
from sim_autopilot.world.wind import WindField, wind_rng


def arduplane_tuning(scenario: Scenario) -> ArduPlaneTuning:
    """The roll and TECS tuning from ArduPlane's defaults under the scenario's
    ``autopilot_params``."""
    return ArduPlaneTuning.from_params(autopilot_params(scenario.autopilot_overrides()).value)


class World:
    """Scenario truth advanced at the physics rate, with its sensors and metrics."""

    def __init__(self, scenario: Scenario, seed: int, physics_rate_hz: float = 50.0,
                 roll_time_constant: float = 0.0) -> None:
        self.scenario = scenario
        self.seed = seed
        self.physics_dt = 1.0 / physics_rate_hz
        ss = np.random.SeedSequence(seed)
        init_rng, target_rng, radar_rng = (np.random.default_rng(s) for s in ss.spawn(3))
        self._radar_rng = radar_rng
        rnd = scenario.randomize
        u = scenario.uav
        # Python floats from here on: numpy scalars would make every physics step slow.
        dn, de = (float(x) for x in init_rng.standard_normal(2) * rnd.uav_position_std_m)
        start = UAVState(u.north + dn, u.east + de, u.speed, wrap_pi(math.radians(u.heading_deg)))
        self.limits = u.limits.to_limits()
        self.wind = WindField(scenario.wind, wind_rng(seed), altitude_m=u.altitude_m,
                              airspeed=u.speed)
        self.vehicle: VehicleDynamics = DYNAMICS[u.dynamics].from_setup(VehicleSetup(
            start, self.limits, frame=scenario.origin.frame, altitude_m=u.altitude_m,
            airframe=u.airframe, wind=self.wind.velocity, roll_time_constant=roll_time_constant,
            tuning=arduplane_tuning(scenario), response=u.response))
        self.navigation = NavigationError(scenario.navigation, navigation_rng(seed))
        self.zones: list[Zone] = []
        for i, ob in enumerate(scenario.obstacles):
            on, oe = (float(x) for x in init_rng.standard_normal(2) * rnd.obstacle_position_std_m)
            self.zones.append(ob.to_zone(i + 1, on, oe))
        self.target = TargetTruth(scenario, target_rng)
        self.time = 0.0
        self._detected: set[int] = set()
        self.metrics = RunMetrics()
        self._shapes = [(z, nofly_shape(z), danger_shape(z)) for z in self.zones]
        self._clearance = [ClearanceZone(z, nofly, danger) for z, nofly, danger in self._shapes]
        self._sample_clearance()
        self._update_detection()

    # -- truth ------------------------------------------------------------------
    @property
    def uav(self) -> UAVState:
        return self.vehicle.state

    @property
    def reported_uav(self) -> UAVState:
        """The UAV state as the autopilot reports it: the truth plus the scenario's
        navigation error (:mod:`sim_autopilot.world.nav_error`)."""
        return self.navigation.reported(self.vehicle.state)

    def zone_now(self, zone: Zone) -> Zone:
        """The zone with its centre moved to the current time."""
        c = zone.centre_at(self.time)
        return replace(zone, north=float(c[0]), east=float(c[1]), time=self.time)

    @property
    def finished(self) -> bool:
        return self.time >= self.scenario.duration_s - 1e-9

    # -- time -------------------------------------------------------------------
    def advance(self, duration: float) -> None:
        """Integrate vehicle, target and zones over ``duration`` at the physics rate."""
        steps = max(1, round(duration / self.physics_dt))
        dt = duration / steps
        wind, vehicle, target, navigation = self.wind, self.vehicle, self.target, self.navigation
        sample = self._sample_clearance
        for _ in range(steps):
            if wind.active:
                vehicle.set_wind(*wind.velocity)
                wind.step(dt)
            vehicle.step(dt)
            navigation.step(dt)
            self.time += dt
            sample()
        target.advance(dt, steps)  # read by nothing in between: integrated at once
        self.time = round(self.time, 9)
        self._update_detection()

    def _sample_clearance(self) -> None:
        """The smallest signed distances to the no-fly and the danger boundaries so far
        (negative inside), sampled at every physics step; the shapes are built once
        (:func:`companion.zones.signed_distance` without rebuilding them)."""
        m = self.metrics
        vehicle = self.vehicle
        pn, pe, t = vehicle.north, vehicle.east, self.time
        for c in self._clearance:
            d_nofly, d_danger = c.distances(pn, pe, t, m.min_nofly_clearance,
                                            m.min_danger_clearance)
            if d_nofly < m.min_nofly_clearance:
                m.min_nofly_clearance = d_nofly
            if d_danger < m.min_danger_clearance:
                m.min_danger_clearance = d_danger

    def restart_clearance(self) -> tuple[float, float]:
        """Start the continuous clearance minima afresh from the position now (a silence
        sweep scores the path after the silence alone); returns the (danger, no-fly)
        minima up to now."""
        m = self.metrics
        before = m.min_danger_clearance, m.min_nofly_clearance
        m.min_danger_clearance = m.min_nofly_clearance = math.inf
        self._sample_clearance()
        return before

    def _update_detection(self) -> None:
        p = self.vehicle.state.position
        r_d = self.scenario.obstacle_detection_range_m
        for z, _, danger in self._shapes:
            rel = p - z.centre_at(self.time)
            if z.zone_id not in self._detected and danger.range_to(rel) <= r_d:
                self._detected.add(z.zone_id)  # a fence's range is 0: known at once

    # -- sensors ----------------------------------------------------------------
    def radar_measurement(self) -> RadarMeasurement:
        """A range/bearing measurement (4)-(6) of the target now from the true UAV
        position (std 0 = 'use the model'). The range is horizontal (``planar``) or the
        slant range from the UAV's altitude above the target's flat ground at the
        origin's altitude (``slant``); the bearing is horizontal; both stds are
        proportional to the range measured."""
        rel = self.target.position - self.vehicle.state.position
        r = float(math.hypot(rel[0], rel[1]))
        b = math.atan2(rel[1], rel[0])
        rad = self.scenario.radar
        slant = rad.geometry == "slant"
        if slant:
            r = math.hypot(r, self.scenario.uav.altitude_m)
        w = self._radar_rng.standard_normal(2)
        r_meas = abs(r + w[0] * rad.sigma_r * r)
        b_meas = wrap_pi(b + w[1] * rad.sigma_phi * r)
        return RadarMeasurement(self.time, r_meas, b_meas, slant=slant)

    def reported_zones(self) -> list[Zone]:
        """Zones the obstacle sensor reports: once within range, tracked from then on.
        Polygons are fence knowledge, not sensor reports (:meth:`fence_polygons`)."""
        return [self.zone_now(z) for z in self.zones
                if z.zone_id in self._detected and z.kind != "polygon"]

    def fence_polygons(self) -> list[Zone]:
        """The polygon zones (exclusion polygons and inclusion fences): static, known
        from the start as a loaded fence is."""
        return [z for z in self.zones if z.kind == "polygon"]

    # -- metrics ----------------------------------------------------------------
    def record_waypoint(self) -> None:
        """Count the current position as a waypoint (docs/conventions.md, Metrics)."""
        p = self.vehicle.state.position
        m = self.metrics
        m.waypoints.append((self.time, float(p[0]), float(p[1])))
        tp = self.target.position
        m.targets.append((self.time, float(tp[0]), float(tp[1])))
        in_danger = in_nofly = outside_fence = False
        for z, nofly, danger in self._shapes:  # signed_distance() with the shapes built once
            rel = p - z.centre_at(self.time)
            if danger.signed_distance(rel) <= 0.0:
                in_danger = True
            if nofly.signed_distance(rel) <= 0.0:
                in_nofly = True
                outside_fence = outside_fence or z.inclusion
        m.danger_waypoints += int(in_danger)
        m.nofly_waypoints += int(in_nofly)
        m.fence_waypoints += int(outside_fence)

    def record_estimate(self, t: float, north: float, east: float) -> None:
        """Distance error of an estimate at time ``t`` (must be the current time)."""
        tp = self.target.position
        self.metrics.estimates.append((t, north, east))
        self.metrics.distance_errors.append(float(math.hypot(north - tp[0], east - tp[1])))
