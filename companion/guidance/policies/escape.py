"""The hierarchical escape (17)-(19): the one control that takes the UAV furthest from
the threatening zone two steps ahead."""

from __future__ import annotations

import numpy as np

from companion.guidance.problem import AvoidanceProblem, ZoneTrack
from companion.maths.models import kinematics
from companion.types import FloatArray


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
    s = problem.uav
    lim = problem.limits
    dt = problem.dt
    a = np.linspace(-lim.accel_max, lim.accel_max, n_accel)[:, None]
    phi = np.linspace(-lim.bank_max, lim.bank_max, n_bank)[None, :]
    x1, y1, v1, th1 = kinematics(s.north, s.east, s.speed, s.course, a, phi, dt, lim)
    x2, y2, _, _ = kinematics(x1, y1, v1, th1, 0.0, 0.0, dt, lim)
    rel = np.stack([x2 - threat.centres[2][0], y2 - threat.centres[2][1]], axis=-1)
    dist = threat.shape.separation(rel)
    k = int(np.argmax(dist))
    ia, ib = np.unravel_index(k, dist.shape)
    h = problem.horizon
    z = np.zeros(2 * h)
    z[0] = float(a[ia, 0])
    z[h] = float(phi[0, ib])
    return z, float(dist[ia, ib])
