"""Objectives over a rollout of (1) with exact gradients by reverse-mode
differentiation, in fused scalar passes (the optimisers' inner loop).

:func:`forward` rolls the planner's model out ((1) as printed or the exact model of
:mod:`companion.maths.arcs`, in a wind if one is given); :func:`information` evaluates
log f_tracking (12) from (9)-(11) at waypoints 2..H+1 (or its A-optimal variant, from
any G_0; planar or slant geometry) with the adjoints of those positions;
:func:`backward` carries position adjoints back to the controls. They compute the
same numbers as :func:`companion.maths.trajectory.rollout` composed with
:func:`companion.maths.fisher.log_tracking_objective_and_grad` (tests check it) in
O(H) scalar work, several times faster than the array version at H = 5-10.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.maths.exact_step import G, Step, exact_step
from companion.maths.models import air_relative
from companion.types import UAVState


@dataclass(slots=True)
class Path:
    """A rollout: positions p_0..p_{H+1}, speeds/courses v_j, theta_j for j = 0..H
    (air-relative in a wind, positions ground); ``steps`` holds the exact model's steps
    and their partials (None for (1) as printed)."""

    px: list[float]
    py: list[float]
    v: list[float]
    th: list[float]
    cos: list[float]
    sin: list[float]
    tan_bank: list[float]
    free: list[bool]  # speed not clamped at step j (the speed adjoint flows)
    dt: float
    wind: tuple[float, float] = (0.0, 0.0)
    steps: list[Step] | None = None  # the exact model's steps, with their partials

    def velocity(self, j: int) -> tuple[float, float]:
        """The ground velocity (n, e) at the start of step j."""
        return (self.v[j] * self.cos[j] + self.wind[0], self.v[j] * self.sin[j] + self.wind[1])


def forward(
    n0: float, e0: float, v0: float, th0: float, z: Sequence[float], dt: float,
    speed_min: float, speed_max: float, model: str = "paper",
    wind: tuple[float, float] = (0.0, 0.0),
) -> Path:
    """Apply ``z = [a_0..a_{H-1}, phi_0..phi_{H-1}]`` to the planner's model (``paper``:
    (1); ``exact``: :mod:`companion.maths.arcs`) from the ground state (n0, e0, v0, th0)
    in the ``wind``."""
    if wind[0] != 0.0 or wind[1] != 0.0:
        air = air_relative(UAVState(n0, e0, v0, th0), wind)
        path = forward(n0, e0, air.speed, air.course, z, dt, speed_min, speed_max, model)
        for i in range(1, len(path.px)):
            path.px[i] += wind[0] * dt * i
            path.py[i] += wind[1] * dt * i
        path.wind = wind
        return path
    if model == "exact":
        return _exact_forward(n0, e0, v0, th0, z, dt, speed_min, speed_max)
    h = len(z) // 2
    v = [0.0] * (h + 1)
    th = [0.0] * (h + 1)
    free = [False] * h
    px = [0.0] * (h + 2)
    py = [0.0] * (h + 2)
    cs = [0.0] * (h + 1)
    sn = [0.0] * (h + 1)
    tb = [0.0] * h
    v[0] = v0 if v0 > 1e-3 else 1e-3
    th[0] = th0
    px[0], py[0] = n0, e0
    gdt = G * dt
    for j in range(h + 1):
        c = math.cos(th[j])
        s = math.sin(th[j])
        cs[j], sn[j] = c, s
        px[j + 1] = px[j] + v[j] * dt * c
        py[j + 1] = py[j] + v[j] * dt * s
        if j < h:
            t = math.tan(z[h + j])
            tb[j] = t
            th[j + 1] = th[j] + gdt * t / v[j]
            vn = v[j] + z[j] * dt
            if speed_min < vn < speed_max:
                v[j + 1] = vn
                free[j] = True
            else:
                v[j + 1] = speed_min if vn <= speed_min else speed_max
    return Path(px, py, v, th, cs, sn, tb, free, dt)


def information(
    path: Path, target: Sequence[Sequence[float]], sigma_r: float, sigma_phi: float,
    r_floor: float, want_grad: bool = True, g0: Sequence[float] = (0.0, 0.0, 0.0),
    a_optimal: bool = False, height: float = 0.0,
) -> tuple[float, list[float], list[float]]:
    """(J, dJ/dpx, dJ/dpy) with G_i = G_0 + sum_{k <= i} dG_k accumulated by (9) at
    waypoints 2..H+1, ``g0`` the components (11, 12, 22) of G_0.

    D-optimal (12): ``J = log sum_i |G_i|``. A-optimal: ``J = -log sum_i tr(G_i^-1)``,
    ``tr(G^-1) = (g11 + g22) / |G|``. Either way the reverse pass sums ``dJ/dG_i`` over
    i >= k for the increment k, then differentiates the increment (9)-(11) (for a radar
    ``height`` above the target's ground, the slant geometry of
    :mod:`companion.maths.fisher`).
    """
    px, py = path.px, path.py
    h = len(px) - 2
    kr = 4.0 + 1.0 / (sigma_r * sigma_r)
    kp = 1.0 / (sigma_phi * sigma_phi)
    eps2 = r_floor * r_floor
    h2 = height * height
    g11, g12, g22 = float(g0[0]), float(g0[1]), float(g0[2])
    total = 0.0
    weights: list[tuple[float, float, float]] = []  # d(criterion_i)/d(g11, g12, g22)
    parts: list[tuple[float, float, float, float, float, float]] = []
    for i in range(2, h + 2):
        x = target[i][0] - px[i]
        y = target[i][1] - py[i]
        inv = 1.0 / (x * x + y * y + eps2)
        invq = inv if h2 == 0.0 else 1.0 / (x * x + y * y + eps2 + h2)
        a2 = kr * invq * invq  # kr / q^2 (q = s + h^2)
        a3 = kp * invq * inv * inv  # kp / (q s^2)
        xx, xy, yy = x * x, x * y, y * y
        g11 += a2 * xx + a3 * yy
        g12 += (a2 - a3) * xy
        g22 += a2 * yy + a3 * xx
        det = g11 * g22 - g12 * g12
        if a_optimal:
            det = det if det > 1e-300 else 1e-300
            tr = (g11 + g22) / det
            total += tr
            weights.append(((1.0 - tr * g22) / det, 2.0 * tr * g12 / det,
                            (1.0 - tr * g11) / det))
        else:
            total += det
            weights.append((g22, -2.0 * g12, g11))
        parts.append((x, y, inv, invq, a2, a3))
    if total < 1e-300:
        total = 1e-300
    value = -math.log(total) if a_optimal else math.log(total)
    pxb = [0.0] * (h + 2)
    pyb = [0.0] * (h + 2)
    if not want_grad:
        return value, pxb, pyb
    b11 = b12 = b22 = 0.0
    scale = (-1.0 if a_optimal else 1.0) / total
    for k in range(h - 1, -1, -1):
        w11, w12, w22 = weights[k]
        b11 += w11
        b12 += w12
        b22 += w22
        x, y, inv, invq, a2, a3 = parts[k]
        # d/dx and d/dy of the increments (9)-(11); with s = x^2 + y^2 + eps^2 and
        # q = s + h^2, d(kr/q^2)/dx = -4 x kr/q^3 and d(kp/(q s^2))/dx =
        # -2 x kp/(q s^2) (1/q + 2/s) (planar: -6 x kp/s^4).
        b2 = 4.0 * a2 * invq
        b3 = 6.0 * a3 * inv if h2 == 0.0 else 2.0 * a3 * (invq + 2.0 * inv)
        xx, xy, yy = x * x, x * y, y * y
        d11x = 2.0 * a2 * x - b2 * xx * x - b3 * x * yy
        d11y = -b2 * xx * y + 2.0 * a3 * y - b3 * yy * y
        d12x = (a2 - a3) * y - (b2 - b3) * xx * y
        d12y = (a2 - a3) * x - (b2 - b3) * x * yy
        d22x = -b2 * x * yy + 2.0 * a3 * x - b3 * xx * x
        d22y = 2.0 * a2 * y - b2 * yy * y - b3 * xx * y
        # rel = target - p  =>  dJ/dp = -dJ/drel
        pxb[k + 2] = -(b11 * d11x + b12 * d12x + b22 * d22x) * scale
        pyb[k + 2] = -(b11 * d11y + b12 * d12y + b22 * d22y) * scale
    return value, pxb, pyb


def backward(path: Path, pxb: list[float], pyb: list[float]) -> list[float]:
    """Gradient wrt ``z`` of a function whose position adjoints are ``pxb``, ``pyb``.

    ``pxb``/``pyb`` are consumed (accumulated in place).
    """
    if path.steps is not None:
        return _exact_backward(path, pxb, pyb)
    h = len(path.v) - 1
    dt = path.dt
    gdt = G * dt
    v, cs, sn, tb = path.v, path.cos, path.sin, path.tan_bank
    grad = [0.0] * (2 * h)
    vb = [0.0] * (h + 1)
    thb = [0.0] * (h + 1)
    for j in range(h, -1, -1):
        # p_{j+1} = p_j + v_j dt (cos th_j, sin th_j)
        bx, by = pxb[j + 1], pyb[j + 1]
        pxb[j] += bx
        pyb[j] += by
        vb[j] += dt * (bx * cs[j] + by * sn[j])
        thb[j] += v[j] * dt * (by * cs[j] - bx * sn[j])
        if j < h:
            # th_{j+1} = th_j + g dt tan(phi_j) / v_j
            tbar = thb[j + 1]
            thb[j] += tbar
            grad[h + j] = tbar * gdt * (1.0 + tb[j] * tb[j]) / v[j]
            vb[j] += -tbar * gdt * tb[j] / (v[j] * v[j])
            # v_{j+1} = clamp(v_j + a_j dt)
            if path.free[j]:
                vb[j] += vb[j + 1]
                grad[j] = vb[j + 1] * dt
    return grad


def _exact_forward(
    n0: float, e0: float, v0: float, th0: float, z: Sequence[float], dt: float,
    speed_min: float, speed_max: float,
) -> Path:
    """The exact model's rollout with the steps' partials kept for the reverse pass."""
    h = len(z) // 2
    v = [v0 if v0 > 1e-3 else 1e-3]
    th = [th0]
    px, py = [n0], [e0]
    cs: list[float] = []
    sn: list[float] = []
    tb = [math.tan(p) for p in z[h:]]
    steps: list[Step] = []
    for j in range(h + 1):
        a, b = (z[j], G * tb[j]) if j < h else (0.0, 0.0)
        st = exact_step(v[j], a, b, dt, speed_min, speed_max)
        steps.append(st)
        c, s = math.cos(th[j]), math.sin(th[j])
        cs.append(c)
        sn.append(s)
        mv = st[0]
        px.append(px[j] + c * mv.real - s * mv.imag)
        py.append(py[j] + s * mv.real + c * mv.imag)
        if j < h:
            th.append(th[j] + st[1])
            v.append(st[2])
    free = [v[j + 1] != v[j] for j in range(h)]
    return Path(px, py, v, th, cs, sn, tb, free, dt, steps=steps)


def _exact_backward(path: Path, pxb: list[float], pyb: list[float]) -> list[float]:
    """:func:`backward` through the exact model's steps ``p_{j+1} = p_j + e^{i theta_j}
    m_j``, ``theta_{j+1} = theta_j + turn_j``, ``v_{j+1} = speed_j`` (each a function of
    ``(v_j, a_j, b_j = g tan phi_j)``)."""
    steps = path.steps
    assert steps is not None
    h = len(path.v) - 1
    grad = [0.0] * (2 * h)
    q = 0j  # adjoint of step j's displacement: the sum of the positions' after it
    th_next = 0.0  # adjoint of theta_{j+1}
    vbar = 0.0  # adjoint of v_{j+1}
    for j in range(h, -1, -1):
        q += complex(pxb[j + 1], pyb[j + 1])
        g = q.conjugate() * complex(path.cos[j], path.sin[j])
        move, _, _, dm, dtn, dsp = steps[j]
        th_dir = (g * 1j * move).real
        var_v = (g * dm[0]).real + th_next * dtn[0]
        if j < h:
            grad[j] = (g * dm[1]).real + th_next * dtn[1] + vbar * dsp[1]
            grad[h + j] = ((g * dm[2]).real + th_next * dtn[2]) * G * (
                1.0 + path.tan_bank[j] ** 2)
            vbar = var_v + vbar * dsp[0]
        else:
            vbar = var_v
        th_next += th_dir
    return grad


def tracking_value_and_grad(
    n0: float, e0: float, v0: float, th0: float, z: Sequence[float], dt: float,
    speed_min: float, speed_max: float, target: Sequence[Sequence[float]],
    sigma_r: float, sigma_phi: float, r_floor: float, want_grad: bool = True,
    model: str = "paper",
) -> tuple[float, list[float]]:
    """(log f_tracking, d/dz) for controls ``z`` from the UAV state (n0, e0, v0, th0)."""
    path = forward(n0, e0, v0, th0, z, dt, speed_min, speed_max, model)
    value, pxb, pyb = information(path, target, sigma_r, sigma_phi, r_floor, want_grad)
    if not want_grad:
        return value, []
    return value, backward(path, pxb, pyb)
