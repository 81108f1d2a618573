"""Numerical references for tests: a central-difference gradient, the Fisher information of a
Gaussian measurement by central differences, random box QPs with their KKT check, and one
decision period of the continuous kinematics flown by the
midpoint rule (what the planner's model (1) approximates, and what the sim integrates)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np

from companion.maths.exact_step import G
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


def numerical_fisher(measure: Callable[[FloatArray], FloatArray],
                     cov: Callable[[FloatArray], FloatArray], x: FloatArray,
                     step: float) -> FloatArray:
    """The Fisher information of z ~ N(measure(x), cov(x)) in the 2-D ``x``:
    J^T C^-1 J + 1/2 tr(C^-1 dC_i C^-1 dC_j), with J and dC_i by central differences of
    ``step`` (the reference the closed forms (9)-(12) are checked against)."""
    jac = np.zeros((2, 2))
    dcs = []
    for k in range(2):
        e = np.zeros(2)
        e[k] = step
        jac[:, k] = (measure(x + e) - measure(x - e)) / (2 * step)
        dcs.append((cov(x + e) - cov(x - e)) / (2 * step))
    cinv = np.linalg.inv(cov(x))
    out: FloatArray = jac.T @ cinv @ jac
    for i in range(2):
        for j in range(2):
            out[i, j] += 0.5 * np.trace(cinv @ dcs[i] @ cinv @ dcs[j])
    return out


def random_box_qps(seed: int, count: int = 200, max_n: int = 11
                   ) -> Iterator[tuple[FloatArray, FloatArray, FloatArray, FloatArray]]:
    """``(B, g, lower, upper)`` of random box QPs: B positive definite, ``lower <= 0 <=
    upper`` with some lower bounds at 0 (active at ``d = 0``)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = int(rng.integers(1, max_n + 1))
        m = rng.normal(size=(n, n))
        lower = -rng.uniform(0.0, 1.0, n)
        lower[rng.random(n) < 0.2] = 0.0
        yield m @ m.T + 0.1 * np.eye(n), rng.normal(size=n) * 3.0, lower, rng.uniform(0.0, 1.0, n)


def assert_box_qp_kkt(hess: FloatArray, g: FloatArray, lower: FloatArray, upper: FloatArray,
                      d: FloatArray) -> None:
    """``d`` minimises ``g.d + d.B.d / 2`` over the box: within it, the QP's gradient zero
    on the free variables, >= 0 on those at a lower bound, <= 0 at an upper one."""
    assert np.all(d >= lower - 1e-12) and np.all(d <= upper + 1e-12)
    r = hess @ d + g
    at_lo = d <= lower + 1e-10
    at_hi = d >= upper - 1e-10
    free = ~(at_lo | at_hi)
    assert np.all(np.abs(r[free]) < 1e-8)
    assert np.all(r[at_lo & ~at_hi] > -1e-8)
    assert np.all(r[at_hi & ~at_lo] < 1e-8)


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
