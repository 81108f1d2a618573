"""The decision problem of one cycle, and the objective/constraint functions on it.

A :class:`DecisionProblem` freezes what a policy needs at decision time ``t``: the UAV
state, the target mean predicted by the CV model (2)-(3) to each waypoint time, the
zones in sensor range with their centres predicted to each waypoint time, the
vehicle limits and the radar model. Waypoint ``i`` is the UAV position ``p_i`` at
``t + i T``; the tracking objective uses ``p_2 .. p_{H+1}`` (the positions the H
controls move, see :mod:`companion.maths.trajectory`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from companion.maths.adjoint import Path, backward, forward, information
from companion.maths.geometry import in_collision_cone, unit_circle_map
from companion.maths.trajectory import Rollout, rollout
from companion.types import FloatArray, TargetEstimate, UAVState, VehicleLimits, Zone


@dataclass(frozen=True, slots=True)
class RadarModel:
    """Eq. (6): range and bearing std per metre of range; ``r_floor`` regularises r -> 0."""

    sigma_r: float = 0.01
    sigma_phi: float = 0.0001
    r_floor: float = 5.0


@dataclass(frozen=True, slots=True)
class ZoneTrack:
    """A zone with its centre predicted at every waypoint time ``t + i T`` (i = 0..H+1)."""

    zone: Zone
    centres: FloatArray  # (H+2, 2)
    danger_map: FloatArray  # A of the danger ellipse (unit-circle map)

    def normalized_radius(self, positions: FloatArray, expand: float = 0.0) -> FloatArray:
        """|A (p_i - c_i)| for each waypoint, for the danger boundary grown by ``expand`` m."""
        amat = self.danger_map if expand == 0.0 else _grown_map(self.zone, expand)
        rel = positions - self.centres[: positions.shape[0]]
        return np.linalg.norm(rel @ amat.T, axis=-1)


def _grown_map(zone: Zone, expand: float) -> FloatArray:
    grown = Zone(
        zone.zone_id,
        zone.north,
        zone.east,
        zone.r_nofly,
        zone.r_danger + expand,
        minor_ratio=(zone.r_danger * _ratio(zone) + expand) / (zone.r_danger + expand),
        orientation=zone.orientation,
    )
    return unit_circle_map(grown, grown.r_danger)


def _ratio(zone: Zone) -> float:
    return zone.minor_ratio if 0.0 < zone.minor_ratio < 1.0 else 1.0


@dataclass(frozen=True, slots=True)
class DecisionProblem:
    time: float
    uav: UAVState
    target_positions: FloatArray  # (H+2, 2) predicted target positions at t + iT
    zones: tuple[ZoneTrack, ...]
    dt: float
    horizon: int
    limits: VehicleLimits
    radar: RadarModel
    _targets: list[list[float]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_targets", self.target_positions.tolist())

    @property
    def bounds(self) -> list[tuple[float, float]]:
        lim = self.limits
        return [(-lim.accel_max, lim.accel_max)] * self.horizon + [
            (-lim.bank_max, lim.bank_max)
        ] * self.horizon

    def rollout(self, z: FloatArray, jacobian: bool = True) -> Rollout:
        return rollout(self.uav, z, self.dt, self.limits, jacobian)

    def path(self, z: FloatArray) -> Path:
        """Scalar rollout of (1) under controls ``z`` (for the adjoint objectives)."""
        u = self.uav
        return forward(u.north, u.east, u.speed, u.course, z.tolist(), self.dt,
                       self.limits.speed_min, self.limits.speed_max)

    def information(
        self, path: Path, want_grad: bool = True
    ) -> tuple[float, list[float], list[float]]:
        """log f_tracking (12) on ``path`` and the adjoints of its positions."""
        r = self.radar
        return information(path, self._targets, r.sigma_r, r.sigma_phi, r.r_floor, want_grad)

    def tracking(self, z: FloatArray) -> tuple[float, FloatArray]:
        """log f_tracking (12) at controls ``z`` and its gradient wrt ``z`` (adjoint pass)."""
        path = self.path(z)
        val, pxb, pyb = self.information(path)
        return val, np.asarray(backward(path, pxb, pyb))

    def tracking_value(self, z: FloatArray) -> float:
        return self.information(self.path(z), want_grad=False)[0]

    def threats(self) -> list[tuple[float, ZoneTrack]]:
        """Zones whose collision cone holds the UAV's current velocity, most imminent first.

        Imminence: time to reach the danger boundary at the current closing speed
        (0 when already inside).
        """
        out: list[tuple[float, ZoneTrack]] = []
        vel = self.uav.velocity
        pos = self.uav.position
        for zt in self.zones:
            z = zt.zone
            rel_pos = zt.centres[0] - pos
            rel_vel = vel - z.velocity
            if not in_collision_cone(rel_pos, rel_vel, z, z.r_danger):
                continue
            p = zt.danger_map @ rel_pos
            d = float(np.hypot(p[0], p[1]))
            if d <= 1.0:
                out.append((0.0, zt))
                continue
            closing = float(p @ (zt.danger_map @ rel_vel)) / d
            out.append(((d - 1.0) / max(closing, 1e-9), zt))
        out.sort(key=lambda item: item[0])
        return out


def build_problem(
    time: float,
    uav: UAVState,
    target: TargetEstimate,
    zones: Sequence[Zone],
    *,
    dt: float,
    horizon: int,
    limits: VehicleLimits,
    radar: RadarModel,
    sensor_range: float = math.inf,
) -> DecisionProblem:
    """Predict the target mean and the zones over the horizon; keep zones in sensor range."""
    steps = np.arange(horizon + 2) * dt
    t_off = time - target.time
    tgt = target.mean[:2] + np.outer(steps + t_off, target.mean[2:])
    tracks: list[ZoneTrack] = []
    pos = uav.position
    for z in zones:
        c0 = z.centre_at(time)
        if float(np.hypot(*(c0 - pos))) > sensor_range:
            continue
        centres = c0 + np.outer(steps, z.velocity)
        tracks.append(ZoneTrack(z, centres, unit_circle_map(z, z.r_danger)))
    return DecisionProblem(time, uav, tgt, tuple(tracks), dt, horizon, limits, radar)
