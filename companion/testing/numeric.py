"""Numerical references for tests: a central-difference gradient, and one decision period
of the continuous kinematics flown by the midpoint rule (what the planner's model (1)
approximates, and what the sim integrates)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from companion.maths.models import G
from companion.types import FloatArray, UAVState, VehicleLimits


def central_gradient(f: Callable[[FloatArray], float], z: FloatArray,
                     step: float = 1e-6) -> FloatArray:
    """d f / d z by central differences, one coordinate at a time."""
    grad = np.zeros_like(z, dtype=float)
    for k in range(z.size):
        zp, zm = z.copy(), z.copy()
        zp[k] += step
        zm[k] -= step
        grad[k] = (f(zp) - f(zm)) / (2.0 * step)
    return grad


def fly_period(s: UAVState, accel: float, bank: float, limits: VehicleLimits, period: float,
               n: int = 20) -> tuple[UAVState, list[tuple[float, float, float]]]:
    """Fly ``period`` seconds at constant ``accel`` and ``bank`` in ``n`` midpoint steps:
    the end state and the path as (time, north, east) after each step."""
    x, y, v, th = s.north, s.east, s.speed, s.course
    path = []
    dt = period / n
    for k in range(n):
        vm = min(max(v + accel * dt / 2, limits.speed_min), limits.speed_max)
        w = G * math.tan(bank) / vm
        x += vm * dt * math.cos(th + w * dt / 2)
        y += vm * dt * math.sin(th + w * dt / 2)
        th += w * dt
        v = min(max(v + accel * dt, limits.speed_min), limits.speed_max)
        path.append(((k + 1) * dt, x, y))
    return UAVState(x, y, v, th), path
