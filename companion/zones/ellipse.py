"""Ellipses (and so circles, :mod:`companion.zones.circle`): every test of
:class:`~companion.zones.base.ZoneShape` through the affine map ``A`` to the unit
circle (:func:`companion.maths.geometry.ellipse_map`).

Containment, ray intersection and tangency survive the map, so the collision cone is
the circle test in the mapped frame; distances do not, so the exact distance comes
from :func:`~companion.maths.geometry.ellipse_signed_distance` and the penalty uses
the first-order (Sampson) distance ``(rho - 1) / |grad rho|``, exact for a circle.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from companion.maths.geometry import (
    cone_holds,
    ellipse_first_order,
    ellipse_first_order_gradient,
    ellipse_map,
    ellipse_signed_distance,
)
from companion.types import FloatArray, Zone, ZoneKind
from companion.zones.base import ZoneShape


def axis_ratio(zone: Zone) -> float:
    """Semi-minor / semi-major of the zone's boundaries: the minor ratio, 1 for a
    circle's 0 or 1."""
    return zone.minor_ratio if 0.0 < zone.minor_ratio < 1.0 else 1.0


class Ellipse(ZoneShape):
    """The boundary of semi-major axis ``a`` (along the zone's orientation) and
    semi-minor ``a * ratio``, centred on the zone. Owns the zone's ``minor_ratio`` and
    ``orientation``."""

    __slots__ = ("_bound_ratio", "_grown", "_m", "a", "b", "ratio", "unit_map")

    kind: ClassVar[ZoneKind] = "ellipse"

    def __init__(
        self, zone: Zone, a: float, ratio: float, bound_ratio: float | None = None
    ) -> None:
        super().__init__(zone)
        self.a = a
        self.ratio = ratio
        self.b = a * ratio
        self._bound_ratio = ratio if bound_ratio is None else bound_ratio
        #: A with ``|A rel| <= 1`` exactly inside.
        self.unit_map: FloatArray = ellipse_map(a, self.b, zone.orientation)
        (a00, a01), (a10, a11) = self.unit_map.tolist()
        self._m = (a00, a01, a10, a11)  # python floats for the scalar forms
        self._grown: dict[float, Ellipse] = {}

    @classmethod
    def of(cls, zone: Zone, radius: float) -> Ellipse:
        """Semi-major axis ``radius``, the zone's axis ratio and orientation."""
        return cls(zone, radius, axis_ratio(zone))

    def grown(self, margin: float) -> Ellipse:
        """Both semi-axes grown by ``margin`` (the ellipse stays an ellipse; the true
        offset curve of an ellipse is not one, and lies inside this)."""
        if margin == 0.0:
            return self
        out = self._grown.get(margin)
        if out is None:
            a = self.a + margin
            ratio = (self.a * self.ratio + margin) / a
            out = type(self)(self.zone, a, ratio if 0.0 < ratio < 1.0 else 1.0,
                             self._bound_ratio)
            self._grown[margin] = out
        return out

    def signed_distance(self, rel: FloatArray) -> float:
        return ellipse_signed_distance(self.a, self.b, self.zone.orientation, rel)

    def level(self, rel: FloatArray) -> FloatArray:
        """``|A rel|``: the radius in the unit-circle frame."""
        return np.linalg.norm(rel @ self.unit_map.T, axis=-1)

    def level_and_gradient(self, rel: FloatArray) -> tuple[FloatArray, FloatArray]:
        amat = self.unit_map
        p = rel @ amat.T
        rho = np.linalg.norm(p, axis=-1)
        return rho, (p @ amat) / np.maximum(rho, 1e-9)[:, None]

    def clearance_bound(self, rel: FloatArray) -> float:
        """``(rho - 1) a r`` for the point ``rel`` (shape (1, 2)), ``r`` the axis ratio
        before any growing: no more than ``(rho - 1) b``, the least gap between the
        ellipse and its copy scaled by ``rho`` through the point."""
        return float(self.level(rel)[0] - 1.0) * (self.a * self._bound_ratio)

    def time_to_collision(self, rel: FloatArray, rel_vel: FloatArray) -> float | None:
        amat = self.unit_map
        p = amat @ (-rel)  # centre - UAV, in the unit-circle frame
        v = amat @ rel_vel
        d = float(np.hypot(p[0], p[1]))
        if d <= 1.0:
            return 0.0
        closing = float(p @ v)
        if not cone_holds(closing, float(np.hypot(v[0], v[1])), d):
            return None
        return (d - 1.0) / max(closing / d, 1e-9)

    def separation(self, rel: FloatArray) -> FloatArray:
        """The unit-circle radius scaled by the semi-major axis."""
        return np.linalg.norm(rel @ self.unit_map.T, axis=-1) * self.a

    def approx_distance(self, rx: float, ry: float) -> tuple[float, float, float, float]:
        a00, a01, a10, a11 = self._m
        d, gx, gy, gn, _, _, _ = ellipse_first_order(a00, a01, a10, a11, rx, ry)
        return d, gx, gy, gn

    def distance_and_gradient(self, rx: float, ry: float) -> tuple[float, float, float]:
        """The Sampson distance ``d = (rho - 1) / |g|`` (``g = grad rho``) and its exact
        gradient (:func:`~companion.maths.geometry.ellipse_first_order_gradient`)."""
        a00, a01, a10, a11 = self._m
        d, gx, gy, gn, _, _, rho = ellipse_first_order(a00, a01, a10, a11, rx, ry)
        return (d, *ellipse_first_order_gradient(a00, a01, a10, a11, gx, gy, gn, rho))

    def closing_in_cone(self, rx: float, ry: float, vx: float, vy: float) -> bool:
        a00, a01, a10, a11 = self._m
        qx = a00 * rx + a01 * ry
        qy = a10 * rx + a11 * ry
        rho = max(math.hypot(qx, qy), 1e-9)
        wx = a00 * vx + a01 * vy
        wy = a10 * vx + a11 * vy
        closing = -(qx * wx + qy * wy)  # (centre - UAV) . v_rel, circle frame
        return cone_holds(closing, math.hypot(wx, wy), rho)

