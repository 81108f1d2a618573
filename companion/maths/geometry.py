"""Zone geometry and the collision cone (Chakravarthy & Ghose), circles and ellipses.

An ellipse is handled through the affine map ``A`` that turns it into the unit
circle: points inside, ray intersections (the cone test) and tangency are preserved
by affine maps, so every test is the circle test in the mapped frame. Distances are
not preserved: :func:`signed_distance` computes the true Euclidean distance to the
boundary.
"""

from __future__ import annotations

import math

import numpy as np

from companion.types import FloatArray, Zone


def zone_axes(zone: Zone, radius: float) -> tuple[float, float]:
    """Semi-major and semi-minor axes of the zone boundary of (semi-major) ``radius``."""
    ratio = zone.minor_ratio if 0.0 < zone.minor_ratio < 1.0 else 1.0
    return radius, radius * ratio


def unit_circle_map(zone: Zone, radius: float) -> FloatArray:
    """2x2 matrix A with ``|A (p - c)| <= 1`` exactly inside the boundary of ``radius``."""
    a, b = zone_axes(zone, radius)
    c, s = math.cos(zone.orientation), math.sin(zone.orientation)
    rot = np.array([[c, s], [-s, c]])  # rows: major axis, minor axis (in n, e)
    return np.diag([1.0 / a, 1.0 / b]) @ rot


def normalized_radius(zone: Zone, radius: float, rel: FloatArray) -> FloatArray:
    """``|A rel|`` for offsets ``rel`` (..., 2) from the centre: <= 1 inside."""
    amat = unit_circle_map(zone, radius)
    return np.linalg.norm(rel @ amat.T, axis=-1)


def in_collision_cone(rel_pos: FloatArray, rel_vel: FloatArray, zone: Zone, radius: float) -> bool:
    """Collision predicted for an obstacle at ``rel_pos`` (obstacle - UAV) and UAV velocity
    relative to it ``rel_vel``: inside the boundary, or closing with the velocity inside
    the cone of half-angle ``asin(R/d)`` (in the circle frame for an ellipse)."""
    amat = unit_circle_map(zone, radius)
    p = amat @ np.asarray(rel_pos, dtype=float)
    v = amat @ np.asarray(rel_vel, dtype=float)
    d = float(np.hypot(p[0], p[1]))
    if d <= 1.0:
        return True
    speed = float(np.hypot(v[0], v[1]))
    if speed <= 1e-12:
        return False
    closing = float(p @ v)
    if closing <= 0.0:
        return False
    cos_angle = min(1.0, closing / (d * speed))
    # angle < asin(1/d)  <=>  cos(angle) > cos(asin(1/d)) = sqrt(1 - 1/d^2)
    return cos_angle > math.sqrt(1.0 - 1.0 / (d * d))


def _ellipse_distance(a: float, b: float, u: float, w: float) -> float:
    """Unsigned distance from (u, w) to the ellipse u^2/a^2 + w^2/b^2 = 1 (a >= b > 0).

    Works in the first quadrant and solves for the closest point's parameter by
    bisection on Eberly's monotone function; robust for points on the axes.
    """
    u, w = abs(u), abs(w)
    # Within 1e-6 b of the major axis treat the point as on it: the distance is
    # 1-Lipschitz, so the error is at most w, while the bisection below loses
    # relative precision there (s + 1 -> 0).
    if w <= 1e-6 * b:
        if u < a - b * b / a:
            # Closest point off the major-axis vertex (interior, near the centre).
            x0 = a * a * u / (a * a - b * b)
            y0 = b * math.sqrt(max(0.0, 1.0 - (x0 / a) ** 2))
            return math.hypot(x0 - u, y0)
        return abs(u - a)
    if u <= 1e-6 * b:
        return abs(w - b)
    z0, z1 = u / a, w / b
    g = z0 * z0 + z1 * z1 - 1.0
    if g == 0.0:
        return 0.0
    r0 = (a / b) ** 2
    n0 = r0 * z0
    s0 = z1 - 1.0
    s1 = 0.0 if g < 0 else math.hypot(n0, z1) - 1.0
    s = 0.0
    for _ in range(200):
        s = 0.5 * (s0 + s1)
        if s in (s0, s1):
            break  # bisected to the last bit (Eberly's termination)
        ratio0 = n0 / (s + r0)
        ratio1 = z1 / (s + 1.0)
        gs = ratio0 * ratio0 + ratio1 * ratio1 - 1.0
        if gs == 0.0:
            break
        if gs > 0:
            s0 = s
        else:
            s1 = s
    x = r0 * u / (s + r0)
    y = w / (s + 1.0)
    return math.hypot(x - u, y - w)


def signed_distance(zone: Zone, radius: float, point: FloatArray, t: float | None = None) -> float:
    """Signed Euclidean distance from ``point`` to the zone boundary of ``radius``.

    Negative inside. For a circle: distance to the centre minus the radius. ``t``
    selects the predicted centre of a moving zone (default: its observation time).
    """
    centre = zone.centre_at(zone.time if t is None else t)
    rel = np.asarray(point, dtype=float) - centre
    if zone.is_circle:
        return float(math.hypot(rel[0], rel[1]) - radius)
    a, b = zone_axes(zone, radius)
    c, s = math.cos(zone.orientation), math.sin(zone.orientation)
    u = rel[0] * c + rel[1] * s
    w = -rel[0] * s + rel[1] * c
    dist = _ellipse_distance(a, b, u, w)
    inside = (u / a) ** 2 + (w / b) ** 2 <= 1.0
    return -dist if inside else dist
