"""Ellipse geometry and the collision cone (Chakravarthy & Ghose), on plain numbers.

An ellipse is handled through the affine map ``A`` that turns it into the unit
circle: points inside, ray intersections (the cone test) and tangency are preserved
by affine maps, so every test is the circle test in the mapped frame. Distances are
not preserved: :func:`ellipse_signed_distance` computes the true Euclidean distance
to the boundary. A circle is the ellipse of equal axes. The zone shapes of
:mod:`companion.zones` are built on these functions.
"""

from __future__ import annotations

import math

import numpy as np

from companion.maths.jit import shared
from companion.types import FloatArray


def ellipse_map(a: float, b: float, orientation: float) -> FloatArray:
    """2x2 matrix A with ``|A rel| <= 1`` exactly inside the ellipse of semi-axes ``a``
    (major, at ``orientation`` clockwise from north) and ``b``, for offsets ``rel``
    from its centre."""
    c, s = math.cos(orientation), math.sin(orientation)
    rot = np.array([[c, s], [-s, c]])  # rows: major axis, minor axis (in n, e)
    return np.diag([1.0 / a, 1.0 / b]) @ rot


@shared
def cone_holds(closing: float, speed: float, d: float) -> bool:
    """The collision cone of the unit circle seen from distance ``d > 1``: the relative
    velocity (of norm ``speed``, with ``closing`` its component towards the centre times
    ``d``) is closing and within ``asin(1/d)`` of the line of sight."""
    if not (speed > 1e-12 and closing > 0.0):
        return False
    cos_angle = min(1.0, closing / (d * speed))
    # angle < asin(1/d)  <=>  cos(angle) > cos(asin(1/d)) = sqrt(1 - 1/d^2)
    return cos_angle > math.sqrt(1.0 - 1.0 / (d * d))



@shared
def ellipse_first_order(a00: float, a01: float, a10: float, a11: float, rx: float,
                        ry: float) -> tuple[float, float, float, float, float, float, float]:
    """The first-order (Sampson) distance from the offset ``(rx, ry)`` to the ellipse of
    unit map ``A = [[a00, a01], [a10, a11]]``: ``(d, gx, gy, gn, qx, qy, rho)`` with
    ``q = A r``, ``rho = |q|``, ``g = grad rho = A^T q / rho``, ``gn = |g|`` and
    ``d = (rho - 1) / gn`` (exact for a circle). The penalty (16) of both the Python
    zones and the compiled kernels."""
    qx = a00 * rx + a01 * ry
    qy = a10 * rx + a11 * ry
    rho = max(math.hypot(qx, qy), 1e-9)
    gx = (a00 * qx + a10 * qy) / rho
    gy = (a01 * qx + a11 * qy) / rho
    gn = max(math.hypot(gx, gy), 1e-12)
    return (rho - 1.0) / gn, gx, gy, gn, qx, qy, rho


@shared
def ellipse_first_order_gradient(a00: float, a01: float, a10: float, a11: float, gx: float,
                                 gy: float, gn: float, rho: float) -> tuple[float, float]:
    """The exact gradient of :func:`ellipse_first_order`'s ``d = (rho - 1) / |g|``:
    ``g / |g| - (rho - 1) / |g|^2 grad |g|``, where ``grad |g| = (M g - |g|^2 g) /
    (rho |g|)`` with ``M = A^T A`` (0 for a circle)."""
    m00, m01, m11 = a00 * a00 + a10 * a10, a00 * a01 + a10 * a11, a01 * a01 + a11 * a11
    g2 = gn * gn
    k = (rho - 1.0) / (g2 * rho * gn)
    return (gx / gn - k * (m00 * gx + m01 * gy - g2 * gx),
            gy / gn - k * (m01 * gx + m11 * gy - g2 * gy))

def ellipse_distance(a: float, b: float, u: float, w: float) -> float:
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


def ellipse_signed_distance(a: float, b: float, orientation: float, rel: FloatArray) -> float:
    """Signed Euclidean distance from the offset ``rel`` (from the centre) to the ellipse
    of semi-axes ``a`` (major, at ``orientation``) and ``b``; negative inside."""
    c, s = math.cos(orientation), math.sin(orientation)
    u = rel[0] * c + rel[1] * s
    w = -rel[0] * s + rel[1] * c
    dist = ellipse_distance(a, b, u, w)
    inside = (u / a) ** 2 + (w / b) ** 2 <= 1.0
    return -dist if inside else dist
