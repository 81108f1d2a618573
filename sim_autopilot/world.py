"""The simulated world: vehicle, target, obstacles, radar and obstacle sensor, metrics.

Every random draw comes from the run's seed through independent streams (initial
perturbations, target noise, radar noise), so two policies flown with the same seed
meet the same perturbations and the same noise sequence (common random numbers,
as Table I pairs its runs).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from companion.maths.angles import wrap_pi
from companion.types import FloatArray, RadarMeasurement, UAVState, Zone
from companion.zones import danger_shape, nofly_shape, signed_distance
from sim_autopilot.dynamics import VehicleDynamics, arduplane_tuning, response_tuning
from sim_autopilot.jsbsim_dynamics import JSBSimDynamics
from sim_autopilot.nav_error import NavigationError, navigation_rng
from sim_autopilot.scenario import Scenario
from sim_autopilot.wind import WindField, wind_rng


class TargetTruth:
    """The ground target: constant velocity + white acceleration (2)-(3), or a road path."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        t = scenario.target
        self._rng = rng
        self._path: FloatArray | None = None
        if t.path is not None:
            self._path = np.asarray(t.path, dtype=float)
            seg = np.diff(self._path, axis=0)
            self._cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
            self._speed = float(t.speed or 0.0)
            self.state = np.array([*self._path[0], 0.0, 0.0])
            self._s = 0.0
            self._update_path_state()
        else:
            assert t.north is not None and t.east is not None
            self.state = np.array([t.north, t.east, t.vel_north, t.vel_east], dtype=float)
            self._q = t.accel_noise_std

    def _update_path_state(self) -> None:
        assert self._path is not None
        s = min(self._s, self._cum[-1])
        k = int(np.searchsorted(self._cum, s, side="right") - 1)
        k = min(k, len(self._path) - 2)
        seg = self._path[k + 1] - self._path[k]
        length = float(np.hypot(*seg))
        u = seg / length if length > 0 else np.zeros(2)
        pos = self._path[k] + u * (s - self._cum[k])
        moving = self._s < self._cum[-1]
        self.state = np.array([*pos, *(u * self._speed if moving else (0.0, 0.0))])

    def step(self, dt: float) -> None:
        if self._path is not None:
            self._s += self._speed * dt
            self._update_path_state()
            return
        # Exact discretisation of white acceleration noise over dt, per axis.
        q = self._q
        w = self._rng.standard_normal(4)
        if q > 0.0:
            c11, c12, c22 = q * q * dt**3 / 3.0, q * q * dt**2 / 2.0, q * q * dt
            l11 = math.sqrt(c11)
            l21 = c12 / l11
            l22 = math.sqrt(max(c22 - l21 * l21, 0.0))
            dpos = np.array([l11 * w[0], l11 * w[1]])
            dvel = np.array([l21 * w[0] + l22 * w[2], l21 * w[1] + l22 * w[3]])
        else:
            dpos = dvel = np.zeros(2)
        self.state[:2] += self.state[2:] * dt + dpos
        self.state[2:] += dvel

    @property
    def position(self) -> FloatArray:
        return self.state[:2].copy()


@dataclass
class RunMetrics:
    """What a run is judged on (design section 8), collected as it flies."""

    danger_waypoints: int = 0
    nofly_waypoints: int = 0  # inside a no-fly zone, or outside an inclusion fence
    fence_waypoints: int = 0  # outside an inclusion fence (counted in nofly too)
    min_nofly_clearance: float = math.inf
    min_danger_clearance: float = math.inf
    distance_errors: list[float] = field(default_factory=list)
    decision_times: list[float] = field(default_factory=list)
    waypoints: list[tuple[float, float, float]] = field(default_factory=list)  # t, n, e
    targets: list[tuple[float, float, float]] = field(default_factory=list)
    estimates: list[tuple[float, float, float]] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)

    @property
    def mean_distance_error(self) -> float:
        return float(np.mean(self.distance_errors)) if self.distance_errors else math.nan

    @property
    def mean_decision_time(self) -> float:
        return float(np.mean(self.decision_times)) if self.decision_times else math.nan

    def per_run(self) -> dict[str, float | int]:
        return {
            "mean_distance_error_m": self.mean_distance_error,
            "mean_decision_time_s": self.mean_decision_time,
            "danger_waypoints": self.danger_waypoints,
            "nofly_waypoints": self.nofly_waypoints,
            "fence_waypoints": self.fence_waypoints,
            "min_nofly_clearance_m": self.min_nofly_clearance,
            "min_danger_clearance_m": self.min_danger_clearance,
        }


#: A bank reversal swings the commanded bank through zero by more than this (deg).
BANK_REVERSAL_DEG = 10.0
#: The position NEES is averaged over the decisions from this time on (s): the
#: filter's start-up transient is left out.
NEES_AFTER_S = 20.0


def bank_reversals(banks: Sequence[float], threshold_deg: float = BANK_REVERSAL_DEG) -> int:
    """The bank reversals in ``banks``, the commanded banks (rad) of the decisions that
    sent a command, in order.

    Consecutive commands ``b[k-1]``, ``b[k]`` count as one reversal when they have
    opposite signs (``b[k-1] * b[k] < 0``; a zero bank has no sign, so it neither
    starts nor ends one) and the swing ``|b[k] - b[k-1]|`` exceeds ``threshold_deg``.
    A turn tightened, eased or levelled is no reversal; left 6 deg to right 6 deg is.
    """
    limit = math.radians(threshold_deg)
    return sum(1 for prev, cur in itertools.pairwise(banks)
               if prev * cur < 0.0 and abs(cur - prev) > limit)


def position_nees(mean: FloatArray, cov: FloatArray, truth: FloatArray) -> float:
    """The 2-D position NEES ``e^T P^-1 e`` of an estimate (``mean`` and ``cov`` of the
    state n, e, vn, ve, or of the position alone) against the true position, with
    ``e`` the position error and ``P`` the position block of ``cov``; a consistent
    filter averages 2 (the degrees of freedom)."""
    e = np.asarray(mean, dtype=float)[:2] - np.asarray(truth, dtype=float)[:2]
    p = np.asarray(cov, dtype=float)[:2, :2]
    try:
        return float(e @ np.linalg.solve(p, e))
    except np.linalg.LinAlgError:
        return math.inf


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
        dn, de = init_rng.standard_normal(2) * rnd.uav_position_std_m
        start = UAVState(u.north + dn, u.east + de, u.speed, wrap_pi(math.radians(u.heading_deg)))
        self.limits = u.limits.to_limits()
        self.wind = WindField(scenario.wind, wind_rng(seed), altitude_m=u.altitude_m,
                              airspeed=u.speed)
        self.vehicle: VehicleDynamics | JSBSimDynamics
        if u.dynamics == "jsbsim":
            self.vehicle = JSBSimDynamics(
                start, self.limits, frame=scenario.origin.frame, altitude_m=u.altitude_m,
                airframe=u.airframe, wind=self.wind.velocity, tuning=arduplane_tuning(scenario))
        else:
            self.vehicle = VehicleDynamics(start, self.limits, roll_time_constant,
                                           response_tuning(scenario))
        self.navigation = NavigationError(scenario.navigation, navigation_rng(seed))
        self.zones: list[Zone] = []
        for i, ob in enumerate(scenario.obstacles):
            on, oe = init_rng.standard_normal(2) * rnd.obstacle_position_std_m
            self.zones.append(ob.to_zone(i + 1, on, oe))
        self.target = TargetTruth(scenario, target_rng)
        self.time = 0.0
        self._detected: set[int] = set()
        self.metrics = RunMetrics()
        self._shapes = [(z, nofly_shape(z), danger_shape(z)) for z in self.zones]
        self._sample_clearance()
        self._update_detection()

    # -- truth ------------------------------------------------------------------
    @property
    def uav(self) -> UAVState:
        return self.vehicle.state

    @property
    def reported_uav(self) -> UAVState:
        """The UAV state as the autopilot reports it: the truth plus the scenario's
        navigation error (:mod:`sim_autopilot.nav_error`)."""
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
        for _ in range(steps):
            if self.wind.active:
                self.vehicle.set_wind(*self.wind.velocity)
                self.wind.step(dt)
            self.vehicle.step(dt)
            self.target.step(dt)
            self.navigation.step(dt)
            self.time += dt
            self._sample_clearance()
        self.time = round(self.time, 9)
        self._update_detection()

    def _sample_clearance(self) -> None:
        """The smallest signed distances to the no-fly and the danger boundaries so far
        (negative inside), sampled at every physics step; the shapes are built once
        (:func:`companion.zones.signed_distance` without rebuilding them)."""
        p = self.vehicle.state.position
        m = self.metrics
        for z, nofly, danger in self._shapes:
            rel = p - z.centre_at(self.time)
            d = nofly.signed_distance(rel)
            if d < m.min_nofly_clearance:
                m.min_nofly_clearance = d
            d = danger.signed_distance(rel)
            if d < m.min_danger_clearance:
                m.min_danger_clearance = d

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
                if z.zone_id in self._detected and z.vertices is None]

    def fence_polygons(self) -> list[Zone]:
        """The polygon zones (exclusion polygons and inclusion fences): static, known
        from the start as a loaded fence is."""
        return [z for z in self.zones if z.vertices is not None]

    # -- metrics ----------------------------------------------------------------
    def record_waypoint(self) -> None:
        """Count the current position as a waypoint (design section 3)."""
        p = self.vehicle.state.position
        m = self.metrics
        m.waypoints.append((self.time, float(p[0]), float(p[1])))
        tp = self.target.position
        m.targets.append((self.time, float(tp[0]), float(tp[1])))
        in_danger = in_nofly = outside_fence = False
        for z in self.zones:
            if signed_distance(z, z.r_danger, p, self.time) <= 0.0:
                in_danger = True
            if signed_distance(z, z.r_nofly, p, self.time) <= 0.0:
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
