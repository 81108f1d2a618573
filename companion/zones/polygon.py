"""Polygons: fence exclusion polygons (no-fly) and inclusion fences (stay inside), behind
the :class:`~companion.zones.base.ZoneShape` protocol through their exact signed
distance field.

A polygon zone's no-fly boundary is the polygon itself; its danger boundary is the
polygon grown by the danger margin, i.e. the set within that distance of it, whose
signed distance outside is ``d - margin`` for the polygon's signed distance ``d``.
An inclusion fence is the same field with the sign flipped: positive inside the
allowed region, so "inside the zone" means outside the fence and growing the zone by
``m`` shrinks the allowed region by ``m``. Every test then follows from the field:

* the level function is ``1 + sd / L`` (``L`` the circumradius), so the constrained
  policy's ``level >= 1`` is ``sd >= 0`` and ``(level - 1) / |grad level|`` is ``sd``;
* the collision cone of an exclusion polygon is exact: the velocity ray comes within
  the growth of the polygon (or crosses it);
* an inclusion fence is left by every ray from inside, so its cone is the ray reaching
  the danger band within :data:`BOUNDARY_LOOKAHEAD_S` (sphere-traced along the ray).

Batches (the constrained policy's points, the escapes' grids) are numpy over the few
edges; single points (the penalty's inner loop, the cone) plain python. No geometry
library: a few vertices need none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from companion.types import FloatArray, Zone, ZoneKind
from companion.zones.base import ZoneShape

__all__ = ["BOUNDARY_LOOKAHEAD_S", "CIRCLE_SIDES", "Polygon", "circle_boundary",
           "polygon_distance", "polygon_problem", "polygon_zone"]

#: An inclusion fence counts as a threat when the velocity ray reaches its danger band
#: within this time (s): about the time a fixed wing needs to turn away from it (a
#: half turn at 35 deg bank and 25 m/s takes 11 s).
BOUNDARY_LOOKAHEAD_S = 15.0
#: Sphere-tracing steps along that ray, and the clearance (m) that counts as reaching it.
_TRACE_STEPS = 24
_TRACE_HIT_M = 0.5
#: Sides of the inscribed polygon standing for an inclusion circle (at most 0.2 % of
#: the radius inside the true circle, so the fence it makes is conservative).
CIRCLE_SIDES = 48


def polygon_distance(vertices: FloatArray, pts: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Signed distance (negative inside) from points ``(..., 2)`` to the polygon of
    ``vertices`` (k, 2), and its gradient (the unit outward direction), ``(..., 2)``.

    Distance: the nearest point over all edges; inside: the even-odd crossing rule.
    """
    p = np.asarray(pts, dtype=float)
    flat = p.reshape(-1, 2)
    a = vertices
    e = np.roll(vertices, -1, axis=0) - a  # (k, 2) edges
    ee = np.maximum(np.einsum("kd,kd->k", e, e), 1e-300)
    rel = flat[:, None, :] - a[None, :, :]  # (n, k, 2)
    t = np.clip(np.einsum("nkd,kd->nk", rel, e) / ee, 0.0, 1.0)
    diff = rel - t[..., None] * e[None]  # point - nearest point on each edge
    d2 = np.einsum("nkd,nkd->nk", diff, diff)
    k = np.argmin(d2, axis=1)
    rows = np.arange(len(flat))
    dist = np.sqrt(d2[rows, k])
    away = diff[rows, k]
    # Even-odd rule: edges straddling the point's north value, crossed east of it.
    y0, y1 = a[:, 0][None], (a[:, 0] + e[:, 0])[None]
    straddle = (y0 > flat[:, :1]) != (y1 > flat[:, :1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 1][None] + (flat[:, :1] - y0) * e[:, 1][None] / (y1 - y0)
    inside = (np.sum(straddle & (x_cross > flat[:, 1:]), axis=1) % 2) == 1
    sign = np.where(inside, -1.0, 1.0)
    # On the boundary (dist 0) fall back to the edge's outward normal (either is fine).
    normal = np.stack([e[k, 1], -e[k, 0]], axis=-1) / np.sqrt(ee[k])[:, None]
    grad = np.where(dist[:, None] > 1e-9, away / np.maximum(dist, 1e-12)[:, None], normal)
    grad = grad * sign[:, None]
    return (sign * dist).reshape(p.shape[:-1]), grad.reshape(p.shape)


def _point_field(edges: Sequence[tuple[float, float, float, float, float]], rx: float,
                 ry: float) -> tuple[float, float, float]:
    """:func:`polygon_distance` of one point in scalar arithmetic (the penalty's and the
    cone's inner loops: a few edges are cheaper in python than through numpy)."""
    best = math.inf
    bx = by = 0.0
    nx, ny = 1.0, 0.0
    inside = False
    for ax, ay, ex, ey, ee in edges:
        dx, dy = rx - ax, ry - ay
        t = (dx * ex + dy * ey) / ee
        t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
        qx, qy = dx - t * ex, dy - t * ey
        d2 = qx * qx + qy * qy
        if d2 < best:
            best, bx, by = d2, qx, qy
            nx, ny = ey, -ex
        if (ax > rx) != (ax + ex > rx) and ry < ay + (rx - ax) * ey / ex:
            inside = not inside
    dist = math.sqrt(best)
    if dist > 1e-9:
        gx, gy = bx / dist, by / dist
    else:
        nn = math.hypot(nx, ny)
        gx, gy = nx / nn, ny / nn
    if inside:
        return -dist, -gx, -gy
    return dist, gx, gy


def _ray_gap(edges: Sequence[tuple[float, float, float, float, float]], rx: float, ry: float,
             ux: float, uy: float, origin_gap: float) -> float:
    """Distance from the ray ``(rx, ry) + s (ux, uy)`` (s >= 0, unit direction) to the
    polygon's edges: 0 if it crosses one, else the least of the vertices' distances to
    the ray and ``origin_gap``, the origin's (the nearest points of a ray and a segment
    apart are at an endpoint of one of them)."""
    best = origin_gap
    for ax, ay, ex, ey, _ in edges:
        wx, wy = ax - rx, ay - ry
        den = ux * ey - uy * ex
        if abs(den) > 1e-12:
            s = (wx * ey - wy * ex) / den
            t = (wx * uy - wy * ux) / den
            if s >= 0.0 and 0.0 <= t <= 1.0:
                return 0.0
        along = wx * ux + wy * uy
        if along < 0.0:
            along = 0.0
        gap = math.hypot(wx - along * ux, wy - along * uy)
        if gap < best:
            best = gap
    return best


class Polygon(ZoneShape):
    """The polygon of the zone's ``vertices`` grown by ``grow`` (m); for an inclusion
    fence (``zone.inclusion``) the complement of the fence shrunk by ``grow``."""

    __slots__ = ("_edges", "_grown", "_sign", "grow", "scale", "vertices")

    kind: ClassVar[ZoneKind] = "polygon"

    def __init__(self, zone: Zone, grow: float) -> None:
        super().__init__(zone)
        if zone.vertices is None:
            raise ValueError("a polygon zone needs vertices")
        self.vertices: FloatArray = np.asarray(zone.vertices, dtype=float)
        self.grow = grow
        self._sign = -1.0 if zone.inclusion else 1.0
        self.scale = max(float(np.max(np.hypot(*self.vertices.T))), 1.0)
        nxt = np.roll(self.vertices, -1, axis=0) - self.vertices
        self._edges = [(float(a[0]), float(a[1]), float(e[0]), float(e[1]),
                        max(float(e @ e), 1e-300)) for a, e in zip(self.vertices, nxt,
                                                                    strict=True)]
        self._grown: dict[float, Polygon] = {}

    @classmethod
    def of(cls, zone: Zone, radius: float) -> Polygon:
        """The polygon grown by ``radius - r_nofly`` (so ``r_nofly`` gives the polygon
        and ``r_danger`` its danger band). Owns the zone's ``vertices`` and
        ``inclusion``."""
        return cls(zone, radius - zone.r_nofly)

    def grown(self, margin: float) -> Polygon:
        if margin == 0.0:
            return self
        out = self._grown.get(margin)
        if out is None:
            out = self._grown[margin] = Polygon(self.zone, self.grow + margin)
        return out

    def field(self, rel: FloatArray) -> tuple[FloatArray, FloatArray]:
        """This boundary's signed distance (negative inside the zone) over offsets
        ``(..., 2)``, and its gradient."""
        d, g = polygon_distance(self.vertices, rel)
        return self._sign * d - self.grow, self._sign * g

    def _at(self, rx: float, ry: float) -> tuple[float, float, float]:
        """(signed distance, gradient) of this boundary at one offset, in scalars."""
        d, gx, gy = _point_field(self._edges, rx, ry)
        sg = self._sign
        return sg * d - self.grow, sg * gx, sg * gy

    def signed_distance(self, rel: FloatArray) -> float:
        """Exact outside an exclusion polygon (and inside an inclusion fence); within
        the grown band the growth is subtracted from the polygon's distance."""
        return self._at(float(rel[0]), float(rel[1]))[0]

    def signed_distance_xy(self, rx: float, ry: float) -> float:
        return self._at(rx, ry)[0]

    def polygon_distance_xy(self, rx: float, ry: float) -> float:
        """The signed distance of the offset ``(rx, ry)`` to the polygon itself, before the
        growth (:meth:`signed_distance` is this minus :attr:`grow`): one field serves
        every boundary of the zone."""
        return self._sign * _point_field(self._edges, rx, ry)[0]

    def level(self, rel: FloatArray) -> FloatArray:
        return 1.0 + self.field(rel)[0] / self.scale

    def level_and_gradient(self, rel: FloatArray) -> tuple[FloatArray, FloatArray]:
        d, g = self.field(rel)
        return 1.0 + d / self.scale, g / self.scale

    def clearance_bound(self, rel: FloatArray) -> float:
        """The signed distance."""
        return self.signed_distance(np.asarray(rel, dtype=float).reshape(-1)[:2])

    def range_to(self, rel: FloatArray) -> float:
        """Distance to the boundary for the sensor-range filter; 0 for a fence (known)."""
        if self.zone.inclusion:
            return 0.0
        return max(self.signed_distance(rel), 0.0)

    def time_to_collision(self, rel: FloatArray, rel_vel: FloatArray) -> float | None:
        """Exclusion: the ray comes within the growth of the polygon (or crosses it),
        then the distance over the speed (a lower bound on the time). Inclusion: the
        time the ray reaches the danger band, if within :data:`BOUNDARY_LOOKAHEAD_S`."""
        return self._collision(float(rel[0]), float(rel[1]), float(rel_vel[0]),
                               float(rel_vel[1]))

    def _collision(self, rx: float, ry: float, vx: float, vy: float) -> float | None:
        d = self._at(rx, ry)[0]
        if d <= 0.0:
            return 0.0
        speed = math.hypot(vx, vy)
        if speed <= 1e-12:
            return None
        if not self.zone.inclusion:
            gap = _ray_gap(self._edges, rx, ry, vx / speed, vy / speed, d + self.grow)
            return d / speed if gap == 0.0 or gap < self.grow else None
        # Sphere tracing along the ray: the distance is 1-Lipschitz, so a step of the
        # current clearance cannot pass the band.
        t = 0.0
        for _ in range(_TRACE_STEPS):
            t += d / speed
            if t > BOUNDARY_LOOKAHEAD_S:
                return None
            d = self._at(rx + t * vx, ry + t * vy)[0]
            if d <= _TRACE_HIT_M:
                return t
        return None  # grazing the band: not converging onto it

    def separation(self, rel: FloatArray) -> FloatArray:
        """The signed distance (the escape maximises clearance itself)."""
        return self.field(rel)[0]

    def approx_distance(self, rx: float, ry: float) -> tuple[float, float, float, float]:
        d, gx, gy = self._at(rx, ry)
        return d, gx, gy, 1.0

    def closing_in_cone(self, rx: float, ry: float, vx: float, vy: float) -> bool:
        return self._collision(rx, ry, vx, vy) is not None


def polygon_problem(vertices: Sequence[Sequence[float]]) -> str:
    """Why ``vertices`` ((north, east) in order) is no usable polygon, "" if it is one:
    fewer than 3 vertices, non-finite, no area, or edges crossing each other."""
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
        return "a polygon needs at least 3 [north, east] vertices"
    if not np.all(np.isfinite(v)):
        return "polygon vertices must be finite"
    k = len(v)
    a, b = v, np.roll(v, -1, axis=0)
    for i in range(k):
        for j in range(i + 1, k):
            if j == i + 1 or (i == 0 and j == k - 1):
                continue  # neighbours share a vertex
            if _segments_cross(a[i], b[i], a[j], b[j]):
                return "the polygon's edges cross (self-intersecting)"
    x, y = v[:, 0], v[:, 1]
    if abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))) < 1e-9:
        return "the polygon has no area"
    return ""


def _segments_cross(p1: FloatArray, p2: FloatArray, q1: FloatArray, q2: FloatArray) -> bool:
    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 != 0 and d3 * d4 != 0:
        return True
    # Touching or collinear overlap counts as crossing (a degenerate boundary).
    def on(a: FloatArray, b: FloatArray, c: FloatArray, o: float) -> bool:
        return o == 0.0 and min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) \
            and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    return on(q1, q2, p1, d1) or on(q1, q2, p2, d2) or on(p1, p2, q1, d3) or on(p1, p2, q2, d4)


def polygon_zone(zone_id: int, vertices: Sequence[Sequence[float]], margin: float, *,
                 inclusion: bool = False, time: float = 0.0) -> Zone:
    """The static zone of the polygon ``vertices`` ((north, east), absolute) with a danger
    band ``margin`` m wide: centred on the vertices' mean, ``r_nofly`` the circumradius.
    Raises ValueError for an unusable polygon (:func:`polygon_problem`) or margin."""
    why = polygon_problem(vertices)
    if why:
        raise ValueError(why)
    if not (math.isfinite(margin) and margin >= 0.0):
        raise ValueError("the danger margin must be finite and >= 0")
    v = np.asarray(vertices, dtype=float)
    c = v.mean(axis=0)
    rel = v - c
    r = max(float(np.max(np.hypot(*rel.T))), 1e-3)
    return Zone(zone_id, float(c[0]), float(c[1]), r, r + margin, time=time,
                vertices=tuple((float(n), float(e)) for n, e in rel), inclusion=inclusion)


def circle_boundary(zone_id: int, north: float, east: float, radius: float,
                    margin: float) -> Zone:
    """An inclusion circle (a fence circle or FENCE_RADIUS about home) as the inclusion
    fence of its inscribed :data:`CIRCLE_SIDES`-gon."""
    ang = np.linspace(0.0, 2.0 * math.pi, CIRCLE_SIDES, endpoint=False)
    pts = np.stack([north + radius * np.cos(ang), east + radius * np.sin(ang)], axis=-1)
    return polygon_zone(zone_id, pts.tolist(), margin, inclusion=True)
