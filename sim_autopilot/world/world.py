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
from companion.zones import Circle, Ellipse, Polygon, ZoneShape, danger_shape, nofly_shape
from sim_autopilot.vehicle.jsbsim_model import JSBSimDynamics
from sim_autopilot.vehicle.kinematic import VehicleDynamics, arduplane_tuning, response_tuning
from sim_autopilot.world.nav_error import NavigationError, navigation_rng
from sim_autopilot.world.scenario import Scenario
from sim_autopilot.world.wind import WindField, wind_rng


class TargetTruth:
    """The ground target: constant velocity + white acceleration (2)-(3), or a road path.

    The state is kept in python floats, and :meth:`advance` integrates many physics steps
    at once (nothing reads the target between them): the noise comes from the target's
    stream in blocks, which a Generator draws in the same sequence however they are
    grouped, and the steps' sums are taken in the same order (``np.add.accumulate``), so
    the result is the step-by-step one to the last bit.
    """

    #: Physics steps of target noise drawn at a time.
    NOISE_BLOCK = 512
    #: From this many steps on :meth:`advance` works on arrays, below it in a loop.
    VECTOR_STEPS = 8

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        t = scenario.target
        self._rng = rng
        self._noise: FloatArray = np.empty(0)
        self._k = 0  # next unused draw in _noise
        self._chol: tuple[float, float, float, float] | None = None  # (dt, l11, l21, l22)
        self._path: FloatArray | None = None
        if t.path is not None:
            self._path = np.asarray(t.path, dtype=float)
            seg = np.diff(self._path, axis=0)
            self._cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
            self._speed = float(t.speed or 0.0)
            self._set(self._path[0, 0], self._path[0, 1], 0.0, 0.0)
            self._s = 0.0
            self._update_path_state()
        else:
            assert t.north is not None and t.east is not None
            self._set(t.north, t.east, t.vel_north, t.vel_east)
            self._q = float(t.accel_noise_std)

    def _set(self, n: float, e: float, vn: float, ve: float) -> None:
        self._n, self._e, self._vn, self._ve = float(n), float(e), float(vn), float(ve)

    @property
    def state(self) -> FloatArray:
        """(north, east, vel_north, vel_east), a copy."""
        return np.array([self._n, self._e, self._vn, self._ve])

    @property
    def position(self) -> FloatArray:
        return np.array([self._n, self._e])

    def _update_path_state(self) -> None:
        assert self._path is not None
        s = min(self._s, self._cum[-1])
        k = int(np.searchsorted(self._cum, s, side="right") - 1)
        k = min(k, len(self._path) - 2)
        seg = self._path[k + 1] - self._path[k]
        length = float(np.hypot(*seg))
        u = seg / length if length > 0 else np.zeros(2)
        pos = self._path[k] + u * (s - self._cum[k])
        vel = u * self._speed if self._s < self._cum[-1] else (0.0, 0.0)  # moving, or stopped
        self._set(pos[0], pos[1], vel[0], vel[1])

    def _draws(self, n: int) -> FloatArray:
        """The next ``n`` standard normals of the target's stream."""
        k = self._k
        if k + n > len(self._noise):
            fresh = self._rng.standard_normal(max(4 * self.NOISE_BLOCK, n))
            self._noise = np.concatenate([self._noise[k:], fresh])
            k = 0
        self._k = k + n
        return self._noise[k:k + n]

    def _factor(self, dt: float) -> tuple[float, float, float]:
        """Cholesky factor (l11, l21, l22) of the white-acceleration noise over ``dt``."""
        chol = self._chol
        if chol is None or chol[0] != dt:
            q = self._q
            c11, c12, c22 = q * q * dt**3 / 3.0, q * q * dt**2 / 2.0, q * q * dt
            l11 = math.sqrt(c11)
            l21 = c12 / l11
            l22 = math.sqrt(max(c22 - l21 * l21, 0.0))
            chol = self._chol = (dt, l11, l21, l22)
        return chol[1], chol[2], chol[3]

    def step(self, dt: float) -> None:
        """Advance by one physics step ``dt``."""
        self.advance(dt, 1)

    def advance(self, dt: float, steps: int) -> None:
        """Advance by ``steps`` physics steps of ``dt``: exactly ``steps`` calls of
        :meth:`step`. Constant velocity with the exact discretisation of white
        acceleration noise over dt, per axis, or along the path at its speed."""
        if self._path is not None:
            for _ in range(steps):
                self._s += self._speed * dt
            self._update_path_state()
            return
        w = self._draws(4 * steps).reshape(steps, 4)
        if self._q > 0.0:
            l11, l21, l22 = self._factor(dt)
        else:
            l11 = l21 = l22 = 0.0  # the step adds exact zeros
        if steps < self.VECTOR_STEPS:
            n, e, vn, ve = self._n, self._e, self._vn, self._ve
            for w0, w1, w2, w3 in w.tolist():
                n += vn * dt + l11 * w0
                e += ve * dt + l11 * w1
                vn += l21 * w0 + l22 * w2
                ve += l21 * w1 + l22 * w3
            self._set(n, e, vn, ve)
            return
        # The loop's sums in its order: v_k = v_{k-1} + dv_k, p_k = p_{k-1} + (v_{k-1} dt + dp_k).
        acc = np.add.accumulate
        vn_seq = acc(np.concatenate([[self._vn], l21 * w[:, 0] + l22 * w[:, 2]]))
        ve_seq = acc(np.concatenate([[self._ve], l21 * w[:, 1] + l22 * w[:, 3]]))
        n_end = acc(np.concatenate([[self._n], vn_seq[:-1] * dt + l11 * w[:, 0]]))[-1]
        e_end = acc(np.concatenate([[self._e], ve_seq[:-1] * dt + l11 * w[:, 1]]))[-1]
        self._set(n_end, e_end, vn_seq[-1], ve_seq[-1])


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


#: An ellipse's exact distance is skipped where a lower bound on it clears the minimum
#: so far by this much (m) plus :data:`_ELLIPSE_SKIP_REL` of the semi-major axis: far
#: more than the distance solver's error (1e-6 of the semi-minor axis) and rounding.
_ELLIPSE_SKIP_M = 1e-3
_ELLIPSE_SKIP_REL = 1e-5


class _EllipseBound:
    """A lower bound on an ellipse's signed distance, in a few flops.

    With ``A`` the map to the unit circle (``|A x| = 1`` on the ellipse) and
    ``rho = |A rel|``: outside, ``|A (p - q)| >= rho - 1`` for every point ``q`` of the
    ellipse and ``|A v| <= |v| / b``, so the distance is at least ``(rho - 1) b``;
    inside, ``q = p / rho`` lies on it within ``(1 - rho) a``, so the signed distance
    is at least ``(rho - 1) a``. The bound is lowered by the skip margin.
    """

    __slots__ = ("a", "b", "m", "margin")

    def __init__(self, shape: Ellipse) -> None:
        (a00, a01), (a10, a11) = shape.unit_map.tolist()
        self.m = (a00, a01, a10, a11)
        self.a, self.b = shape.a, shape.b
        self.margin = _ELLIPSE_SKIP_M + _ELLIPSE_SKIP_REL * shape.a

    def __call__(self, rx: float, ry: float) -> float:
        a00, a01, a10, a11 = self.m
        rho = math.hypot(a00 * rx + a01 * ry, a10 * rx + a11 * ry)
        return (rho - 1.0) * (self.b if rho >= 1.0 else self.a) - self.margin


class _ClearanceZone:
    """One zone's no-fly and danger distances for the per-step clearance sampling, in
    python floats (:meth:`~companion.zones.ZoneShape.signed_distance_xy`).

    Two cheaper paths give exactly the minima the plain distances give: the two
    boundaries of a polygon are growths of one distance field, evaluated once; and an
    ellipse's exact distance (an iterative solve) is computed only where its lower
    bound (:class:`_EllipseBound`) does not rule out a new minimum (``inf`` otherwise).
    """

    __slots__ = ("danger", "ellipse", "nofly", "polygon", "zone")

    def __init__(self, zone: Zone, nofly: ZoneShape, danger: ZoneShape) -> None:
        self.zone, self.nofly, self.danger = zone, nofly, danger
        #: (polygon, no-fly growth, danger growth) when both are growths of one polygon.
        self.polygon: tuple[Polygon, float, float] | None = None
        if isinstance(nofly, Polygon) and isinstance(danger, Polygon):
            self.polygon = (nofly, nofly.grow, danger.grow)
        #: The bounds of the two boundaries when they are ellipses, not circles.
        self.ellipse: tuple[_EllipseBound, _EllipseBound] | None = None
        if (isinstance(nofly, Ellipse) and isinstance(danger, Ellipse)
                and not isinstance(nofly, Circle) and not isinstance(danger, Circle)):
            self.ellipse = (_EllipseBound(nofly), _EllipseBound(danger))

    def distances(self, pn: float, pe: float, t: float, min_nofly: float,
                  min_danger: float) -> tuple[float, float]:
        """(no-fly, danger) signed distances of the position (pn, pe) at time ``t``; an
        ellipse's may be ``inf`` where it cannot go below ``min_nofly`` / ``min_danger``."""
        z = self.zone
        dt = t - z.time  # the offset from Zone.centre_at(t), in the same arithmetic
        rx = pn - (z.north + z.vel_north * dt)
        ry = pe - (z.east + z.vel_east * dt)
        if self.polygon is not None:
            poly, grow_nofly, grow_danger = self.polygon
            f = poly.polygon_distance_xy(rx, ry)
            return f - grow_nofly, f - grow_danger
        if self.ellipse is not None:
            bound_nofly, bound_danger = self.ellipse
            return (self.nofly.signed_distance_xy(rx, ry) if bound_nofly(rx, ry) <= min_nofly
                    else math.inf,
                    self.danger.signed_distance_xy(rx, ry)
                    if bound_danger(rx, ry) <= min_danger else math.inf)
        return self.nofly.signed_distance_xy(rx, ry), self.danger.signed_distance_xy(rx, ry)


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
            on, oe = (float(x) for x in init_rng.standard_normal(2) * rnd.obstacle_position_std_m)
            self.zones.append(ob.to_zone(i + 1, on, oe))
        self.target = TargetTruth(scenario, target_rng)
        self.time = 0.0
        self._detected: set[int] = set()
        self.metrics = RunMetrics()
        self._shapes = [(z, nofly_shape(z), danger_shape(z)) for z in self.zones]
        self._clearance = [_ClearanceZone(z, nofly, danger) for z, nofly, danger in self._shapes]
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
