"""The ellipse's collision quantities at the boundaries that matter for avoidance
(companion/zones/ellipse.py): inside the zone a collision is now (time 0); the clearance
bound, which the planner trusts as a lower bound on the gap, is ``(rho - 1) a r`` with
``r`` the zone's own axis ratio, also once the ellipse is grown by a margin; a polygon's
no-fly boundary is the polygon, its danger boundary the polygon grown by the margin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.types import Zone
from companion.zones import signed_distance
from companion.zones.ellipse import Ellipse
from companion.zones.polygon import polygon_zone

ZONE = Zone(1, 0.0, 0.0, 30.0, 60.0, minor_ratio=0.5, orientation=0.0)


def test_inside_the_zone_the_time_to_collision_is_zero() -> None:
    shape = Ellipse(ZONE, 60.0, 0.5)
    assert shape.time_to_collision(np.array([10.0, 0.0]), np.array([0.0, 20.0])) == 0.0


@pytest.mark.parametrize("margin", [0.0, 30.0])
def test_the_clearance_bound_never_exceeds_the_true_gap(margin: float) -> None:
    shape = Ellipse(ZONE, 60.0, 0.5).grown(margin)
    a = 60.0 + margin
    for angle in np.linspace(0.0, math.pi, 7):
        point = 200.0 * np.array([math.cos(angle), math.sin(angle)])
        bound = shape.clearance_bound(point[None, :])
        rho = float(shape.level(point[None, :])[0])
        assert bound == pytest.approx((rho - 1.0) * a * 0.5)
        gap = shape.signed_distance(point)
        assert 0.0 < bound <= gap + 1e-9


def test_a_polygons_nofly_boundary_is_the_polygon_and_its_danger_band_the_margin() -> None:
    square = polygon_zone(4, [(0.0, 0.0), (0.0, 100.0), (100.0, 100.0), (100.0, 0.0)], 30.0)
    corner = np.array([0.0, 0.0])
    assert signed_distance(square, square.r_nofly, corner) == pytest.approx(0.0, abs=1e-9)
    assert signed_distance(square, square.r_danger, corner) == pytest.approx(-30.0, abs=1e-9)
