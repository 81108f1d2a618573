"""The decision problem of one cycle, and the objective/constraint functions on it.

An :class:`AvoidanceProblem` freezes what avoidance needs at decision time ``t``: the
UAV state, the zones in sensor range with their centres predicted to each waypoint
time and their danger boundaries grown by the one safety margin (``guidance.margin_m``,
the boundary every avoidance policy plans against), and the vehicle limits. A
:class:`DecisionProblem` adds the target mean predicted by the CV model (2)-(3) to each
waypoint time, the radar model and the tracking objective (``guidance.objective``).
Waypoint ``i`` is the UAV position ``p_i`` at ``t + i T``; the tracking objective uses
``p_2 .. p_{H+1}`` (the positions the H controls move, see
:mod:`companion.maths.trajectory`).

Every rollout a policy asks of the problem is in the problem's planner model
(``guidance.model``: ``paper`` (1) as printed, ``exact`` the control held over each step)
and wind (air-relative kinematics plus the wind's drift; speeds in a rollout are then
airspeeds); the tracking objective uses the slant geometry when the radar is ``height``
m above the target's ground (0: the paper's planar radar).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypedDict, get_args

import numpy as np

from companion.errors import ConfigError
from companion.estimation import RadarModel
from companion.guidance.settings import Objective
from companion.maths import kernels
from companion.maths.adjoint import Path, backward, forward, information
from companion.maths.kernels import layout
from companion.maths.kernels.objective import objective as compiled_objective
from companion.maths.models import air_relative
from companion.maths.trajectory import NO_WIND, Model, Rollout, Wind, rollout
from companion.types import FloatArray, TargetEstimate, UAVState, VehicleLimits, Zone
from companion.zones import ZoneShape, danger_shape
from companion.zones.ellipse import Ellipse

if TYPE_CHECKING:
    from typing_extensions import NotRequired, Unpack

_NO_GRAD = np.zeros(0)
_NO_PENALTY = (0.0, 0.0, 0.0, 1.0)  # alpha, c1, c2, scale


def _writable(z: FloatArray) -> FloatArray:
    """``z`` as a fresh float64 array: numba compiles a read-only array (a row of the
    cached primitives, say) as another signature, which would compile in flight."""
    return np.array(z, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class ZoneTrack:
    """A zone with its centre predicted at every waypoint time ``t + i T`` (i = 0..H+1)
    and the boundary the policies keep out of: its danger boundary grown by the margin."""

    zone: Zone
    centres: FloatArray  # (H+2, 2)
    shape: ZoneShape  # the danger boundary grown by the problem's margin

    def centre_at(self, offsets: FloatArray) -> FloatArray:
        """Centres at ``t + offsets`` (any shape; result ``(*offsets.shape, 2)``)."""
        return self.centres[0] + np.multiply.outer(offsets, self.zone.velocity)


@dataclass(frozen=True, slots=True)
class AvoidanceProblem:
    """The UAV, the zones in sensor range over the horizon, and the vehicle limits;
    ``margin`` (m) is how far the zones' danger boundaries were grown; ``model`` and
    ``wind`` (n/e m/s, the velocity it blows towards) are the planner's."""

    time: float
    uav: UAVState
    zones: tuple[ZoneTrack, ...]
    dt: float
    horizon: int
    limits: VehicleLimits
    margin: float
    model: Model = field(default="paper", kw_only=True)
    wind: Wind = field(default=NO_WIND, kw_only=True)

    @property
    def air(self) -> UAVState:
        """The UAV with airspeed and heading (the planner's speed and course in a wind)."""
        return air_relative(self.uav, self.wind)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        lim = self.limits
        return [(-lim.accel_max, lim.accel_max)] * self.horizon + [
            (-lim.bank_max, lim.bank_max)
        ] * self.horizon

    def rollout(self, z: FloatArray, jacobian: bool = True) -> Rollout:
        return rollout(self.uav, z, self.dt, self.limits, jacobian, self.model, self.wind)

    def threats(self) -> list[tuple[float, ZoneTrack]]:
        """Zones whose collision cone holds the UAV's current velocity, most imminent first.

        Imminence: time to reach the danger boundary at the current closing speed
        (0 when already inside).
        """
        out: list[tuple[float, ZoneTrack]] = []
        vel = self.uav.velocity
        pos = self.uav.position
        for zt in self.zones:
            eta = zt.shape.time_to_collision(pos - zt.centres[0], vel - zt.zone.velocity)
            if eta is not None:
                out.append((eta, zt))
        out.sort(key=lambda item: item[0])
        return out


@dataclass(frozen=True, slots=True)
class DecisionProblem(AvoidanceProblem):
    """An :class:`AvoidanceProblem` with the predicted target: the tracking objective (12)
    or a variant of it (``objective``: ``d-optimal``, ``a-optimal``, ``belief``, whose
    ``G_0`` is ``prior``, the components (11, 12, 22) of the belief's position
    information); ``height`` (m) the radar's above the target's ground for a slant range
    (0: planar)."""

    target_positions: FloatArray  # (H+2, 2) predicted target positions at t + iT
    radar: RadarModel
    objective: Objective = "d-optimal"
    prior: tuple[float, float, float] = (0.0, 0.0, 0.0)
    height: float = field(default=0.0, kw_only=True)
    #: Evaluate the objective by the compiled kernels (:mod:`companion.maths.kernels`)
    #: rather than the Python passes (the same numbers, to rounding).
    compiled: bool = field(default=False, kw_only=True)
    _targets: list[list[float]] = field(init=False, repr=False, compare=False)
    _state: FloatArray | None = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_targets", self.target_positions.tolist())

    def kernel_state(self, penalty: tuple[float, float, float, float] | None = None
                     ) -> FloatArray:
        """The problem as the kernels' ``state`` vector (:mod:`companion.maths.kernels`),
        with the penalty's ``(alpha, c1, c2, scale)`` (default none; do not modify)."""
        if penalty is not None:
            return self._kernel_state(penalty)
        if self._state is None:  # built once, at first use (compiled problems only use it)
            object.__setattr__(self, "_state", self._kernel_state(_NO_PENALTY))
        assert self._state is not None
        return self._state

    def _kernel_state(self, penalty: tuple[float, float, float, float]) -> FloatArray:
        air, r = self.air, self.radar
        st = np.zeros(layout.STATE_SIZE)
        st[[layout.N0, layout.E0, layout.V0, layout.TH0]] = (air.north, air.east,
                                                                 air.speed, air.course)
        st[[layout.DT, layout.LO, layout.HI]] = (self.dt, self.limits.speed_min,
                                                    self.limits.speed_max)
        st[[layout.WN, layout.WE]] = self.wind
        st[[layout.SR, layout.SP, layout.RF]] = (r.sigma_r, r.sigma_phi, r.r_floor)
        st[[layout.G11, layout.G12, layout.G22]] = self.prior
        st[layout.HEIGHT] = self.height
        st[[layout.ALPHA, layout.C1, layout.C2, layout.SCALE]] = penalty
        st[layout.EXACT] = 1.0 if self.model == "exact" else 0.0
        st[layout.AOPT] = 1.0 if self.objective == "a-optimal" else 0.0
        return st

    def path(self, z: FloatArray) -> Path:
        """Scalar rollout of the planner's model under controls ``z`` (for the adjoint
        objectives)."""
        u = self.uav
        return forward(u.north, u.east, u.speed, u.course, z.tolist(), self.dt,
                       self.limits.speed_min, self.limits.speed_max, self.model, self.wind)

    def information(
        self, path: Path, want_grad: bool = True
    ) -> tuple[float, list[float], list[float]]:
        """The tracking objective (log f_tracking (12), or its variant) on ``path`` and the
        adjoints of its positions."""
        r = self.radar
        return information(path, self._targets, r.sigma_r, r.sigma_phi, r.r_floor, want_grad,
                           self.prior, self.objective == "a-optimal", self.height)

    def tracking(self, z: FloatArray) -> tuple[float, FloatArray]:
        """The tracking objective at controls ``z`` and its gradient wrt ``z`` (adjoint)."""
        if self.compiled:
            grad = np.empty(z.shape[0])
            val = compiled_objective(_writable(z), self.kernel_state(),
                                    self.target_positions, *layout.empty_zones(self.horizon), grad,
                                    True)
            return val, grad
        path = self.path(z)
        val, pxb, pyb = self.information(path)
        return val, np.asarray(backward(path, pxb, pyb))

    def tracking_value(self, z: FloatArray) -> float:
        if self.compiled:
            return float(compiled_objective(_writable(z), self.kernel_state(),
                                           self.target_positions,
                                           *layout.empty_zones(self.horizon), _NO_GRAD,
                                           False))
        return self.information(self.path(z), want_grad=False)[0]


def ellipse_maps(zones: Sequence[ZoneTrack]) -> FloatArray | None:
    """The zones as the compiled kernels take them (:mod:`companion.maths.kernels`): per
    zone its grown boundary's map to the unit circle ``a00, a01, a10, a11`` and its
    velocity, shape (K, 6); None if a zone is not a circle or an ellipse (a polygon)."""
    rows: list[list[float]] = []
    for zt in zones:
        if not isinstance(zt.shape, Ellipse):
            return None
        rows.append([*zt.shape.unit_map.ravel().tolist(), *zt.zone.velocity.tolist()])
    return np.array(rows, dtype=np.float64).reshape(len(rows), 6)


class PlanKeywords(TypedDict):
    """The keywords of :func:`build_avoidance`, which :func:`build_problem` passes on
    (their defaults are there)."""

    dt: float
    horizon: int
    limits: VehicleLimits
    sensor_range: NotRequired[float]
    margin: NotRequired[float]
    model: NotRequired[Model]
    wind: NotRequired[Wind]


def build_avoidance(
    time: float,
    uav: UAVState,
    zones: Sequence[Zone],
    *,
    dt: float,
    horizon: int,
    limits: VehicleLimits,
    sensor_range: float = math.inf,
    margin: float = 0.0,
    model: Model = "paper",
    wind: Wind = NO_WIND,
) -> AvoidanceProblem:
    """Predict the zones over the horizon, keeping those in sensor range, their danger
    boundaries grown by ``margin``: the problem of avoidance alone (no target, e.g.
    once the track is lost), in the planner ``model`` (default (1) as printed; the
    field config's default is ``guidance.model``) and ``wind``."""
    if not all(math.isfinite(w) for w in wind):
        wind = NO_WIND
    steps = np.arange(horizon + 2) * dt
    tracks: list[ZoneTrack] = []
    pos = uav.position
    for z in zones:
        shape = danger_shape(z)
        centres = shape.track(time, steps)
        if shape.range_to(pos - centres[0]) > sensor_range:
            continue  # the centre's distance; a polygon's own, and a fence always kept
        tracks.append(ZoneTrack(z, centres, shape.grown(margin)))
    return AvoidanceProblem(time, uav, tuple(tracks), dt, horizon, limits, margin,
                            model=model, wind=wind)


def belief_information(target: TargetEstimate) -> tuple[float, float, float]:
    """``G_0 = P^-1`` for the ``belief`` objective: the inverse of the position block of
    the belief's covariance (the information on position, velocity marginalised), as
    the components (11, 12, 22)."""
    p = np.asarray(target.cov, dtype=float)[:2, :2]
    p = 0.5 * (p + p.T)
    det = float(p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0])
    if not (math.isfinite(det) and det > 0.0):
        return (0.0, 0.0, 0.0)
    return (float(p[1, 1]) / det, -float(p[0, 1]) / det, float(p[0, 0]) / det)


def build_problem(
    time: float,
    uav: UAVState,
    target: TargetEstimate,
    zones: Sequence[Zone],
    *,
    radar: RadarModel,
    objective: Objective = "d-optimal",
    height: float = 0.0,
    compiled: bool = False,
    **plan: Unpack[PlanKeywords],
) -> DecisionProblem:
    """:func:`build_avoidance` (its keywords, ``plan``, as there) plus the target mean
    predicted over the horizon and the tracking objective (for ``belief``, ``G_0`` from
    the target's covariance; slant geometry from a radar ``height`` m above the target's
    ground; ``compiled``: evaluate by the compiled kernels, where numba is installed)."""
    if objective not in get_args(Objective):
        raise ConfigError(f"unknown objective {objective!r}", key="objective")
    base = build_avoidance(time, uav, zones, **plan)
    if base.model not in get_args(Model):
        raise ConfigError(f"unknown planner model {base.model!r}", key="model")
    height = height if math.isfinite(height) and height > 0.0 else 0.0
    steps = np.arange(base.horizon + 2) * base.dt
    tgt = target.mean[:2] + np.outer(steps + (time - target.time), target.mean[2:])
    prior = belief_information(target) if objective == "belief" else (0.0, 0.0, 0.0)
    return DecisionProblem(time, uav, base.zones, base.dt, base.horizon, base.limits,
                           base.margin, tgt, radar, objective, prior, model=base.model,
                           wind=base.wind, height=height,
                           compiled=compiled and kernels.AVAILABLE)
