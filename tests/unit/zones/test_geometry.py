"""Zone geometry: the zone shapes' unit-circle map, collision cone (circles, ellipses,
moving zones), signed distance and the forms the policies use. References are
independent: closest approach of the relative motion, the ray/ellipse quadratic in the
original frame, dense boundary sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from companion.types import Zone
from companion.zones import (
    Circle,
    Ellipse,
    danger_shape,
    in_collision_cone,
    nofly_shape,
    shape_of,
    signed_distance,
)


def unit_circle_map(zone: Zone, radius: float) -> np.ndarray:
    shape = shape_of(zone, radius)
    assert isinstance(shape, Ellipse)
    return shape.unit_map


def zone_axes(zone: Zone, radius: float) -> tuple[float, float]:
    shape = shape_of(zone, radius)
    assert isinstance(shape, Ellipse)
    return shape.a, shape.b


def circle(n=0.0, e=0.0, r=100.0, vn=0.0, ve=0.0, zid=1) -> Zone:
    return Zone(zid, n, e, 0.5 * r, r, vel_north=vn, vel_east=ve)


def ellipse(n, e, a, ratio, orient, zid=2) -> Zone:
    return Zone(zid, n, e, 0.5 * a, a, minor_ratio=ratio, orientation=orient)


def _axes_dirs(orient: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors of the major and minor axes in (north, east)."""
    major = np.array([math.cos(orient), math.sin(orient)])
    minor = np.array([-math.sin(orient), math.cos(orient)])
    return major, minor


def ray_hits_ellipse(uav, vel, centre, a, b, orient) -> tuple[bool, float]:
    """Does the ray uav + t vel (t >= 0) enter the open ellipse? Independent quadratic in
    the original frame. Returns (hit, discriminant margin) for degeneracy screening."""
    major, minor = _axes_dirs(orient)
    q0 = np.asarray(uav, float) - np.asarray(centre, float)
    v = np.asarray(vel, float)
    m = np.outer(major, major) / a**2 + np.outer(minor, minor) / b**2
    qa = float(v @ m @ v)
    qb = float(q0 @ m @ v)
    qc = float(q0 @ m @ q0) - 1.0
    if qc <= 0.0:
        return True, abs(qc)
    disc = qb * qb - qa * qc
    hit = qa > 0.0 and qb < 0.0 and disc > 0.0
    scale = qb * qb + abs(qa * qc) + 1e-300
    return hit, min(abs(disc) / scale, qc, abs(qb) / math.sqrt(qa * (qc + 1.0)) if qa > 0 else 0.0)


def min_distance_relative_motion(rel_pos, rel_vel) -> float:
    """Closest approach (t >= 0) of the obstacle to the UAV for relative position
    obstacle - UAV and UAV velocity relative to the obstacle."""
    p = np.asarray(rel_pos, float)  # obstacle - uav
    v = np.asarray(rel_vel, float)  # d(uav - obstacle)/dt
    # uav - obstacle at time t: -p + t v
    vv = float(v @ v)
    t = 0.0 if vv == 0.0 else max(0.0, float(p @ v) / vv)
    return float(np.hypot(*(-p + t * v)))


# ---------------------------------------------------------------- unit_circle_map
@pytest.mark.parametrize("orient", [0.0, 0.3, math.pi / 2, -1.2, math.pi])
def test_unit_circle_map_maps_boundary_to_unit_circle(orient):
    zone = ellipse(0.0, 0.0, 200.0, 0.25, orient)
    amat = unit_circle_map(zone, 200.0)
    major, minor = _axes_dirs(orient)
    np.testing.assert_allclose(np.linalg.norm(amat @ (200.0 * major)), 1.0)
    np.testing.assert_allclose(np.linalg.norm(amat @ (50.0 * minor)), 1.0)
    np.testing.assert_allclose(np.linalg.norm(amat @ (60.0 * minor)), 1.2)
    # a generic boundary point of the ellipse
    t = 0.7
    p = 200.0 * math.cos(t) * major + 50.0 * math.sin(t) * minor
    assert np.linalg.norm(amat @ p) == pytest.approx(1.0)
    assert zone_axes(zone, 200.0) == (200.0, 50.0)


def test_unit_circle_map_circle_and_degenerate_ratio():
    np.testing.assert_allclose(unit_circle_map(circle(r=80.0), 80.0), np.eye(2) / 80.0,
                               atol=1e-18)
    # minor_ratio 0 (MAVLink's "circle") is treated as a circle
    z0 = Zone(1, 0, 0, 40.0, 80.0, minor_ratio=0.0, orientation=0.4)
    assert zone_axes(z0, 80.0) == (80.0, 80.0)
    rel = np.array([[30.0, -50.0], [80.0, 0.0]])
    np.testing.assert_allclose(shape_of(z0, 80.0).level(rel), np.hypot(*rel.T) / 80.0)


# ----------------------------------------------------------------- collision cone
def test_head_on_is_in_cone():
    assert in_collision_cone(np.array([500.0, 0.0]), np.array([20.0, 0.0]), circle(), 100.0)


def test_perpendicular_is_not_in_cone():
    assert not in_collision_cone(np.array([500.0, 0.0]), np.array([0.0, 20.0]), circle(),
                                 100.0)


def test_moving_away_is_not_in_cone():
    assert not in_collision_cone(np.array([500.0, 0.0]), np.array([-20.0, 0.0]), circle(),
                                 100.0)
    # slightly off "away", pointing back past the zone
    assert not in_collision_cone(np.array([500.0, 0.0]), np.array([-20.0, 1.0]), circle(),
                                 100.0)


def test_zero_velocity_outside_is_not_in_cone():
    assert not in_collision_cone(np.array([500.0, 0.0]), np.zeros(2), circle(), 100.0)


@pytest.mark.parametrize("vel", [(20.0, 0.0), (-20.0, 0.0), (0.0, 5.0), (0.0, 0.0)])
def test_inside_zone_is_always_a_collision(vel):
    assert in_collision_cone(np.array([30.0, -40.0]), np.array(vel), circle(), 100.0)
    # on the boundary counts as inside (docs/conventions.md, Metrics: "inside or on")
    assert in_collision_cone(np.array([100.0, 0.0]), np.array(vel), circle(), 100.0)


@pytest.mark.parametrize(("d", "radius"), [(200.0, 100.0), (500.0, 150.0), (101.0, 100.0)])
def test_tangent_boundary_and_just_inside_outside(d, radius):
    half = math.asin(radius / d)
    rel = np.array([d, 0.0])

    def vel(angle: float) -> np.ndarray:
        return 25.0 * np.array([math.cos(angle), math.sin(angle)])

    for sign in (1.0, -1.0):
        assert in_collision_cone(rel, vel(sign * (half - 1e-6)), circle(r=radius), radius)
        assert not in_collision_cone(rel, vel(sign * (half + 1e-6)), circle(r=radius), radius)


def test_exact_tangent_is_not_in_cone_strict_inequality():
    """d = 2, R = 1: half-angle 30 deg. With v = (sqrt(.75), .5) the code's cosine is
    bit-for-bit sqrt(1 - 1/d^2), so the strict '<' must report no collision."""
    v = np.array([math.sqrt(0.75), 0.5])
    assert math.hypot(v[0], v[1]) == 1.0  # precondition: the float geometry is exact
    assert not in_collision_cone(np.array([2.0, 0.0]), v, circle(r=1.0), 1.0)


def test_moving_obstacle_out_of_the_way_is_not_in_cone():
    """UAV flies straight at the obstacle, but the obstacle crosses fast enough that
    the relative velocity misses it."""
    uav_v = np.array([20.0, 0.0])
    zone = circle(200.0, 0.0, 50.0, vn=0.0, ve=40.0)
    rel_pos = np.array([200.0, 0.0])
    rel_vel = uav_v - zone.velocity
    assert in_collision_cone(rel_pos, uav_v, circle(r=50.0), 50.0)  # static: in cone
    assert min_distance_relative_motion(rel_pos, rel_vel) > 50.0  # reference: a miss
    assert not in_collision_cone(rel_pos, rel_vel, zone, 50.0)


def test_parallel_uav_and_zone_moving_into_its_path_is_in_cone():
    uav_v = np.array([20.0, 0.0])  # north
    zone = circle(200.0, 150.0, 50.0, vn=0.0, ve=-20.0)  # moving west, across the path
    rel_pos = np.array([200.0, 150.0])
    assert not in_collision_cone(rel_pos, uav_v, circle(r=50.0), 50.0)  # static: clear
    rel_vel = uav_v - zone.velocity
    assert min_distance_relative_motion(rel_pos, rel_vel) < 50.0  # reference: a hit
    assert in_collision_cone(rel_pos, rel_vel, zone, 50.0)


def test_cone_agrees_with_closest_approach_for_random_circles():
    rng = np.random.default_rng(42)
    checked = 0
    for _ in range(2000):
        radius = rng.uniform(20.0, 200.0)
        rel_pos = rng.uniform(-800.0, 800.0, 2)
        rel_vel = rng.uniform(-40.0, 40.0, 2)
        dmin = min_distance_relative_motion(rel_pos, rel_vel)
        if abs(dmin - radius) < 1e-6 * radius:
            continue  # tangent within rounding
        assert in_collision_cone(rel_pos, rel_vel, circle(r=radius), radius) == (dmin < radius)
        checked += 1
    assert checked > 1900


def test_ellipse_ray_through_long_side_is_in_cone():
    # major axis north (orientation 0), a = 200, b = 50; UAV west of it flying east,
    # crossing the long side at north = 150
    zone = ellipse(0.0, 0.0, 200.0, 0.25, 0.0)
    uav = np.array([150.0, -400.0])
    vel = np.array([0.0, 20.0])
    assert ray_hits_ellipse(uav, vel, (0, 0), 200.0, 50.0, 0.0)[0]
    assert in_collision_cone(-uav, vel, zone, 200.0)


def test_ellipse_miss_that_would_hit_the_circumscribed_circle():
    zone = ellipse(0.0, 0.0, 200.0, 0.25, 0.0)
    # flying north 80 m east of the major axis: inside radius 200, outside b = 50
    uav = np.array([-400.0, 80.0])
    vel = np.array([20.0, 0.0])
    assert in_collision_cone(-uav, vel, circle(r=200.0), 200.0)
    assert not ray_hits_ellipse(uav, vel, (0, 0), 200.0, 50.0, 0.0)[0]
    assert not in_collision_cone(-uav, vel, zone, 200.0)
    # 30 m east of the axis: a hit
    uav2 = np.array([-400.0, 30.0])
    assert in_collision_cone(-uav2, vel, zone, 200.0)


def test_rotated_ellipse_orientation_clockwise_from_north():
    # major axis at 90 deg = east-west. A UAV south of the centre flying north 150 m
    # east of the centre hits it; the same offset with the major axis north misses.
    zone_ew = ellipse(0.0, 0.0, 200.0, 0.25, math.pi / 2)
    zone_ns = ellipse(0.0, 0.0, 200.0, 0.25, 0.0)
    uav = np.array([-500.0, 150.0])
    vel = np.array([25.0, 0.0])
    assert in_collision_cone(-uav, vel, zone_ew, 200.0)
    assert not in_collision_cone(-uav, vel, zone_ns, 200.0)


def test_cone_agrees_with_ray_ellipse_quadratic_for_random_ellipses():
    rng = np.random.default_rng(3)
    checked = hits = 0
    for _ in range(3000):
        a = rng.uniform(30.0, 300.0)
        ratio = rng.uniform(0.1, 1.0)
        orient = rng.uniform(-math.pi, math.pi)
        centre = rng.uniform(-300.0, 300.0, 2)
        uav = rng.uniform(-900.0, 900.0, 2)
        vel = rng.uniform(-40.0, 40.0, 2)
        hit, margin = ray_hits_ellipse(uav, vel, centre, a, a * ratio, orient)
        if margin < 1e-7:
            continue
        zone = ellipse(centre[0], centre[1], a, ratio, orient)
        assert in_collision_cone(centre - uav, vel, zone, a) == hit
        checked += 1
        hits += hit
    assert checked > 2800 and 100 < hits < checked - 100


# ----------------------------------------------------------------- signed distance
def test_signed_distance_circle_exact():
    z = circle(100.0, -50.0, 80.0)
    assert signed_distance(z, 80.0, np.array([100.0, 50.0])) == pytest.approx(20.0)
    assert signed_distance(z, 80.0, np.array([100.0, -50.0])) == pytest.approx(-80.0)
    assert signed_distance(z, 80.0, np.array([130.0, -10.0])) == pytest.approx(50.0 - 80.0)
    assert signed_distance(z, 40.0, np.array([130.0, -10.0])) == pytest.approx(10.0)


def test_signed_distance_moving_zone_uses_predicted_centre():
    z = Zone(1, 0.0, 0.0, 50.0, 100.0, vel_north=10.0, vel_east=-5.0, time=2.0)
    p = np.array([300.0, 0.0])
    # at t = 12 the centre is at (100, -50)
    assert signed_distance(z, 100.0, p, t=12.0) == pytest.approx(math.hypot(200.0, 50.0) - 100)
    assert signed_distance(z, 100.0, p) == pytest.approx(200.0)  # at its observation time


def ellipse_distance_by_sampling(a, b, orient, centre, point, n=20000) -> float:
    major, minor = _axes_dirs(orient)
    rel = np.asarray(point, float) - np.asarray(centre, float)
    u, w = float(rel @ major), float(rel @ minor)

    def dist(t: float) -> float:
        return math.hypot(a * math.cos(t) - u, b * math.sin(t) - w)

    ts = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    d = np.hypot(a * np.cos(ts) - u, b * np.sin(ts) - w)
    best = float("inf")
    for k in np.argsort(d)[:6]:  # refine around the few best samples (both branches)
        h = 2 * np.pi / n
        res = minimize_scalar(dist, bounds=(ts[k] - 2 * h, ts[k] + 2 * h), method="bounded",
                              options={"xatol": 1e-12})
        best = min(best, float(res.fun), float(d[k]))
    inside = (u / a) ** 2 + (w / b) ** 2 <= 1.0
    return -best if inside else best


ELLIPSE_POINTS = [
    (0.0, 0.0),  # centre: distance b
    (150.0, 0.0),  # on the major axis inside, beyond the evolute
    (60.0, 0.0),  # on the major axis inside, closest point off the vertex
    (0.0, 20.0),  # on the minor axis inside
    (0.0, 200.0),  # on the minor axis outside
    (400.0, 0.0),  # on the major axis outside
    (120.0, 30.0),
    (-180.0, -20.0),
    (250.0, 250.0),
    (30.0, 1e-3),  # just off the major axis
    (199.0, 0.5),
    (300.0, 1e-10),  # outside, just off the major axis
    (1e-10, 30.0),  # inside, just off the minor axis
]


@pytest.mark.parametrize("orient", [0.0, 0.6, -2.0])
@pytest.mark.parametrize("uw", ELLIPSE_POINTS)
def test_signed_distance_ellipse_vs_dense_sampling(orient, uw):
    a, ratio = 200.0, 0.3
    b = a * ratio
    centre = np.array([50.0, -70.0])
    major, minor = _axes_dirs(orient)
    point = centre + uw[0] * major + uw[1] * minor
    zone = ellipse(centre[0], centre[1], a, ratio, orient)
    ref = ellipse_distance_by_sampling(a, b, orient, centre, point)
    got = signed_distance(zone, a, point)
    assert got == pytest.approx(ref, abs=1e-6)
    if (uw[0] / a) ** 2 + (uw[1] / b) ** 2 < 1.0:
        assert got < 0.0


def test_signed_distance_ellipse_random_points():
    rng = np.random.default_rng(11)
    for _ in range(60):
        a = rng.uniform(50.0, 300.0)
        ratio = rng.uniform(0.1, 0.95)
        orient = rng.uniform(-math.pi, math.pi)
        centre = rng.uniform(-100.0, 100.0, 2)
        point = centre + rng.uniform(-1.5 * a, 1.5 * a, 2)
        zone = ellipse(centre[0], centre[1], a, ratio, orient)
        ref = ellipse_distance_by_sampling(a, a * ratio, orient, centre, point)
        assert signed_distance(zone, a, point) == pytest.approx(ref, abs=1e-6 * a)


def test_signed_distance_ellipse_zero_ratio_is_circle():
    z0 = Zone(1, 10.0, 10.0, 40.0, 80.0, minor_ratio=0.0, orientation=0.4)
    assert signed_distance(z0, 80.0, np.array([10.0, 130.0])) == pytest.approx(40.0)
    assert signed_distance(z0, 80.0, np.array([10.0, 50.0])) == pytest.approx(-40.0)


@pytest.mark.parametrize("u", [30.0, 150.0])
def test_signed_distance_ellipse_interior_point_just_off_major_axis(u):
    a, b = 200.0, 60.0
    zone = ellipse(0.0, 0.0, a, b / a, 0.0)
    worst = 0.0
    for w in (1e-11, 1e-10, 1e-9):
        ref = ellipse_distance_by_sampling(a, b, 0.0, (0.0, 0.0), (u, w))
        worst = max(worst, abs(signed_distance(zone, a, np.array([u, w])) - ref))
    # distance is 1-Lipschitz: the on-axis answer is within 1e-9 m of the truth here
    assert worst < 1e-4


def test_signed_distance_ellipse_far_from_origin_on_major_axis():
    a, b, orient = 200.0, 60.0, 2.7
    centre = np.array([30000.0, 20000.0])
    major, _ = _axes_dirs(orient)
    zone = ellipse(centre[0], centre[1], a, b / a, orient)
    point = centre + 30.0 * major  # inside, on the major axis up to rounding (~1e-12 m)
    ref = ellipse_distance_by_sampling(a, b, orient, centre, point)
    assert ref == pytest.approx(-59.2536, abs=1e-3)
    assert signed_distance(zone, a, point) == pytest.approx(ref, abs=1e-3)


# ------------------------------------------------------------ the shape protocol
def test_shape_of_picks_circle_or_ellipse_and_the_boundaries():
    z = Zone(1, 10.0, 20.0, 40.0, 80.0, minor_ratio=0.5, orientation=0.3)
    assert type(shape_of(z, 80.0)) is Ellipse
    assert type(shape_of(circle(), 100.0)) is Circle
    assert danger_shape(z).a == 80.0 and nofly_shape(z).a == 40.0  # type: ignore[attr-defined]
    assert danger_shape(z).b == pytest.approx(40.0)  # type: ignore[attr-defined]


def test_shape_motion_predicts_the_centre():
    z = Zone(1, 100.0, 0.0, 40.0, 80.0, vel_north=-2.0, vel_east=3.0, time=5.0)
    shape = danger_shape(z)
    np.testing.assert_allclose(shape.centre_at(7.0), [96.0, 6.0])
    track = shape.track(7.0, np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(track, [[96.0, 6.0], [94.0, 9.0], [92.0, 12.0]])


@pytest.mark.parametrize("ratio", [1.0, 0.4])
def test_grown_shape_is_the_boundary_pushed_out_by_the_margin(ratio):
    z = Zone(1, 0.0, 0.0, 40.0, 100.0, minor_ratio=ratio, orientation=0.7)
    shape = danger_shape(z)
    grown = shape.grown(15.0)
    assert shape.grown(0.0) is shape and shape.grown(15.0) is grown
    major, minor = _axes_dirs(0.7)
    assert grown.level(115.0 * major) == pytest.approx(1.0)
    assert grown.level((100.0 * ratio + 15.0) * minor) == pytest.approx(1.0)
    assert grown.signed_distance(115.0 * major) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("ratio", [1.0, 0.3])
def test_level_gradient_and_clearance_bound(ratio):
    shape = danger_shape(Zone(1, 0.0, 0.0, 40.0, 100.0, minor_ratio=ratio, orientation=-0.4))
    rng = np.random.default_rng(3)
    rel = rng.uniform(-300.0, 300.0, (20, 2))
    rho, grad = shape.level_and_gradient(rel)
    np.testing.assert_allclose(rho, shape.level(rel))
    for k in range(2):
        step = np.zeros(2)
        step[k] = 1e-5
        num = (shape.level(rel + step) - shape.level(rel - step)) / 2e-5
        np.testing.assert_allclose(grad[:, k], num, rtol=1e-6, atol=1e-9)
    for r in rel:
        d = shape.signed_distance(r)
        if d > 0.0:
            assert shape.clearance_bound(r[None, :]) <= d + 1e-9


@pytest.mark.parametrize("ratio", [1.0, 0.5])
def test_scalar_forms_agree_with_the_array_forms(ratio):
    """The penalty's scalar distance and cone test against signed_distance and in_cone."""
    shape = danger_shape(Zone(1, 0.0, 0.0, 40.0, 100.0, minor_ratio=ratio, orientation=0.9))
    rng = np.random.default_rng(11)
    for _ in range(200):
        rel = rng.uniform(-400.0, 400.0, 2)
        vel = rng.uniform(-30.0, 30.0, 2)
        d, gx, gy, gn = shape.approx_distance(float(rel[0]), float(rel[1]))
        exact = shape.signed_distance(rel)
        assert math.copysign(1.0, d) == math.copysign(1.0, exact) or abs(exact) < 1e-9
        if ratio == 1.0:
            assert d == pytest.approx(exact, abs=1e-9)
            np.testing.assert_allclose(np.array([gx, gy]) / gn, rel / np.hypot(*rel))
        if exact > 0.0:
            assert shape.closing_in_cone(*map(float, rel), *map(float, vel)) == shape.in_cone(
                rel, vel)


def test_circle_separation_is_euclidean_and_ellipse_is_scaled_level():
    rel = np.array([[30.0, 40.0], [0.0, -10.0]])
    np.testing.assert_allclose(danger_shape(circle(r=100.0)).separation(rel), [50.0, 10.0])
    shape = danger_shape(ellipse(0.0, 0.0, 200.0, 0.25, 0.0))
    np.testing.assert_allclose(shape.separation(rel), shape.level(rel) * 200.0)


@pytest.mark.parametrize("ratio", [1.0, 0.5, 0.2])
def test_distance_gradient_is_the_derivative_of_the_first_order_distance(ratio):
    """The penalty's adjoint: ``distance_and_gradient``'s gradient is the central
    difference of ``approx_distance`` (for an ellipse the Sampson distance's gradient
    includes the change of ``|grad rho|``; a circle's is the outward direction)."""
    shape = danger_shape(Zone(1, 0.0, 0.0, 40.0, 100.0, minor_ratio=ratio, orientation=0.9))
    rng = np.random.default_rng(5)
    h = 1e-5
    for _ in range(100):
        rx, ry = map(float, rng.uniform(-400.0, 400.0, 2))
        d, ddx, ddy = shape.distance_and_gradient(rx, ry)
        assert d == shape.approx_distance(rx, ry)[0]
        num = [(shape.approx_distance(rx + h, ry)[0] - shape.approx_distance(rx - h, ry)[0])
               / (2 * h),
               (shape.approx_distance(rx, ry + h)[0] - shape.approx_distance(rx, ry - h)[0])
               / (2 * h)]
        np.testing.assert_allclose([ddx, ddy], num, rtol=1e-6, atol=1e-8)
