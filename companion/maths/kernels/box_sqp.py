"""The box-bounded search, compiled: the twin of :mod:`companion.guidance.solvers`
(Cholesky on the free set, the box QP, Powell-damped BFGS, :func:`box_sqp`) and of
:meth:`companion.guidance.policies.base.Policy._maximise` (:func:`maximise`: the
starts scored, the best refined)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.maths.jit import jit
from companion.maths.kernels.objective import objective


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
def damped_bfgs(hess: Any, s: Any, y: Any) -> None:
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
        damped_bfgs(hess, s, y)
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
