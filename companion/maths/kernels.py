"""Compiled kernels of the decision: one fused pass for the tracking objective (12),
the penalty (15)-(16) and their gradient, and the box-bounded SQP that maximises it.

The same arithmetic as :mod:`companion.maths.adjoint` (the scalar passes: rollout of
the planner's model, log f_tracking from (9)-(11), the reverse pass),
:mod:`companion.maths.arcs` (the exact model's steps) and
:meth:`companion.guidance.policies.penalty.PenaltyPolicy.penalty`, written once more
in a form numba compiles (``cache=True``: compiled once per machine, loaded at each
start). Tests hold every kernel to its Python original to rounding.

A problem reaches the kernels as arrays (:func:`problem_arrays` in
:mod:`companion.guidance.compiled`):

- ``state`` (20,): the UAV's air-relative ``n, e, v, theta``, ``dt``, speed limits,
  wind, radar ``sigma_r, sigma_phi, r_floor``, ``G_0`` (11, 12, 22), the radar's
  height, the penalty's ``alpha, c1, c2, scale``, the model (1 exact, 0 as printed),
  the criterion (1 A-optimal, 0 D-optimal);
- ``targets`` (H+2, 2): the predicted target positions;
- ``centres`` (K, H+2, 2) and ``maps`` (K, 6): each zone's predicted centres and its
  grown danger ellipse's map to the unit circle ``a00, a01, a10, a11`` with the zone's
  velocity; K = 0 for tracking alone.

Without numba (:data:`AVAILABLE` False) the decorators leave plain Python, which
computes the same numbers far more slowly: the policies then take the scipy path.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from functools import lru_cache
from typing import Any, TypeVar, cast

import numpy as np

from companion.maths.models import G
from companion.types import FloatArray

F = TypeVar("F", bound=Callable[..., Any])

_njit: Any = None
_jitable: Any = None
try:  # the compiled path is optional: the scipy path needs no compiler
    if os.environ.get("FISHER_GUIDANCE_NO_JIT"):
        raise ImportError("FISHER_GUIDANCE_NO_JIT is set")
    import numba
    from numba.extending import register_jitable

    _njit, _jitable = numba.njit, register_jitable
except ImportError:  # pragma: no cover - exercised by tests in a subprocess
    pass
#: The compiled kernels serve (numba imports and FISHER_GUIDANCE_NO_JIT is unset).
AVAILABLE = _njit is not None


def jit(fn: F) -> F:
    """numba's ``njit`` (cached; IEEE division, as numpy) when numba is there, else ``fn``."""
    if _njit is None:
        return fn
    return cast(F, _njit(cache=True, nogil=True, error_model="numpy")(fn))


def shared(fn: F) -> F:
    """A scalar function both the kernels (compiled into them) and the Python passes
    (as plain Python: a compiled call from Python costs more than its arithmetic) use."""
    if _jitable is None:
        return fn
    return cast(F, _jitable(fn))


# Indices into ``state``.
N0, E0, V0, TH0, DT, LO, HI, WN, WE, SR, SP, RF, G11, G12, G22, HEIGHT, ALPHA, C1, C2, \
    SCALE, EXACT, AOPT = range(22)
STATE_SIZE = 22

PHI_SERIES = 1e-2  # |w| below which phi1 (arcs) and its derivative are series
LOG_SERIES = 1e-3  # |x| below which ln(1 + x) / x and its derivative are series


@shared
def _phi1(w: complex) -> tuple[complex, complex]:
    if abs(w) < PHI_SERIES:
        f = 1.0 + w * (1 / 2 + w * (1 / 6 + w * (1 / 24 + w * (1 / 120 + w / 720))))
        return f, 0.5 + w * (1 / 3 + w * (1 / 8 + w * (1 / 30 + w * (1 / 144 + w / 840))))
    x, y = w.real, w.imag
    em1 = complex(math.expm1(x) * math.cos(y) - 2.0 * math.sin(0.5 * y) ** 2,
                  math.exp(x) * math.sin(y))
    f = em1 / w
    return f, (em1 + 1.0 - f) / w


@shared
def _log_ratio(x: float) -> tuple[float, float]:
    if abs(x) < LOG_SERIES:
        return 1.0 - x * (1 / 2 - x * (1 / 3 - x / 4)), -0.5 + x * (2 / 3 - x * (3 / 4 - 4 * x / 5))
    lp = math.log1p(x)
    return lp / x, (x / (1.0 + x) - lp) / (x * x)


@shared
def exact_step(v0: float, a: float, b: float, tau: float, lo: float, hi: float
               ) -> tuple[complex, float, float, tuple[complex, complex, complex],
                          tuple[float, float, float], tuple[float, float, float]]:
    """One step of the exact model (:func:`companion.maths.arcs.exact_steps` for one
    step, in scalars): (move, turn, end speed, d move, d turn, d speed), the derivatives
    wrt (v0, a, b)."""
    held = (a > 0.0 and v0 >= hi) or (a < 0.0 and v0 <= lo)
    ae = 0.0 if held else a
    m = 0.0 if held else 1.0
    tr, dtr_v, dtr_a, v1 = tau, 0.0, 0.0, v0 + ae * tau
    clamped = False
    if not held and abs(ae) > 1e-12:
        lim = hi if ae > 0.0 else lo
        hit = (lim - v0) / ae
        if hit < tau:
            clamped = True
            tr, dtr_v, dtr_a, v1 = hit, -1.0 / ae, -hit / ae, lim
    xr, dxr = _log_ratio(ae * tr / v0)
    big_l = tr / v0 * xr
    w = complex(2.0 * ae, b) * big_l
    f, df = _phi1(w)
    move_r = v0 * v0 * big_l * f
    turn_r = b * big_l
    l_t = 1.0 / v1
    l_v = -tr / (v0 * v1) + l_t * dtr_v
    l_a = m * (tr / v0) ** 2 * dxr + l_t * dtr_a
    j_l = v0 * v0 * (f * w + 1.0)
    j_c = v0 * v0 * big_l * big_l * df
    dm = (2.0 * v0 * big_l * f + j_l * l_v, j_l * l_a + 2.0 * m * j_c, 1j * j_c)
    dtn = (b * l_v, b * l_a, big_l)
    if not clamped:  # no constant-speed remainder
        return move_r, turn_r, v1, dm, dtn, (1.0, m * tr, 0.0)
    lc = (tau - tr) / v1
    wc = 1j * b * lc
    fc, dfc = _phi1(wc)
    move_c = v1 * v1 * lc * fc
    rot = complex(math.cos(turn_r), math.sin(turn_r))
    jc_l = v1 * v1 * (fc * wc + 1.0)
    lc_v, lc_a = -dtr_v / v1, -dtr_a / v1
    return (move_r + rot * move_c, turn_r + b * lc, v1,
            (dm[0] + rot * (1j * move_c * dtn[0] + jc_l * lc_v),
             dm[1] + rot * (1j * move_c * dtn[1] + jc_l * lc_a),
             dm[2] + rot * (1j * move_c * dtn[2] + 1j * v1 * v1 * lc * lc * dfc)),
            (dtn[0] + b * lc_v, dtn[1] + b * lc_a, dtn[2] + lc), (0.0, 0.0, 0.0))


@jit
def _store_step(v0: float, a: float, b: float, tau: float, lo: float, hi: float,
                out_c: Any, out_r: Any, j: int) -> None:
    """:func:`exact_step` into row ``j`` of ``out_c`` (K, 4) complex: move, d move /
    d (v0, a, b); and of ``out_r`` (K, 7): turn, end speed, d turn / d (v0, a, b),
    d speed / d (v0, a)."""
    move, turn, v1, dm, dtn, dsp = exact_step(v0, a, b, tau, lo, hi)
    out_c[j, 0], out_c[j, 1], out_c[j, 2], out_c[j, 3] = move, dm[0], dm[1], dm[2]
    out_r[j, 0], out_r[j, 1] = turn, v1
    out_r[j, 2], out_r[j, 3], out_r[j, 4] = dtn[0], dtn[1], dtn[2]
    out_r[j, 5], out_r[j, 6] = dsp[0], dsp[1]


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
            _store_step(v[j], a, b, dt, lo, hi, sc, sr, j)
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


@shared
def _cone_holds(closing: float, speed: float, d: float) -> bool:
    """:func:`companion.maths.geometry.cone_holds`."""
    if not (speed > 1e-12 and closing > 0.0):
        return False
    cos_angle = min(1.0, closing / (d * speed))
    return cos_angle > math.sqrt(1.0 - 1.0 / (d * d))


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
            qx = a00 * rx + a01 * ry
            qy = a10 * rx + a11 * ry
            rho = max(math.hypot(qx, qy), 1e-9)
            gx = (a00 * qx + a10 * qy) / rho
            gy = (a01 * qx + a11 * qy) / rho
            gn = max(math.hypot(gx, gy), 1e-12)
            d = (rho - 1.0) / gn
            if d <= 0.0:
                total += c2 - d / scale
                coef = -1.0 / scale
            elif d < scale:
                j = min(i, h)
                vx = v[j] * cs[j] + st[WN] - vzn
                vy = v[j] * sn[j] + st[WE] - vze
                wx = a00 * vx + a01 * vy
                wy = a10 * vx + a11 * vy
                if not _cone_holds(-(qx * wx + qy * wy), math.hypot(wx, wy), rho):
                    continue
                x = d / scale
                total += c1 * (1.0 - x**6)
                coef = -6.0 * c1 * x**5 / scale
            else:
                continue
            if want_grad:  # the exact gradient of d (Ellipse.distance_and_gradient)
                m00 = a00 * a00 + a10 * a10
                m01 = a00 * a01 + a10 * a11
                m11 = a01 * a01 + a11 * a11
                g2 = gn * gn
                kk = (rho - 1.0) / (g2 * rho * gn)
                ddx = gx / gn - kk * (m00 * gx + m01 * gy - g2 * gx)
                ddy = gy / gn - kk * (m01 * gx + m11 * gy - g2 * gy)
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


@jit
def _scaled(u: Any, scale: Any, st: Any, targets: Any, centres: Any, maps: Any,
            grad: Any) -> float:
    """The minimised form: ``-objective(u * scale)`` and its gradient wrt ``u``."""
    z = u * scale
    f = -objective(z, st, targets, centres, maps, grad, True)
    for i in range(u.shape[0]):
        grad[i] = -grad[i] * scale[i]
    return f


@jit
def _cholesky_solve(a: Any, b: Any, free: Any) -> tuple[Any, bool]:
    """``a[F, F]^-1 b[F]`` for the free index set ``F`` (a positive definite); zeros
    elsewhere. A pivot <= 0 (rounding in a BFGS update) is retried with a small diagonal
    shift; False if that fails too (the caller resets its Hessian model)."""
    n = b.shape[0]
    idx = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        if free[i]:
            idx[m] = i
            m += 1
    out = np.zeros(n)
    if m == 0:
        return out, True
    low = np.zeros((m, m))
    shift = 0.0
    for _attempt in range(3):
        ok = True
        for i in range(m):
            for j in range(i + 1):
                s = a[idx[i], idx[j]] + (shift if i == j else 0.0)
                for k in range(j):
                    s -= low[i, k] * low[j, k]
                if i == j:
                    if s <= 0.0:
                        ok = False
                        break
                    low[i, i] = math.sqrt(s)
                else:
                    low[i, j] = s / low[j, j]
            if not ok:
                break
        if ok:
            break
        shift = 1e-10 * (1.0 + np.abs(a).max()) if shift == 0.0 else shift * 1e3
    if not ok:
        return out, False
    y = np.empty(m)
    for i in range(m):
        s = b[idx[i]]
        for k in range(i):
            s -= low[i, k] * y[k]
        y[i] = s / low[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= low[k, i] * out[idx[k]]
        out[idx[i]] = s / low[i, i]
    return out, True


@jit
def box_qp(hess: Any, g: Any, lower: Any, upper: Any) -> tuple[Any, bool]:
    """:func:`companion.guidance.solvers.box_qp`: the minimiser of ``g.d + d.B.d / 2``
    over ``lower <= d <= upper`` by the primal active-set method from ``d = 0``; False
    with it when ``B`` was found not positive definite."""
    n = g.shape[0]
    d = np.zeros(n)
    side = np.zeros(n, dtype=np.int64)  # -1 held at lower, +1 at upper, 0 free
    for i in range(n):
        if lower[i] >= 0.0:
            side[i] = -1
        elif upper[i] <= 0.0:
            side[i] = 1
    tol = 1e-12 * (1.0 + np.abs(g).max())
    free = np.empty(n, dtype=np.bool_)
    for _ in range(4 * n + 10):
        nfree = 0
        for i in range(n):
            free[i] = side[i] == 0
            if free[i]:
                nfree += 1
        rhs = -(hess @ d + g)
        step, ok = _cholesky_solve(hess, rhs, free)
        if not ok:
            return d, False
        if np.abs(step).max() > 1e-15:
            k = -1
            best = 1.0
            for i in range(n):
                if step[i] < 0.0:
                    r = (lower[i] - d[i]) / step[i]
                elif step[i] > 0.0:
                    r = (upper[i] - d[i]) / step[i]
                else:
                    continue
                if r < best:
                    best, k = r, i
            if k >= 0:  # a bound blocks: go to it and hold it
                d += max(best, 0.0) * step
                side[k] = -1 if step[k] < 0.0 else 1
                d[k] = lower[k] if side[k] < 0 else upper[k]
                continue
            d += step
        if nfree == n:
            return d, True
        lam = -(hess @ d + g)
        k = -1
        worst = tol
        for i in range(n):
            wrong = lam[i] if side[i] < 0 else (-lam[i] if side[i] > 0 else 0.0)
            if wrong > worst:
                worst, k = wrong, i
        if k < 0:
            return d, True
        side[k] = 0
    return d, True


@jit
def _projected_gradient(x: Any, g: Any, lower: Any, upper: Any) -> float:
    """``max |P(x - g) - x|``, P the projection on the box: 0 at a KKT point."""
    worst = 0.0
    for i in range(x.shape[0]):
        step = min(max(x[i] - g[i], lower[i]), upper[i]) - x[i]
        worst = max(worst, abs(step))
    return worst


@jit
def _damped_bfgs(hess: Any, s: Any, y: Any) -> None:
    """The BFGS update of ``hess`` for the step ``s`` and gradient change ``y``, with
    Powell's damping (Nocedal and Wright, Procedure 18.2) so it stays positive definite;
    skipped for a step too small to tell the curvature."""
    bs = hess @ s
    sbs = s @ bs
    sy = s @ y
    if sbs > 1e-14 * (s @ s) and np.abs(s).max() > 1e-12:
        if sy < 0.2 * sbs:
            theta = 0.8 * sbs / (sbs - sy)
            y = theta * y + (1.0 - theta) * bs
            sy = s @ y
        hess += np.outer(y / sy, y) - np.outer(bs / sbs, bs)


@jit
def box_sqp(x0: Any, scale: Any, st: Any, targets: Any, centres: Any, maps: Any,
            max_iter: int, ftol: float, gtol: float) -> tuple[Any, float, int]:
    """:func:`companion.guidance.solvers.box_sqp` on the scaled objective over
    ``[-1, 1]^n``: SQP with Powell-damped BFGS, box-QP steps and an Armijo search.
    Returns (u, minimised value, iterations)."""
    n = x0.shape[0]
    lower = -np.ones(n)
    upper = np.ones(n)
    x = np.minimum(np.maximum(x0, lower), upper)
    g = np.empty(n)
    f = _scaled(x, scale, st, targets, centres, maps, g)
    if not math.isfinite(f):
        return x, f, 0
    hess = np.eye(n)
    gn = np.empty(n)
    for it in range(1, max_iter + 1):
        d, ok = box_qp(hess, g, lower - x, upper - x)
        if not ok:  # rounding broke the model: start it again from the identity
            hess = np.eye(n)
            d, ok = box_qp(hess, g, lower - x, upper - x)
        slope = g @ d
        if slope >= 0.0 or np.abs(d).max() <= 1e-12:
            return x, f, it - 1
        step = 1.0
        while True:
            xn = np.minimum(np.maximum(x + step * d, lower), upper)
            fn = _scaled(xn, scale, st, targets, centres, maps, gn)
            if math.isfinite(fn) and fn <= f + 1e-4 * step * slope:
                break
            if step < 1e-6:
                return x, f, it
            curv = (fn - f - step * slope) if math.isfinite(fn) else math.inf
            trial = -slope * step * step / (2.0 * curv) if curv > 0.0 else 0.1 * step
            step = min(max(trial, 0.1 * step), 0.5 * step)
        s = xn - x
        y = gn - g
        _damped_bfgs(hess, s, y)
        done = abs(f - fn) < ftol
        x = xn
        f = fn
        g[:] = gn
        if done or _projected_gradient(x, g, lower, upper) < gtol:
            return x, f, it
    return x, f, max_iter


@jit
def maximise(starts: Any, warm: bool, count: int, skip_margin: float, scale: Any,
             st: Any, targets: Any, centres: Any, maps: Any, max_iter: int,
             ftol: float, gtol: float) -> tuple[Any, float]:
    """:meth:`companion.guidance.policies.base.Policy._maximise` in one call: score every
    start (row 0 the warm start when ``warm``), keep the warm start and the best
    others, ``count`` in all, refine each that begins within ``skip_margin`` of the best
    refined value by :func:`box_sqp`, and return the best plan and its objective."""
    ns, n = starts.shape
    grad = np.empty(n)
    vals = np.empty(ns)
    for k in range(ns):
        vals[k] = objective(starts[k], st, targets, centres, maps, grad, False)
    first = 1 if warm else 0
    order = np.argsort(-vals[first:], kind="mergesort") + first
    keep = max(1, count)
    picked = np.empty(min(keep, ns), dtype=np.int64)
    m = 0
    if warm:
        picked[0] = 0
        m = 1
    for k in order:
        if m >= picked.shape[0]:
            break
        picked[m] = k
        m += 1
    sel = picked[np.argsort(-vals[picked], kind="mergesort")]
    best_z = starts[sel[0]].copy()
    best_v = vals[sel[0]]
    for r in range(sel.shape[0]):
        k = sel[r]
        if r > 0 and vals[k] < best_v - skip_margin:
            continue
        u, fmin, _ = box_sqp(starts[k] / scale, scale, st, targets, centres, maps,
                             max_iter, ftol, gtol)
        v = -fmin
        finite = True
        for i in range(n):
            if not math.isfinite(u[i]):
                finite = False
        if finite and v > best_v:
            best_z = u * scale
            best_v = v
    return best_z, best_v


@lru_cache(maxsize=32)
def empty_zones(horizon: int) -> tuple[FloatArray, FloatArray]:
    """``centres`` and ``maps`` for no zone (tracking alone); empty, so shared."""
    return np.zeros((0, horizon + 2, 2)), np.zeros((0, 6))


@jit
def exact_constraints(z: Any, st: Any, c0: Any, maps: Any, per_step: int, out: Any,
                      jac: Any) -> None:
    """See :func:`exact_clearances` (this is it without the distances)."""
    exact_clearances(z, st, c0, maps, per_step, out, jac, np.empty(0))


@jit
def start_clearances(starts: Any, st: Any, c0: Any, maps: Any, per_step: int) -> Any:
    """For each plan (row of ``starts``) the least first-order distance (m, negative
    inside) of its points to the zones: :func:`companion.guidance.policies.escape.clearances`
    ``.min(axis=1)`` in the exact model, in one call."""
    h = starts.shape[1] // 2
    rows = maps.shape[0] * (h + (h + 1) * per_step)
    out = np.empty(rows)
    jac = np.empty((rows, starts.shape[1]))
    dist = np.empty(rows)
    best = np.empty(starts.shape[0])
    for k in range(starts.shape[0]):
        exact_clearances(starts[k], st, c0, maps, per_step, out, jac, dist)
        best[k] = dist.min() if rows > 0 else math.inf
    return best


@jit
def exact_clearances(z: Any, st: Any, c0: Any, maps: Any, per_step: int, out: Any,
                     jac: Any, dist: Any) -> None:
    """The constrained policy's constraints in the exact model
    (:meth:`~companion.guidance.policies.constrained.ConstrainedPolicy.constraints`):
    ``|A_k (q - c_k(t_q))| - 1`` for every zone k (centre ``c0[k]`` at the decision
    time, map and velocity ``maps[k]``) and every point q, the waypoints p_2..p_{H+1}
    then ``per_step`` points on the arc of each step j = 0..H, into ``out`` and their
    Jacobian wrt ``z`` into ``jac`` (rows zone by zone). Forward mode through the
    rollout, as :func:`companion.maths.arcs.exact_rollout` and
    :func:`~companion.maths.arcs.exact_arcs`. With ``dist`` (not empty) also each
    point's first-order distance (m), as :func:`start_clearances`."""
    h = z.shape[0] // 2
    n = 2 * h
    dt, lo, hi = st[DT], st[LO], st[HI]
    wn, we = st[WN], st[WE]
    npts = h + (h + 1) * per_step
    q = np.empty(npts, dtype=np.complex128)
    dq = np.zeros((npts, n), dtype=np.complex128)
    tq = np.empty(npts)
    sc = np.empty((1, 4), dtype=np.complex128)
    sr = np.empty((1, 7))
    dv = np.zeros(n)
    dth = np.zeros(n)
    dpos = np.zeros(n, dtype=np.complex128)
    dmove = np.empty(n, dtype=np.complex128)
    v = st[V0] if st[V0] > 1e-3 else 1e-3
    th = st[TH0]
    pos = complex(st[N0], st[E0])
    for j in range(h + 1):
        a = z[j] if j < h else 0.0
        tb = math.tan(z[h + j]) if j < h else 0.0
        b = G * tb
        dbank = G * (1.0 + tb * tb)
        rot = complex(math.cos(th), math.sin(th))
        for k in range(per_step):  # points inside step j, cut short at s = T (k+1)/M
            s = dt * (k + 1) / per_step
            _store_step(v, a, b, s, lo, hi, sc, sr, 0)
            r = h + j * per_step + k
            q[r] = pos + rot * sc[0, 0]
            tq[r] = j * dt + s
            for c in range(n):
                dmove[c] = 1j * sc[0, 0] * dth[c] + sc[0, 1] * dv[c]
            if j < h:
                dmove[j] += sc[0, 2]
                dmove[h + j] += sc[0, 3] * dbank
            for c in range(n):
                dq[r, c] = dpos[c] + rot * dmove[c]
        _store_step(v, a, b, dt, lo, hi, sc, sr, 0)
        for c in range(n):
            dmove[c] = 1j * sc[0, 0] * dth[c] + sc[0, 1] * dv[c]
        if j < h:
            dmove[j] += sc[0, 2]
            dmove[h + j] += sc[0, 3] * dbank
        pos = pos + rot * sc[0, 0]
        for c in range(n):
            dpos[c] += rot * dmove[c]
        if j < h:
            for c in range(n):
                dth[c] += sr[0, 2] * dv[c]
                dv[c] = sr[0, 5] * dv[c]
            dth[j] += sr[0, 3]
            dth[h + j] += sr[0, 4] * dbank
            dv[j] += sr[0, 6]
            th += sr[0, 0]
            v = sr[0, 1]
        if j >= 1:  # p_{j+1}, a waypoint from p_2 on
            r = j - 1
            q[r] = pos
            tq[r] = (j + 1) * dt
            for c in range(n):
                dq[r, c] = dpos[c]
    for r in range(npts):  # the wind's drift: the points move with the air
        q[r] += complex(wn * tq[r], we * tq[r])
    for k in range(maps.shape[0]):
        a00, a01, a10, a11 = maps[k, 0], maps[k, 1], maps[k, 2], maps[k, 3]
        for r in range(npts):
            rx = q[r].real - (c0[k, 0] + maps[k, 4] * tq[r])
            ry = q[r].imag - (c0[k, 1] + maps[k, 5] * tq[r])
            px = a00 * rx + a01 * ry
            py = a10 * rx + a11 * ry
            rho = math.hypot(px, py)
            inv = 1.0 / max(rho, 1e-9)
            gx = (px * a00 + py * a10) * inv
            gy = (px * a01 + py * a11) * inv
            row = k * npts + r
            out[row] = rho - 1.0
            if dist.shape[0] > 0:  # the first-order distance (m): (rho - 1) / |grad rho|
                dist[row] = (rho - 1.0) / max(math.hypot(gx, gy), 1e-12)
            for c in range(n):
                jac[row, c] = gx * dq[r, c].real + gy * dq[r, c].imag


def warm_up() -> float:
    """Compile (first start on a machine: tens of seconds) or load from numba's cache
    (about a second) every kernel the policies call, with the argument types they pass,
    so no decision waits for the compiler. Returns the seconds it took (0 without
    numba)."""
    if not AVAILABLE:
        return 0.0
    import time

    t0 = time.perf_counter()
    h, n = 2, 4
    st = np.zeros(STATE_SIZE)
    st[[V0, DT, LO, HI, SR, SP, RF, SCALE, EXACT]] = (20.0, 1.0, 12.0, 30.0, 0.01, 0.01,
                                                      1.0, 100.0, 1.0)
    targets = np.zeros((h + 2, 2))
    targets[:, 0] = 200.0
    centres, maps = empty_zones(h)
    grad = np.empty(n)
    objective(np.zeros(n), st, targets, centres, maps, grad, True)
    scale = np.ones(n)
    maximise(np.zeros((2, n)), True, 2, 2.0, scale, st, targets, centres, maps, 2, 1e-9,
             1e-6)
    c0 = np.array([[500.0, 0.0]])
    one = np.array([[0.01, 0.0, 0.0, 0.01, 0.0, 0.0]])
    npts = h + (h + 1) * 2
    exact_constraints(np.zeros(n), st, c0, one, 2, np.empty(npts), np.empty((npts, n)))
    start_clearances(np.zeros((2, n)), st, c0, one, 2)
    constrained_sqp(np.zeros(n), scale, st, targets, c0, one, 2, 2, 1e-6, 1e-4)
    return time.perf_counter() - t0



@jit
def _givens(a: float, b: float) -> tuple[float, float, float]:
    """``(c, s, h)`` with ``[c s; -s c] [a, b] = [h, 0]``."""
    h = math.hypot(a, b)
    if h == 0.0:
        return 1.0, 0.0, 0.0
    return a / h, b / h, h


@jit
def _rotate_columns(m: Any, i: int, j: int, c: float, s: float) -> None:
    for r in range(m.shape[0]):
        a, b = m[r, i], m[r, j]
        m[r, i] = c * a + s * b
        m[r, j] = -s * a + c * b


@jit
def ineq_qp(hess: Any, g: Any, normals: Any, rhs: Any) -> tuple[Any, Any, bool]:
    """``min g.d + d.B.d / 2`` subject to ``normals[i] . d >= rhs[i]`` for every row i, by
    the dual active-set method of Goldfarb and Idnani (1983): from the unconstrained
    minimiser, add the most violated constraint and step (primal and dual, dropping a
    constraint whose multiplier would turn negative) until every constraint holds.
    ``B`` positive definite. Returns (d, multipliers (m,), False if infeasible or B not
    positive definite)."""
    n = g.shape[0]
    m = rhs.shape[0]
    low = np.zeros((n, n))
    for i in range(n):  # B = L L^T
        for j in range(i + 1):
            s = hess[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if s <= 0.0:
                    return np.zeros(n), np.zeros(m), False
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
    jm = np.zeros((n, n))  # J = L^-T: J J^T = B^-1
    for c in range(n):  # solve L^T J[:, c] = e_c (upper-triangular back substitution)
        for i in range(n - 1, -1, -1):
            s = 1.0 if i == c else 0.0
            for k in range(i + 1, n):
                s -= low[k, i] * jm[k, c]
            jm[i, c] = s / low[i, i]
    d = -(jm @ (jm.T @ g))
    r_mat = np.zeros((n, n))
    active = np.empty(n, dtype=np.int64)
    u = np.zeros(n + 1)
    lam = np.zeros(m)
    is_active = np.zeros(m, dtype=np.bool_)
    q = 0
    scale = 1.0 + np.abs(rhs).max() if m > 0 else 1.0
    tol = 1e-12 * scale
    for _outer in range(4 * (m + n) + 20):
        p = -1
        worst = -tol
        for i in range(m):
            if is_active[i]:
                continue
            s = normals[i] @ d - rhs[i]
            if s < worst:
                worst, p = s, i
        if p < 0:
            for k in range(q):
                lam[active[k]] = u[k]
            return d, lam, True
        np_ = normals[p]
        u[q] = 0.0
        for _inner in range(2 * n + 10):
            dv = jm.T @ np_
            z = np.zeros(n)
            for c in range(q, n):
                z += jm[:, c] * dv[c]
            r = np.zeros(q)
            for i in range(q - 1, -1, -1):
                s = dv[i]
                for k in range(i + 1, q):
                    s -= r_mat[i, k] * r[k]
                r[i] = s / r_mat[i, i]
            t1 = math.inf
            kdrop = -1
            for k in range(q):
                if r[k] > 0.0 and u[k] / r[k] < t1:
                    t1, kdrop = u[k] / r[k], k
            zn = z @ np_
            t2 = math.inf
            if np.abs(z).max() > 1e-14 and zn > 0.0:
                t2 = -(np_ @ d - rhs[p]) / zn
            t = min(t1, t2)
            if t == math.inf:
                return d, lam, False  # the constraints cannot all hold
            if t2 < math.inf:
                d += t * z
            for k in range(q):
                u[k] -= t * r[k]
            u[q] += t
            if t2 <= t1:  # full step: p joins the active set
                for j in range(n - 1, q, -1):
                    gc, gs, gh = _givens(dv[j - 1], dv[j])
                    if gs != 0.0:
                        _rotate_columns(jm, j - 1, j, gc, gs)
                    dv[j - 1], dv[j] = gh, 0.0
                for i in range(q + 1):
                    r_mat[i, q] = dv[i]
                active[q] = p
                is_active[p] = True
                q += 1
                break
            # partial step: drop the constraint whose multiplier reached zero
            is_active[active[kdrop]] = False
            for k in range(kdrop, q - 1):
                active[k] = active[k + 1]
                u[k] = u[k + 1]
                for i in range(n):
                    r_mat[i, k] = r_mat[i, k + 1]
            u[q - 1] = u[q]
            for i in range(n):
                r_mat[i, q - 1] = 0.0
            q -= 1
            for j in range(kdrop, q):
                gc, gs, _ = _givens(r_mat[j, j], r_mat[j + 1, j])
                for k in range(j, q):
                    a, b = r_mat[j, k], r_mat[j + 1, k]
                    r_mat[j, k] = gc * a + gs * b
                    r_mat[j + 1, k] = -gs * a + gc * b
                r_mat[j + 1, j] = 0.0
                _rotate_columns(jm, j, j + 1, gc, gs)
    return d, lam, False


@jit
def _constrained_eval(u: Any, scale: Any, st: Any, targets: Any, c0: Any, maps: Any,
                      per_step: int, grad: Any, cons: Any, jac: Any) -> float:
    """``-log f_tracking`` at ``u * scale``, its gradient wrt ``u`` and the constraints
    with their Jacobian wrt ``u`` (columns scaled)."""
    n = u.shape[0]
    f = -objective(u * scale, st, targets, np.zeros((0, 1, 2)), np.zeros((0, 6)), grad, True)
    for i in range(n):
        grad[i] = -grad[i] * scale[i]
    exact_constraints(u * scale, st, c0, maps, per_step, cons, jac)
    for r in range(jac.shape[0]):
        for i in range(n):
            jac[r, i] *= scale[i]
    return f


@jit
def constrained_sqp(x0: Any, scale: Any, st: Any, targets: Any, c0: Any, maps: Any,
                    per_step: int, max_iter: int, ftol: float, ctol: float
                    ) -> tuple[Any, float, bool]:
    """Maximise log f_tracking (12) over ``u`` in ``[-1, 1]^n`` (``z = u * scale``)
    subject to :func:`exact_constraints` ``>= 0``: SQP as SLSQP does it (Kraft, 1988),
    a BFGS model of the Lagrangian's Hessian (Powell-damped), each step's QP solved by
    :func:`ineq_qp` with the box as 2n rows, an Armijo search on the L1 merit function
    ``f + sum_i rho_i max(0, -c_i)`` with Powell's weights. Returns (u, -log f, True
    when it stopped at a point violating no constraint by more than ``ctol``); False
    too when a step's QP has no solution (the linearised constraints contradict)."""
    n = x0.shape[0]
    h = n // 2
    npts = h + (h + 1) * per_step
    cons_rows = maps.shape[0] * npts
    m = cons_rows + 2 * n
    x = np.minimum(np.maximum(x0, -1.0), 1.0)
    g = np.empty(n)
    cons = np.empty(cons_rows)
    jac = np.empty((cons_rows, n))
    f = _constrained_eval(x, scale, st, targets, c0, maps, per_step, g, cons, jac)
    hess = np.eye(n)
    rho = np.zeros(m)
    normals = np.zeros((m, n))
    rhs = np.empty(m)
    for i in range(n):
        normals[cons_rows + i, i] = 1.0
        normals[cons_rows + n + i, i] = -1.0
    gn = np.empty(n)
    cn = np.empty(cons_rows)
    jn = np.empty((cons_rows, n))
    for _it in range(max_iter):
        normals[:cons_rows] = jac
        for r in range(cons_rows):
            rhs[r] = -cons[r]
        for i in range(n):
            rhs[cons_rows + i] = -1.0 - x[i]
            rhs[cons_rows + n + i] = x[i] - 1.0
        d, lam, ok = ineq_qp(hess, g, normals, rhs)
        if not ok:
            hess = np.eye(n)  # the model may be the trouble: once more from the identity
            d, lam, ok = ineq_qp(hess, g, normals, rhs)
            if not ok:
                return x, f, False
        if np.abs(d).max() <= 1e-12:
            break
        viol = 0.0
        for r in range(cons_rows):
            rho[r] = max(abs(lam[r]), 0.5 * (rho[r] + abs(lam[r])))
            if cons[r] < 0.0:
                viol += rho[r] * -cons[r]
        merit = f + viol
        slope = g @ d - viol  # the merit's directional derivative along the QP step
        step = 1.0
        accepted = False
        for _ls in range(30):
            xn = np.minimum(np.maximum(x + step * d, -1.0), 1.0)
            fn = _constrained_eval(xn, scale, st, targets, c0, maps, per_step, gn, cn, jn)
            vn = 0.0
            for r in range(cons_rows):
                if cn[r] < 0.0:
                    vn += rho[r] * -cn[r]
            if math.isfinite(fn) and fn + vn <= merit + 1e-4 * step * min(slope, 0.0):
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        s = xn - x
        # BFGS on the Lagrangian's gradient g - J^T lambda (the box is linear)
        y = gn - g
        for r in range(cons_rows):
            if lam[r] != 0.0:
                for i in range(n):
                    y[i] -= lam[r] * (jn[r, i] - jac[r, i])
        _damped_bfgs(hess, s, y)
        done = (step == 1.0 and abs(f - fn) < ftol
                and (cn.min() if cons_rows > 0 else 0.0) >= -ctol)
        x = xn
        f = fn
        g[:] = gn
        cons[:] = cn
        jac[:, :] = jn
        if done:
            break
    feasible = (cons.min() if cons_rows > 0 else 0.0) >= -ctol
    return x, f, feasible
