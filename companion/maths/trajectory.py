"""Rollout of the discrete kinematic model (1) over a horizon, with its Jacobian.

Controls are packed as ``z = [a_0 .. a_{H-1}, phi_0 .. phi_{H-1}]``. The rollout
returns the positions ``p_0 .. p_{H+1}`` (``p_1`` does not depend on any control:
(1) moves the UAV with the current speed and course; ``u_j`` first shows in
``p_{j+2}``), the speeds and courses ``v_0..v_H``, ``theta_0..theta_H``, and
forward-mode derivatives of positions, speeds and courses wrt ``z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.maths.models import G
from companion.types import FloatArray, UAVState, VehicleLimits


@dataclass(frozen=True, slots=True)
class Rollout:
    positions: FloatArray  # (H+2, 2): p_0 .. p_{H+1}
    speeds: FloatArray  # (H+1,)
    courses: FloatArray  # (H+1,)
    d_positions: FloatArray | None  # (H+2, 2, 2H)
    d_speeds: FloatArray | None  # (H+1, 2H)
    d_courses: FloatArray | None  # (H+1, 2H)


def rollout(
    s0: UAVState, z: FloatArray, dt: float, limits: VehicleLimits, jacobian: bool = True
) -> Rollout:
    """Apply the H controls in ``z`` to model (1) from ``s0``."""
    h = z.shape[0] // 2
    accel = z[:h]
    bank = z[h:]
    tan_bank = np.tan(bank)
    pos = np.empty((h + 2, 2))
    v = np.empty(h + 1)
    th = np.empty(h + 1)
    pos[0] = (s0.north, s0.east)
    v[0] = max(s0.speed, 1e-3)
    th[0] = s0.course
    if jacobian:
        n = 2 * h
        dpos = np.zeros((h + 2, 2, n))
        dv = np.zeros((h + 1, n))
        dth = np.zeros((h + 1, n))
        sec2 = 1.0 + tan_bank * tan_bank
    for j in range(h + 1):
        c, s = math.cos(th[j]), math.sin(th[j])
        pos[j + 1, 0] = pos[j, 0] + v[j] * dt * c
        pos[j + 1, 1] = pos[j, 1] + v[j] * dt * s
        if jacobian:
            dpos[j + 1, 0] = dpos[j, 0] + dt * (c * dv[j] - v[j] * s * dth[j])
            dpos[j + 1, 1] = dpos[j, 1] + dt * (s * dv[j] + v[j] * c * dth[j])
        if j == h:
            break
        vn = v[j] + accel[j] * dt
        th[j + 1] = th[j] + G * dt * tan_bank[j] / v[j]
        if jacobian:
            dth[j + 1] = dth[j] - (G * dt * tan_bank[j] / (v[j] * v[j])) * dv[j]
            dth[j + 1, h + j] += G * dt * sec2[j] / v[j]
        if limits.speed_min < vn < limits.speed_max:
            v[j + 1] = vn
            if jacobian:
                dv[j + 1] = dv[j]
                dv[j + 1, j] += dt
        else:
            v[j + 1] = min(max(vn, limits.speed_min), limits.speed_max)
            # clamped: locally flat in everything (dv stays 0)
    if not jacobian:
        return Rollout(pos, v, th, None, None, None)
    return Rollout(pos, v, th, dpos, dv, dth)
