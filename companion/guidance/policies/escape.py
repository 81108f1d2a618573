"""Escapes: the control taken when avoidance overrides tracking, found by name in
:data:`ESCAPES` (``guidance.hierarchical.escape``, ``guidance.constrained.escape``).

- ``two-step``, the paper's (17)-(19): the ``u_0`` that takes the UAV furthest from the
  most imminent threat two steps ahead.
- ``look-ahead`` (ours): the plan that maximises the minimum clearance to every zone
  along the path flown over the whole horizon, against each zone's predicted motion.

Both are exhaustive searches over a grid of plans, vectorised (well under 1 ms and
5 ms respectively at H = 5): there is no local optimum to fall into.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np

from companion.guidance.problem import AvoidanceProblem, ZoneTrack
from companion.maths.models import kinematics
from companion.maths.trajectory import arc_batch, rollout_batch
from companion.types import FloatArray

#: An escape: ``(problem, threats most imminent first) -> (packed plan, its value)``.
Escape = Callable[[AvoidanceProblem, Sequence[ZoneTrack]], tuple[FloatArray, float]]
EscapeName = Literal["two-step", "look-ahead"]


def escape_control(
    problem: AvoidanceProblem, threat: ZoneTrack, n_accel: int = 7, n_bank: int = 41
) -> tuple[FloatArray, float]:
    """(17)-(19): the u_0 maximising the separation of p_2 from the threat's centre at t+2T.

    A dense grid over the bounded (a, phi) box, through model (1) twice (u_0, then
    level flight): the problem has two variables and is cheap to enumerate exactly,
    with no local optima to fall into. The separation is the zone shape's (Euclidean
    for a circle; for an ellipse measured in its unit-circle frame, the same ordering
    near the zone). Returns the packed plan (u_0 then level flight) and the achieved
    separation.
    """
    s = problem.air  # the planner's model and wind (air-relative speed and course)
    lim = problem.limits
    dt = problem.dt
    a = np.linspace(-lim.accel_max, lim.accel_max, n_accel)[:, None]
    phi = np.linspace(-lim.bank_max, lim.bank_max, n_bank)[None, :]
    x1, y1, v1, th1 = kinematics(s.north, s.east, s.speed, s.course, a, phi, dt, lim,
                                 problem.model, problem.wind)
    x2, y2, _, _ = kinematics(x1, y1, v1, th1, 0.0, 0.0, dt, lim, problem.model, problem.wind)
    rel = np.stack([x2 - threat.centres[2][0], y2 - threat.centres[2][1]], axis=-1)
    dist = threat.shape.separation(rel)
    k = int(np.argmax(dist))
    ia, ib = np.unravel_index(k, dist.shape)
    h = problem.horizon
    z = np.zeros(2 * h)
    z[0] = float(a[ia, 0])
    z[h] = float(phi[0, ib])
    return z, float(dist[ia, ib])


def nearest_zone(problem: AvoidanceProblem) -> ZoneTrack:
    """The zone whose (grown) boundary's level at the UAV is lowest."""
    pos = problem.uav.position[None, :]
    return min(problem.zones, key=lambda zt: float(zt.shape.level(pos - zt.centres[:1])[0]))


def two_step(problem: AvoidanceProblem, threats: Sequence[ZoneTrack]) -> tuple[FloatArray, float]:
    """The paper's escape (17)-(19) from the most imminent threat (without one, from the
    nearest zone)."""
    return escape_control(problem, threats[0] if threats else nearest_zone(problem))


#: Weight of the mean depth inside a zone in the look-ahead's score: 0 for plans that
#: stay out; from inside, where the minimum clearance (the first points) barely
#: depends on the plan, it prefers the plan that gets out soonest and least deep.
DEPTH_WEIGHT = 1.0
#: Weight of the mean clearance: it breaks the remaining near-ties.
TIE_BREAK = 1e-2


def plan_grid(problem: AvoidanceProblem, n_accel: int = 5, n_bank: int = 15) -> FloatArray:
    """The look-ahead's candidate plans (P, 2H): constant acceleration, and a constant
    bank held for the first k = 1..H steps then level flight (turn onto a heading and
    hold it); every bank of the grid is on both sides and includes 0."""
    h = problem.horizon
    lim = problem.limits
    accel = np.linspace(-lim.accel_max, lim.accel_max, n_accel)
    bank = np.linspace(-lim.bank_max, lim.bank_max, n_bank)
    grid = np.meshgrid(accel, bank, np.arange(1, h + 1), indexing="ij")
    a, b, k = (g.ravel() for g in grid)
    held = np.arange(h)[None, :] < k[:, None]
    return np.concatenate([np.repeat(a[:, None], h, axis=1), np.where(held, b[:, None], 0.0)],
                          axis=1)


def clearances(problem: AvoidanceProblem, plans: FloatArray, per_step: int = 4,
               zones: Sequence[ZoneTrack] | None = None, waypoints: bool = True) -> FloatArray:
    """The clearance (m, negative inside) of each plan's sample points to the nearest
    zone (of ``zones``, default all the problem's): (1)'s waypoints p_2..p_{H+1} (if
    ``waypoints`` or ``per_step`` is 0) and ``per_step`` points on the arc flown over
    each step (:func:`~companion.maths.trajectory.arc_points`), against each zone's
    centre predicted at the point's time. Shape (P, samples). The distance is the zone
    shape's first-order one, ``(level - 1) / |grad level|`` (exact for a circle)."""
    h = problem.horizon
    dt = problem.dt
    pos, v, th = rollout_batch(problem.uav, plans[:, :h], plans[:, h:], dt, problem.limits,
                               problem.model, problem.wind)
    pts: FloatArray = pos[:, 2:]
    times: FloatArray = np.arange(2.0, h + 2.0) * dt
    if per_step > 0:
        arcs, arc_t = arc_batch(pos, v, th, plans[:, h:], dt, per_step, accel=plans[:, :h],
                                limits=problem.limits, model=problem.model, wind=problem.wind)
        arcs = arcs.reshape(len(plans), -1, 2)
        pts = np.concatenate([pts, arcs], axis=1) if waypoints else arcs
        times = np.concatenate([times, arc_t.ravel()]) if waypoints else arc_t.ravel()
    out = np.full(pts.shape[:2], np.inf)
    for zt in problem.zones if zones is None else zones:
        rel = (pts - zt.centre_at(times)[None]).reshape(-1, 2)
        rho, grad = zt.shape.level_and_gradient(rel)
        d = (rho - 1.0) / np.maximum(np.hypot(grad[:, 0], grad[:, 1]), 1e-12)
        out = np.minimum(out, d.reshape(out.shape))
    return out


def look_ahead(
    problem: AvoidanceProblem, threats: Sequence[ZoneTrack] = (), per_step: int = 4
) -> tuple[FloatArray, float]:
    """The plan of :func:`plan_grid` maximising the minimum clearance to every zone in the
    problem (not only the threats) along the path flown over the horizon (``per_step``
    points per step), less the mean depth of the points inside a zone, ties broken by
    the mean clearance. Returns the packed plan and its minimum clearance (m)."""
    plans = plan_grid(problem)
    if not problem.zones:
        return np.zeros(2 * problem.horizon), float("inf")
    c = clearances(problem, plans, per_step, waypoints=False)
    worst = c.min(axis=1)
    score = worst - DEPTH_WEIGHT * np.maximum(-c, 0.0).mean(axis=1) + TIE_BREAK * c.mean(axis=1)
    k = int(np.argmax(score))
    return plans[k].copy(), float(worst[k])


#: Every escape by its setting's name.
ESCAPES: dict[str, Escape] = {"two-step": two_step, "look-ahead": look_ahead}
