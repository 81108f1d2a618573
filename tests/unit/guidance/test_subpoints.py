"""Continuous-time safety: the arcs flown between waypoints
(``companion.maths.trajectory.arc_points``) against a fine integration of the
continuous kinematics, their Jacobian against central differences, and the
constrained policy keeping the flown path, not only the waypoints, out of the grown
zone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance.policies import ConstrainedParams, ConstrainedPolicy
from companion.guidance.problem import build_problem
from companion.maths.exact_step import G
from companion.maths.trajectory import arc_batch, arc_points, rollout, rollout_batch
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import TargetEstimate, UAVState, Zone

H = 5
DT = 1.0


def flown(uav: UAVState, plan: np.ndarray, n: int = 400) -> np.ndarray:
    """(t, north, east) along the path flown with each bank applied at once for a step
    (turn rate g tan(phi) / v), the speed ramping to the next speed of model (1) over the
    step, level over the last step: a fine midpoint integration, independent of the
    code under test."""
    x, y, v, th = uav.north, uav.east, uav.speed, uav.course
    out = []
    for j in range(H + 1):
        a, phi = (plan[0, j], plan[1, j]) if j < H else (0.0, 0.0)
        rate = (min(max(v + a * DT, LIM.speed_min), LIM.speed_max) - v) / DT
        for k in range(n):
            dt = DT / n
            vm = v + rate * dt / 2
            w = G * math.tan(phi) / vm
            x += vm * dt * math.cos(th + w * dt / 2)
            y += vm * dt * math.sin(th + w * dt / 2)
            th += w * dt
            v += rate * dt
            out.append(((j + (k + 1) / n) * DT, x, y))
    return np.array(out)


def random_plan(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-3.0, 3.0, H), rng.uniform(-0.6, 0.6, H)])


@pytest.mark.parametrize(("seed", "accelerate", "tolerance"),
                         [(0, False, 1e-6), (1, False, 1e-6), (2, True, 0.2), (3, True, 0.2)])
def test_arc_points_lie_on_the_flown_path(seed: int, accelerate: bool, tolerance: float) -> None:
    """Exact at constant speed; with the speed ramping, within the turn rate's variation."""
    uav = UAVState(10.0, -20.0, 18.0, 0.7)
    z = random_plan(seed)
    z[H + 2] = 0.0  # a level step among the turns
    if not accelerate:
        z[:H] = 0.0
    arcs = arc_points(rollout(uav, z, DT, LIM), z, DT, 4)
    path = flown(uav, np.vstack([z[:H], z[H:]]))
    assert arcs.points.shape == (H + 1, 4, 2)
    for j in range(H + 1):
        for m in range(4):
            t = arcs.times[j, m]
            assert t == pytest.approx((j + (m + 1) / 4) * DT)
            row = path[round(t / DT * 400) - 1]
            np.testing.assert_allclose(arcs.points[j, m], row[1:], atol=tolerance)


def test_arc_points_jacobian_vs_central_differences() -> None:
    uav = UAVState(0.0, 0.0, 21.0, -0.4)
    for seed in range(3):
        z = random_plan(100 + seed)
        z[H + 1] = 1e-7  # near-level: the series branch of sinc
        arcs = arc_points(rollout(uav, z, DT, LIM), z, DT, 4)
        assert arcs.d_points is not None
        num = np.zeros_like(arcs.d_points)
        for k in range(z.size):
            zp, zm = z.copy(), z.copy()
            zp[k] += 1e-6
            zm[k] -= 1e-6
            num[..., k] = (arc_points(rollout(uav, zp, DT, LIM, False), zp, DT, 4, False).points
                           - arc_points(rollout(uav, zm, DT, LIM, False), zm, DT, 4, False).points
                           ) / 2e-6
        np.testing.assert_allclose(arcs.d_points, num, atol=1e-6)


def test_the_batch_form_agrees() -> None:
    uav = UAVState(5.0, 5.0, 25.0, 2.0)
    plans = np.array([random_plan(s) for s in range(5)])
    pos, v, th = rollout_batch(uav, plans[:, :H], plans[:, H:], DT, LIM)
    pts, times = arc_batch(pos, v, th, plans[:, H:], DT, 3)
    for k, z in enumerate(plans):
        ro = rollout(uav, z, DT, LIM, jacobian=False)
        np.testing.assert_allclose(pos[k], ro.positions, atol=1e-9)
        arcs = arc_points(ro, z, DT, 3, jacobian=False)
        np.testing.assert_allclose(pts[k], arcs.points, atol=1e-9)
        np.testing.assert_allclose(times, arcs.times)


# A UAV at 139 m from a zone's centre, the target beyond it: the best plan curves
# round the grown boundary (115 m), and between waypoints the flown arcs cut inside.
ZONE = Zone(1, 114.7, 78.5, 50.0, 100.0)
UAV = UAVState(0.0, 0.0, 24.0, -0.68)
TARGET = TargetEstimate(0.0, np.array([322.7, 107.0, 0.0, 0.0]), np.eye(4) * 25.0)


def flown_clearance(plan: np.ndarray) -> float:
    path = flown(UAV, plan)
    return float(np.min(np.hypot(path[:, 1] - ZONE.north, path[:, 2] - ZONE.east)) - 115.0)


def test_waypoint_constraints_alone_let_the_flown_path_cut_the_margin() -> None:
    pb = build_problem(0.0, UAV, TARGET, [ZONE], dt=DT, horizon=H, limits=LIM,
                       radar=RadarModel(), margin=15.0)
    waypoints_only = ConstrainedPolicy(ConstrainedParams(subpoints=0)).decide(pb)
    assert flown_clearance(waypoints_only.plan) < -5.0


# The arcs neglect the turn rate's variation while the speed ramps (full acceleration
# here): a few tenths of a metre; the chords between 2 points per step cost more.
@pytest.mark.parametrize(("subpoints", "tolerance"), [(1, 0.6), (2, 0.35), (4, 0.3)])
def test_subsampled_constraints_hold_between_waypoints(subpoints: int, tolerance: float) -> None:
    pb = build_problem(0.0, UAV, TARGET, [ZONE], dt=DT, horizon=H, limits=LIM,
                       radar=RadarModel(), margin=15.0)
    pol = ConstrainedPolicy(ConstrainedParams(subpoints=subpoints))
    d = pol.decide(pb)
    assert d.mode.value == "TRACK"  # a feasible plan, not the escape
    assert flown_clearance(d.plan) >= -tolerance
    vals, _ = pol.constraints(pb, list(pb.zones), np.concatenate(d.plan))
    assert vals.size == H + (H + 1) * subpoints and vals.min() >= -pol.tolerance


def test_default_is_four_points_per_step() -> None:
    assert ConstrainedParams().subpoints == 4
