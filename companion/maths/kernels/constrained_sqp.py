"""The constrained search, compiled: SQP with an inequality QP per step
(:func:`ineq_qp`, Goldfarb-Idnani) as SLSQP does it, the compiled counterpart of the
constrained policy's scipy ``minimize(method="SLSQP")``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.maths.jit import jit
from companion.maths.kernels.box_sqp import damped_bfgs
from companion.maths.kernels.constraints import exact_constraints
from companion.maths.kernels.objective import objective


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
        damped_bfgs(hess, s, y)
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
