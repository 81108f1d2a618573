"""Property tests (hypothesis): angles, Fisher information, geometry and policies
over random inputs, including the UAV right above the target (r -> 0) and the UAV
inside a zone."""

from __future__ import annotations

import math
import os

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from companion.estimation import RadarModel
from companion.guidance.policies import POLICIES
from companion.guidance.problem import build_problem
from companion.maths.angles import wrap_pi, wrap_pi_array
from companion.maths.fisher import (
    fim_increment,
    fim_increment_grad,
    log_tracking_objective_and_grad,
    tracking_objective,
)
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Mode, TargetEstimate, UAVState, Zone
from companion.zones import in_collision_cone, signed_distance

# Deterministic by default (no example database written into the repo); set
# PROP_EXAMPLES / PROP_POLICY_EXAMPLES and PROP_RANDOM=1 for a longer exploratory run.
_DERANDOMIZE = os.environ.get("PROP_RANDOM", "") != "1"
FAST = settings(max_examples=int(os.environ.get("PROP_EXAMPLES", 60)), deadline=None,
                database=None, derandomize=_DERANDOMIZE)
SLOW = settings(max_examples=int(os.environ.get("PROP_POLICY_EXAMPLES", 30)), deadline=None,
                database=None, derandomize=_DERANDOMIZE,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


coord = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
small_coord = st.floats(-600.0, 600.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


# ------------------------------------------------------------------- angles
@FAST
@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrap_pi_range_and_congruence(a):
    w = wrap_pi(a)
    assert -math.pi < w <= math.pi
    k = (a - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))
    wa = float(wrap_pi_array(np.array([a]))[0])
    assert -math.pi < wa <= math.pi
    assert abs(wrap_pi(wa - w)) < 1e-9 * max(1.0, abs(a))


@FAST
@given(st.floats(-math.pi, math.pi, exclude_min=True))
def test_wrap_pi_identity_inside_interval(a):
    assert wrap_pi(a) == a or abs(wrap_pi(a) - a) < 1e-15


# ------------------------------------------------------------------- Fisher
rel_rows = st.lists(st.tuples(coord, coord), min_size=1, max_size=8)


@FAST
@given(rel_rows, st.floats(1e-3, 50.0), st.floats(1e-3, 0.5), st.floats(1e-5, 0.05))
def test_fisher_never_nan_with_r_floor(rows, r_floor, sr, sp):
    rel = np.array(rows, dtype=float)
    inc = fim_increment(rel, sr, sp, r_floor)
    assert np.all(np.isfinite(inc))
    # each increment is positive semi-definite (g11, g22 >= 0, det >= 0 up to rounding)
    assert np.all(inc[:, 0] >= 0) and np.all(inc[:, 2] >= 0)
    det = inc[:, 0] * inc[:, 2] - inc[:, 1] ** 2
    assert np.all(det >= -1e-9 * (inc[:, 0] * inc[:, 2] + 1e-300))
    assert np.all(np.isfinite(fim_increment_grad(rel, sr, sp, r_floor)))
    f = tracking_objective(rel, sr, sp, r_floor)
    assert math.isfinite(f) and f >= 0.0
    val, grad = log_tracking_objective_and_grad(rel, sr, sp, r_floor)
    assert math.isfinite(val)
    assert np.all(np.isfinite(grad))


@FAST
@given(st.floats(1e-3, 20.0))
def test_fisher_at_zero_range_is_finite(r_floor):
    rel = np.zeros((3, 2))
    val, grad = log_tracking_objective_and_grad(rel, 0.01, 1e-4, r_floor)
    assert math.isfinite(val) and np.all(np.isfinite(grad))
    assert np.all(np.isfinite(fim_increment(rel, 0.01, 1e-4, r_floor)))


@FAST
@given(st.tuples(small_coord, small_coord), angle, st.floats(0.0, 10.0))
def test_fisher_rotation_equivariance(p, rot, r_floor):
    """The information of a rotated geometry is the rotated information:
    dG(R p) = R dG(p) R^T (range and bearing information do not care about north)."""
    rel = np.array(p, dtype=float)
    assume(np.hypot(*rel) > 1.0)
    c, s = math.cos(rot), math.sin(rot)
    rmat = np.array([[c, -s], [s, c]])

    def mat(v):
        g = fim_increment(v[None, :], 0.01, 1e-4, r_floor)[0]
        return np.array([[g[0], g[1]], [g[1], g[2]]])

    ref = rmat @ mat(rel) @ rmat.T
    np.testing.assert_allclose(mat(rmat @ rel), ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


# ----------------------------------------------------------------- geometry
def _ray_hits(uav, vel, centre, a, b, orient):
    major = np.array([math.cos(orient), math.sin(orient)])
    minor = np.array([-math.sin(orient), math.cos(orient)])
    q0 = np.asarray(uav) - np.asarray(centre)
    m = np.outer(major, major) / a**2 + np.outer(minor, minor) / b**2
    qa, qb, qc = float(vel @ m @ vel), float(q0 @ m @ vel), float(q0 @ m @ q0) - 1.0
    if qc <= 0:
        return True, 1.0
    disc = qb * qb - qa * qc
    margin = min(abs(disc) / (qb * qb + abs(qa * qc) + 1e-300), qc)  # qc ~ 0: on boundary
    if qa > 0:
        margin = min(margin, abs(qb) / math.sqrt(qa * (qc + 1.0)))
    return (qa > 0 and qb < 0 and disc > 0), margin


@FAST
@given(
    st.tuples(small_coord, small_coord),
    st.tuples(st.floats(-40, 40), st.floats(-40, 40)),
    st.tuples(small_coord, small_coord),
    st.floats(10.0, 300.0),
    st.floats(0.05, 1.0),
    angle,
)
def test_collision_cone_equals_ray_ellipse_intersection(uav, vel, centre, a, ratio, orient):
    vel = np.array(vel)
    assume(np.hypot(*vel) > 1e-6)  # the cone treats |v| <= 1e-12 as standing still
    hit, margin = _ray_hits(np.array(uav), vel, np.array(centre), a, a * ratio, orient)
    assume(margin > 1e-6)
    zone = Zone(1, centre[0], centre[1], a / 2, a, minor_ratio=ratio, orientation=orient)
    assert in_collision_cone(np.array(centre) - np.array(uav), vel, zone, a) == hit


@FAST
@given(
    st.tuples(small_coord, small_coord),
    st.floats(10.0, 300.0),
    st.floats(0.05, 0.99),
    angle,
    st.floats(-2.0, 2.0),
    st.floats(-2.0, 2.0),
)
def test_signed_distance_ellipse_properties(centre, a, ratio, orient, su, sw):
    b = a * ratio
    major = np.array([math.cos(orient), math.sin(orient)])
    minor = np.array([-math.sin(orient), math.cos(orient)])
    u, w = su * a, sw * b
    point = np.array(centre) + u * major + w * minor
    zone = Zone(1, centre[0], centre[1], a / 2, a, minor_ratio=ratio, orientation=orient)
    d = signed_distance(zone, a, point)
    inside = su * su + sw * sw < 1.0 - 1e-9
    outside = su * su + sw * sw > 1.0 + 1e-9
    if inside:
        assert d <= 0.0
    if outside:
        assert d >= 0.0
    # |d| is the distance to the nearest boundary point: never more than to any sample,
    # and no less than the best sample minus the sampling resolution
    ts = np.linspace(0.0, 2 * np.pi, 4000, endpoint=False)
    dist = np.hypot(a * np.cos(ts) - u, b * np.sin(ts) - w)
    assert abs(d) <= dist.min() + 1e-6 * a
    assert abs(d) >= dist.min() - (2 * np.pi / 4000) * a
    # a circle of the same centre is bounded by the ellipse's axes
    assert math.hypot(u, w) - a - 1e-8 * a <= d <= math.hypot(u, w) - b + 1e-8 * a


# ----------------------------------------------------------------- policies
@st.composite
def decision_problems(draw):
    uav = UAVState(
        draw(st.floats(-500, 500)),
        draw(st.floats(-500, 500)),
        # mostly within the limits, sometimes not (telemetry can report anything)
        draw(st.one_of(st.floats(LIM.speed_min, LIM.speed_max),
                       st.sampled_from([0.0, 5.0, 35.0]))),
        draw(angle),
    )
    above = draw(st.booleans())
    if above:  # UAV right above the target (r -> 0)
        tgt_pos = [uav.north, uav.east]
    else:
        tgt_pos = [draw(st.floats(-1500, 1500)), draw(st.floats(-1500, 1500))]
    tgt_vel = [draw(st.floats(-20, 20)), draw(st.floats(-20, 20))]
    est = TargetEstimate(0.0, np.array(tgt_pos + tgt_vel, float), np.eye(4))
    zones = []
    for k in range(draw(st.integers(0, 3))):
        r_d = draw(st.floats(20.0, 300.0))
        inside = draw(st.booleans())
        if inside:  # UAV inside the zone
            off = draw(st.floats(0.0, 0.9)) * r_d * draw(st.sampled_from([0.2, 1.0]))
            ang = draw(angle)
            cn, ce = uav.north + off * math.cos(ang), uav.east + off * math.sin(ang)
        else:
            cn, ce = draw(st.floats(-900, 900)), draw(st.floats(-900, 900))
        ratio = draw(st.sampled_from([1.0, 0.5, 0.2]))
        vn, ve = draw(st.sampled_from([(0.0, 0.0), (10.0, -5.0), (-25.0, 0.0)]))
        zones.append(Zone(k + 1, cn, ce, 0.5 * r_d, r_d, vel_north=vn, vel_east=ve,
                          minor_ratio=ratio, orientation=draw(angle)))
    return build_problem(0.0, uav, est, zones, dt=1.0, horizon=5, limits=LIM,
                         radar=RadarModel())


@SLOW
@given(decision_problems(), st.sampled_from(sorted(POLICIES)))
def test_every_policy_returns_finite_controls_within_limits(problem, name):
    d = POLICIES[name]().decide(problem)
    assert math.isfinite(d.control.accel) and math.isfinite(d.control.bank)
    assert abs(d.control.accel) <= LIM.accel_max
    assert abs(d.control.bank) <= LIM.bank_max
    assert d.plan.shape == (2, 5) and np.all(np.isfinite(d.plan))
    assert np.all(np.abs(d.plan[0]) <= LIM.accel_max + 1e-9)
    assert np.all(np.abs(d.plan[1]) <= LIM.bank_max + 1e-9)
    assert d.mode in (Mode.TRACK, Mode.AVOID)
    if problem.threats() and name in ("hierarchical", "penalty"):
        assert d.mode == Mode.AVOID
    if name == "none":
        assert d.mode == Mode.TRACK
