"""What a run is scored on: the metrics collected as it flies, the bank reversals and the
position NEES of its decisions, and the per-step clearance to each zone's boundaries."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from companion.types import FloatArray, Zone
from companion.zones import Circle, Ellipse, Polygon, ZoneShape


@dataclass
class RunMetrics:
    """What a run is judged on (docs/conventions.md, Metrics), collected as it flies."""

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


class ClearanceZone:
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
