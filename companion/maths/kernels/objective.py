"""The decision's objective in one fused pass, compiled: the twin of
:mod:`companion.maths.adjoint` (rollout of the planner's model, log f_tracking from
(9)-(11), the reverse pass) and of
:meth:`companion.guidance.policies.penalty.PenaltyPolicy.penalty` (the penalty
(15)-(16) of ellipse zones). Array names: :mod:`companion.maths.kernels.layout`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.maths.exact_step import G
from companion.maths.geometry import cone_holds, ellipse_first_order, ellipse_first_order_gradient
from companion.maths.jit import jit
from companion.maths.kernels.arcs import store_step
from companion.maths.kernels.layout import (
    ALPHA,
    AOPT,
    C1,
    C2,
    DT,
    E0,
    EXACT,
    G11,
    G12,
    G22,
    HEIGHT,
    HI,
    LO,
    N0,
    RF,
    SCALE,
    SP,
    SR,
    TH0,
    V0,
    WE,
    WN,
)


@jit
def _forward(z: Any, st: Any, px: Any, py: Any, v: Any, cs: Any, sn: Any, tb: Any,
             free: Any, sc: Any, sr: Any) -> None:
    """The planner's rollout (:func:`companion.maths.adjoint.forward`) into the work
    arrays: positions p_0..p_{H+1} (ground, with the wind's drift), air speeds, the
    course's cos/sin per step, tan(bank), the free-speed flags and, for the exact
    model, the steps' partials (``sc``, ``sr``)."""
    h = z.shape[0] // 2
    dt, lo, hi = st[DT], st[LO], st[HI]
    v[0] = st[V0] if st[V0] > 1e-3 else 1e-3
    th = st[TH0]
    px[0], py[0] = st[N0], st[E0]
    exact = st[EXACT] != 0.0
    for j in range(h):
        tb[j] = math.tan(z[h + j])
    for j in range(h + 1):
        c, s = math.cos(th), math.sin(th)
        cs[j], sn[j] = c, s
        if exact:
            a, b = (z[j], G * tb[j]) if j < h else (0.0, 0.0)
            store_step(v[j], a, b, dt, lo, hi, sc, sr, j)
            mv = sc[j, 0]
            px[j + 1] = px[j] + c * mv.real - s * mv.imag
            py[j + 1] = py[j] + s * mv.real + c * mv.imag
            if j < h:
                th += sr[j, 0]
                v[j + 1] = sr[j, 1]
                free[j] = sr[j, 1] != v[j]
        else:
            px[j + 1] = px[j] + v[j] * dt * c
            py[j + 1] = py[j] + v[j] * dt * s
            if j < h:
                th += G * dt * tb[j] / v[j]
                vn = v[j] + z[j] * dt
                if lo < vn < hi:
                    v[j + 1] = vn
                    free[j] = True
                else:
                    v[j + 1] = lo if vn <= lo else hi
                    free[j] = False
    wn, we = st[WN], st[WE]
    if wn != 0.0 or we != 0.0:
        for i in range(1, h + 2):
            px[i] += wn * dt * i
            py[i] += we * dt * i


@jit
def _information(st: Any, targets: Any, px: Any, py: Any, pxb: Any, pyb: Any,
                 want_grad: bool) -> float:
    """:func:`companion.maths.adjoint.information`: log f_tracking (12) (or the A-optimal
    criterion) and, with ``want_grad``, its position adjoints into ``pxb``, ``pyb``."""
    h = px.shape[0] - 2
    kr = 4.0 + 1.0 / (st[SR] * st[SR])
    kp = 1.0 / (st[SP] * st[SP])
    eps2 = st[RF] * st[RF]
    h2 = st[HEIGHT] * st[HEIGHT]
    a_opt = st[AOPT] != 0.0
    g11, g12, g22 = st[G11], st[G12], st[G22]
    total = 0.0
    wts = np.empty((h, 3))
    parts = np.empty((h, 6))
    for k in range(h):
        i = k + 2
        x = targets[i, 0] - px[i]
        y = targets[i, 1] - py[i]
        inv = 1.0 / (x * x + y * y + eps2)
        invq = inv if h2 == 0.0 else 1.0 / (x * x + y * y + eps2 + h2)
        a2 = kr * invq * invq
        a3 = kp * invq * inv * inv
        g11 += a2 * x * x + a3 * y * y
        g12 += (a2 - a3) * x * y
        g22 += a2 * y * y + a3 * x * x
        det = g11 * g22 - g12 * g12
        if a_opt:
            det = det if det > 1e-300 else 1e-300
            tr = (g11 + g22) / det
            total += tr
            wts[k, 0] = (1.0 - tr * g22) / det
            wts[k, 1] = 2.0 * tr * g12 / det
            wts[k, 2] = (1.0 - tr * g11) / det
        else:
            total += det
            wts[k, 0], wts[k, 1], wts[k, 2] = g22, -2.0 * g12, g11
        parts[k, 0], parts[k, 1], parts[k, 2] = x, y, inv
        parts[k, 3], parts[k, 4], parts[k, 5] = invq, a2, a3
    if total < 1e-300:
        total = 1e-300
    value = -math.log(total) if a_opt else math.log(total)
    if not want_grad:
        return value
    b11 = b12 = b22 = 0.0
    scale = (-1.0 if a_opt else 1.0) / total
    for k in range(h - 1, -1, -1):
        b11 += wts[k, 0]
        b12 += wts[k, 1]
        b22 += wts[k, 2]
        x, y, inv = parts[k, 0], parts[k, 1], parts[k, 2]
        invq, a2, a3 = parts[k, 3], parts[k, 4], parts[k, 5]
        b2 = 4.0 * a2 * invq
        b3 = 6.0 * a3 * inv if h2 == 0.0 else 2.0 * a3 * (invq + 2.0 * inv)
        xx, yy = x * x, y * y
        d11x = 2.0 * a2 * x - b2 * xx * x - b3 * x * yy
        d11y = -b2 * xx * y + 2.0 * a3 * y - b3 * yy * y
        d12x = (a2 - a3) * y - (b2 - b3) * xx * y
        d12y = (a2 - a3) * x - (b2 - b3) * x * yy
        d22x = -b2 * x * yy + 2.0 * a3 * x - b3 * xx * x
        d22y = 2.0 * a2 * y - b2 * yy * y - b3 * xx * y
        pxb[k + 2] = -(b11 * d11x + b12 * d12x + b22 * d22x) * scale
        pyb[k + 2] = -(b11 * d11y + b12 * d12y + b22 * d22y) * scale
    return value


@jit
def _penalty(st: Any, centres: Any, maps: Any, px: Any, py: Any, v: Any, cs: Any,
             sn: Any, pxb: Any, pyb: Any, want_grad: bool) -> float:
    """:meth:`~companion.guidance.policies.penalty.PenaltyPolicy.penalty` for ellipse
    zones: sum of f_obstacle (16) over waypoints 2..H+1 and zones, its adjoints (times
    ``-alpha``) added into ``pxb``, ``pyb``."""
    h = px.shape[0] - 2
    c1, c2, scale, alpha = st[C1], st[C2], st[SCALE], st[ALPHA]
    total = 0.0
    for k in range(maps.shape[0]):
        a00, a01, a10, a11 = maps[k, 0], maps[k, 1], maps[k, 2], maps[k, 3]
        vzn, vze = maps[k, 4], maps[k, 5]
        for i in range(2, h + 2):
            rx = px[i] - centres[k, i, 0]
            ry = py[i] - centres[k, i, 1]
            d, gx, gy, gn, qx, qy, rho = ellipse_first_order(a00, a01, a10, a11, rx, ry)
            if d <= 0.0:
                total += c2 - d / scale
                coef = -1.0 / scale
            elif d < scale:
                j = min(i, h)
                vx = v[j] * cs[j] + st[WN] - vzn
                vy = v[j] * sn[j] + st[WE] - vze
                wx = a00 * vx + a01 * vy
                wy = a10 * vx + a11 * vy
                if not cone_holds(-(qx * wx + qy * wy), math.hypot(wx, wy), rho):
                    continue
                x = d / scale
                total += c1 * (1.0 - x**6)
                coef = -6.0 * c1 * x**5 / scale
            else:
                continue
            if want_grad:  # the exact gradient of d (Ellipse.distance_and_gradient)
                ddx, ddy = ellipse_first_order_gradient(a00, a01, a10, a11, gx, gy, gn, rho)
                pxb[i] -= alpha * coef * ddx
                pyb[i] -= alpha * coef * ddy
    return total


@jit
def _backward(z: Any, st: Any, v: Any, cs: Any, sn: Any, tb: Any, free: Any, sc: Any,
              sr: Any, pxb: Any, pyb: Any, grad: Any) -> None:
    """:func:`companion.maths.adjoint.backward` (both models): the gradient wrt ``z``
    into ``grad``; consumes ``pxb``, ``pyb``."""
    h = z.shape[0] // 2
    dt = st[DT]
    if st[EXACT] != 0.0:
        q = 0j
        th_next = 0.0
        vbar = 0.0
        for j in range(h, -1, -1):
            q += complex(pxb[j + 1], pyb[j + 1])
            g = q.conjugate() * complex(cs[j], sn[j])
            move = sc[j, 0]
            th_dir = (g * 1j * move).real
            var_v = (g * sc[j, 1]).real + th_next * sr[j, 2]
            if j < h:
                grad[j] = (g * sc[j, 2]).real + th_next * sr[j, 3] + vbar * sr[j, 6]
                grad[h + j] = ((g * sc[j, 3]).real + th_next * sr[j, 4]) * G * (
                    1.0 + tb[j] * tb[j])
                vbar = var_v + vbar * sr[j, 5]
            else:
                vbar = var_v
            th_next += th_dir
        return
    gdt = G * dt
    vb = np.zeros(h + 1)
    thb = np.zeros(h + 1)
    for j in range(h, -1, -1):
        bx, by = pxb[j + 1], pyb[j + 1]
        pxb[j] += bx
        pyb[j] += by
        vb[j] += dt * (bx * cs[j] + by * sn[j])
        thb[j] += v[j] * dt * (by * cs[j] - bx * sn[j])
        if j < h:
            tbar = thb[j + 1]
            thb[j] += tbar
            grad[h + j] = tbar * gdt * (1.0 + tb[j] * tb[j]) / v[j]
            vb[j] += -tbar * gdt * tb[j] / (v[j] * v[j])
            if free[j]:
                vb[j] += vb[j + 1]
                grad[j] = vb[j + 1] * dt
            else:
                grad[j] = 0.0


@jit
def objective(z: Any, st: Any, targets: Any, centres: Any, maps: Any, grad: Any,
              want_grad: bool) -> float:
    """The decision's objective at controls ``z``: log f_tracking (12) (or its variant)
    less ``alpha`` times the penalty (15)-(16) of the zones (none: tracking alone);
    its gradient wrt ``z`` into ``grad`` when ``want_grad``."""
    h = z.shape[0] // 2
    px = np.empty(h + 2)
    py = np.empty(h + 2)
    v = np.empty(h + 1)
    cs = np.empty(h + 1)
    sn = np.empty(h + 1)
    tb = np.zeros(h + 1)
    free = np.zeros(h, dtype=np.bool_)
    sc = np.empty((h + 1, 4), dtype=np.complex128)
    sr = np.empty((h + 1, 7))
    _forward(z, st, px, py, v, cs, sn, tb, free, sc, sr)
    pxb = np.zeros(h + 2)
    pyb = np.zeros(h + 2)
    val = _information(st, targets, px, py, pxb, pyb, want_grad)
    if maps.shape[0] > 0:
        val -= st[ALPHA] * _penalty(st, centres, maps, px, py, v, cs, sn, pxb, pyb,
                                    want_grad)
    if want_grad:
        _backward(z, st, v, cs, sn, tb, free, sc, sr, pxb, pyb, grad)
    return val
