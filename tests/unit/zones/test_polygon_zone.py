"""Polygon zones and inclusion fences: the signed distance, its gradient, growth, the
collision cone and the level function against independent brute-force references
(dense boundary sampling, a fine march along the ray, shapely-free even-odd tests)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.types import Zone
from companion.zones import (
    Polygon,
    circle_boundary,
    danger_shape,
    nofly_shape,
    polygon_problem,
    polygon_zone,
    signed_distance,
)
from companion.zones.base import ZoneShape
from companion.zones.polygon import BOUNDARY_LOOKAHEAD_S, polygon_distance

Verts = Sequence[tuple[float, float]]
Point = tuple[float, float]

PENTAGON = [(-140.0, 1050.0), (90.0, 980.0), (160.0, 1240.0), (-20.0, 1380.0),
            (-170.0, 1230.0)]
#: A non-convex polygon (an L) where the nearest edge changes across the notch.
ELL = [(0.0, 0.0), (300.0, 0.0), (300.0, 100.0), (100.0, 100.0), (100.0, 300.0), (0.0, 300.0)]


def boundary_samples(vertices: Verts, per_edge: int = 4000) -> np.ndarray:
    v = np.asarray(vertices, dtype=float)
    w = np.roll(v, -1, axis=0)
    t = np.linspace(0.0, 1.0, per_edge)[None, :, None]
    return (v[:, None, :] + t * (w - v)[:, None, :]).reshape(-1, 2)


def inside_by_winding(vertices: Verts, p: Point) -> bool:
    """Winding number (an independent inside test)."""
    v = np.asarray(vertices, dtype=float) - np.asarray(p, dtype=float)
    ang = np.arctan2(v[:, 1], v[:, 0])
    turn = np.diff(np.concatenate([ang, ang[:1]]))
    turn = (turn + math.pi) % (2 * math.pi) - math.pi
    return abs(float(turn.sum())) > math.pi


def brute_signed(vertices: Verts, p: Point) -> float:
    d = float(np.min(np.hypot(*(boundary_samples(vertices) - np.asarray(p)).T)))
    return -d if inside_by_winding(vertices, p) else d


points = st.tuples(st.floats(-600, 900), st.floats(-600, 900))


@settings(max_examples=80, deadline=None)
@given(points)
def test_signed_distance_matches_dense_boundary_sampling(p: Point) -> None:
    for verts in (ELL, [(n - 0.0, e - 1200.0) for n, e in PENTAGON]):
        d, _ = polygon_distance(np.asarray(verts), np.asarray([p]))
        # the sampling step bounds the reference's error (<= 0.05 m here)
        assert float(d[0]) == pytest.approx(brute_signed(verts, p), abs=0.06)


@settings(max_examples=60, deadline=None)
@given(points)
def test_gradient_is_the_unit_direction_of_steepest_ascent(p: Point) -> None:
    v = np.asarray(ELL)
    d, g = polygon_distance(v, np.asarray([p]))
    assume(abs(float(d[0])) > 1.0)
    h = 1e-4
    num = [(polygon_distance(v, np.asarray([[p[0] + h * (k == 0), p[1] + h * (k == 1)]]))[0][0]
            - polygon_distance(v, np.asarray([[p[0] - h * (k == 0), p[1] - h * (k == 1)]]))[0][0])
           / (2 * h) for k in (0, 1)]
    assume(math.hypot(*num) > 0.999)  # off the medial axis (where d is not smooth)
    assert np.allclose(g[0], num, atol=1e-4)
    assert math.hypot(*g[0]) == pytest.approx(1.0)


def test_zone_boundaries_are_the_polygon_and_the_polygon_grown_by_the_margin() -> None:
    z = polygon_zone(1, PENTAGON, 60.0)
    assert z.vertices is not None and not z.inclusion
    assert z.r_danger - z.r_nofly == pytest.approx(60.0)
    far = (-400.0, 1200.0)  # south of the polygon, well outside
    exact = brute_signed(PENTAGON, far)
    assert signed_distance(z, z.r_nofly, np.asarray(far)) == pytest.approx(exact, abs=0.06)
    assert signed_distance(z, z.r_danger, np.asarray(far)) == pytest.approx(exact - 60.0,
                                                                           abs=0.06)
    grown = danger_shape(z).grown(15.0)
    c = z.centre_at(0.0)
    assert grown.signed_distance(np.asarray(far) - c) == pytest.approx(exact - 75.0, abs=0.06)


@settings(max_examples=60, deadline=None)
@given(points)
def test_an_inclusion_fence_is_the_same_field_with_the_sign_flipped(p: Point) -> None:
    fence = polygon_zone(2, ELL, 40.0, inclusion=True)
    c = fence.centre_at(0.0)
    rel = np.asarray(p) - c
    d_poly = float(polygon_distance(np.asarray(ELL), np.asarray([p]))[0][0])
    assert nofly_shape(fence).signed_distance(rel) == pytest.approx(-d_poly)
    assert danger_shape(fence).signed_distance(rel) == pytest.approx(-d_poly - 40.0)
    # the level function: below 1 exactly where the signed distance is negative
    lvl = float(danger_shape(fence).level(rel[None, :])[0])
    assert (lvl < 1.0) == (-d_poly - 40.0 < 0.0)


def test_level_gradient_gives_the_signed_distance_as_clearances_compute_it() -> None:
    shape = danger_shape(polygon_zone(1, PENTAGON, 60.0)).grown(15.0)
    rel = np.array([[-300.0, 0.0], [0.0, 400.0], [10.0, 10.0]])
    rho, grad = shape.level_and_gradient(rel)
    d = (rho - 1.0) / np.hypot(grad[:, 0], grad[:, 1])
    assert np.allclose(d, [shape.signed_distance(r) for r in rel])


def march_hits(shape: ZoneShape, rel: np.ndarray, vel: np.ndarray, t_max: float,
               dt: float = 0.01) -> bool:
    """Reference cone: march along the relative motion looking for the boundary."""
    assert isinstance(shape, Polygon)
    ts = np.arange(0.0, t_max, dt)
    pts = np.asarray(rel)[None, :] + ts[:, None] * np.asarray(vel)[None, :]
    return bool(np.any(shape.field(pts)[0] <= 0.0))


@settings(max_examples=150, deadline=None)
@given(st.floats(0.0, 2 * math.pi), st.floats(0.0, 2 * math.pi), st.floats(350.0, 900.0))
def test_exclusion_cone_matches_a_march_along_the_ray(bearing: float, heading: float,
                                                     dist: float) -> None:
    shape = danger_shape(polygon_zone(1, ELL, 40.0))
    c = shape.zone.centre_at(0.0)
    rel = np.array([math.cos(bearing), math.sin(bearing)]) * dist + (150.0 - c[0], 150.0 - c[1])
    vel = 20.0 * np.array([math.cos(heading), math.sin(heading)])
    assume(shape.signed_distance(rel) > 1.0)
    hit = march_hits(shape, rel, vel, t_max=200.0)
    # screen out near-tangent rays, where a finite march and the exact test may differ
    near = march_hits(danger_shape(polygon_zone(1, ELL, 41.0)), rel, vel, 200.0) != \
        march_hits(danger_shape(polygon_zone(1, ELL, 39.0)), rel, vel, 200.0)
    assume(not near)
    assert shape.in_cone(rel, vel) == hit
    assert shape.closing_in_cone(*rel.tolist(), *vel.tolist()) == hit


def test_exclusion_cone_at_zero_growth_is_the_polygon_itself() -> None:
    shape = nofly_shape(polygon_zone(1, ELL, 40.0))
    c = shape.zone.centre_at(0.0)
    rel = np.array([-200.0, 50.0]) - c
    assert shape.in_cone(rel, np.array([20.0, 0.0]))  # straight at the edge 0..300
    assert not shape.in_cone(rel, np.array([-20.0, 0.0]))  # away
    assert shape.time_to_collision(np.array([50.0, 50.0]) - c, np.array([1.0, 0.0])) == 0.0


@settings(max_examples=120, deadline=None)
@given(st.floats(-250.0, 250.0), st.floats(-250.0, 250.0), st.floats(0.0, 2 * math.pi))
def test_inclusion_cone_is_the_band_reached_within_the_look_ahead(n: float, e: float,
                                                                 heading: float) -> None:
    fence = circle_boundary(3, 0.0, 0.0, 600.0, 50.0)
    shape = danger_shape(fence)
    rel = np.array([n, e])
    vel = 25.0 * np.array([math.cos(heading), math.sin(heading)])
    # reference: the circle of radius 600 cos(pi/48) - 50 (the inscribed polygon's
    # apothem bounds it inside, the circumcircle outside)
    eta = shape.time_to_collision(rel, vel)
    t_hit_out = _exit_time(rel, vel, 600.0 - 50.0)
    t_hit_in = _exit_time(rel, vel, 600.0 * math.cos(math.pi / 48) - 50.0)
    if t_hit_in > BOUNDARY_LOOKAHEAD_S + 0.5:
        assert eta is None
    if t_hit_out < BOUNDARY_LOOKAHEAD_S - 0.5:
        assert eta is not None and t_hit_in - 0.1 <= eta <= t_hit_out + 0.1


def _exit_time(rel: np.ndarray, vel: np.ndarray, radius: float) -> float:
    a = float(vel @ vel)
    b = 2.0 * float(rel @ vel)
    c = float(rel @ rel) - radius * radius
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


def test_fence_is_always_in_sensor_range_and_a_polygon_by_its_own_distance() -> None:
    fence = danger_shape(circle_boundary(3, 0.0, 0.0, 5000.0, 50.0))
    assert fence.range_to(np.array([0.0, 0.0])) == 0.0
    poly = danger_shape(polygon_zone(1, ELL, 40.0))
    c = poly.zone.centre_at(0.0)
    rel = np.array([-500.0, 50.0]) - c
    assert poly.range_to(rel) == pytest.approx(poly.signed_distance(rel))
    assert poly.range_to(np.zeros(2)) == 0.0  # inside


def test_separation_orders_like_the_clearance() -> None:
    shape = danger_shape(polygon_zone(1, PENTAGON, 60.0))
    rel = np.array([[[-300.0, 0.0], [-500.0, 0.0]]])
    sep = shape.separation(rel)
    assert sep.shape == (1, 2) and sep[0, 1] > sep[0, 0]


@pytest.mark.parametrize(("verts", "why"), [
    ([(0, 0), (1, 1)], "at least 3"),
    ([(0, 0), (100, 100), (100, 0), (0, 100)], "self-intersecting"),
    ([(0, 0), (50, 50), (100, 100)], "no area"),
])
def test_unusable_polygons_are_refused(verts: Verts, why: str) -> None:
    assert why in polygon_problem(verts)
    with pytest.raises(ValueError, match=why):
        polygon_zone(1, verts, 10.0)


def test_a_negative_margin_is_refused() -> None:
    assert polygon_problem(ELL) == ""
    with pytest.raises(ValueError, match="margin"):
        polygon_zone(1, ELL, -1.0)


def test_circles_and_ellipses_are_unchanged_by_the_polygon_fields() -> None:
    z = Zone(1, 0.0, 0.0, 50.0, 100.0)
    assert z.vertices is None and not z.inclusion
    assert not isinstance(danger_shape(z), Polygon)


@pytest.mark.parametrize("inclusion", [False, True])
def test_shape_gradients_match_finite_differences(inclusion: bool) -> None:
    shape = danger_shape(polygon_zone(1, ELL, 40.0, inclusion=inclusion)).grown(15.0)
    assert isinstance(shape, Polygon)
    c = shape.zone.centre_at(0.0)
    h = 1e-4
    for p in ([-200.0, 50.0], [150.0, 40.0], [40.0, 230.0], [420.0, 380.0]):  # off the
        # medial axis (where the distance has no gradient)
        rel = np.asarray(p) - c
        steps = (np.array([h, 0.0]), np.array([0.0, h]))
        num_level = [(shape.level((rel + s)[None])[0] - shape.level((rel - s)[None])[0])
                     / (2 * h) for s in steps]
        assert np.allclose(shape.level_and_gradient(rel[None])[1][0], num_level, atol=1e-6)
        num_sd = [(shape.signed_distance(rel + s) - shape.signed_distance(rel - s)) / (2 * h)
                  for s in steps]
        d, gx, gy, gn = shape.approx_distance(float(rel[0]), float(rel[1]))
        assert d == pytest.approx(shape.signed_distance(rel))
        assert np.allclose([gx / gn, gy / gn], num_sd, atol=1e-5)


def test_scalar_distances_are_the_array_ones() -> None:
    """``signed_distance_xy`` (the simulator's per-step form) is ``signed_distance`` of
    the same offset for every shape, and a polygon's boundaries are its one field less
    their growth."""
    zones = [Zone(1, 5.0, -3.0, 30.0, 60.0), Zone(2, 0.0, 0.0, 30.0, 60.0, minor_ratio=0.4,
                                                  orientation=0.7),
             polygon_zone(3, [(0.0, 0.0), (100.0, 20.0), (60.0, 120.0)], 25.0),
             polygon_zone(4, [(-500.0, -500.0), (-500.0, 500.0), (500.0, 500.0),
                              (500.0, -500.0)], 40.0, inclusion=True)]
    rng = np.random.default_rng(2)
    for z in zones:
        for shape in (nofly_shape(z), danger_shape(z)):
            for rx, ry in rng.uniform(-700.0, 700.0, (200, 2)).tolist():
                d = shape.signed_distance(np.array([rx, ry]))
                assert shape.signed_distance_xy(rx, ry) == d
                if isinstance(shape, Polygon):
                    assert shape.polygon_distance_xy(rx, ry) - shape.grow == d
