"""The local optimisers behind the policies, selected by ``guidance.solver``.

- ``compiled`` (the default): the box-bounded decisions (tracking, penalty with
  circle and ellipse zones) run start scoring, box-SQP and the objective in one
  compiled call (:mod:`companion.maths.kernels`, numba), and every other objective
  evaluation (the constrained policy's, the hierarchical hold's) by the compiled
  kernels too. Where numba is missing, or a zone is a polygon, it is ``slsqp``.
- ``slsqp``: scipy's SLSQP (dense BFGS model, any constraints), the general path.
- ``box-sqp``: SLSQP's method specialised to box bounds (the 2H controls between
  their limits), in numpy. On the reference scenario's decisions it reaches SLSQP's
  mean objective (to 1e-3) but costs 10-15 % more CPU: numpy's per-call overhead on
  10-40-element arrays outweighs scipy's compiled loop (benchmarks/decision_time.py),
  so it stays an alternative.

Every solver here minimises: callers negate a maximisation. Constrained problems
(the ``constrained`` policy's danger-zone constraints) stay with SLSQP either way.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.linalg.lapack import dposv as _dposv
from scipy.optimize import minimize

from companion.types import FloatArray

#: The solvers ``guidance.solver`` may name.
SolverName = Literal["compiled", "slsqp", "box-sqp"]

FunAndGrad = Callable[[FloatArray], tuple[float, FloatArray]]


@dataclass(frozen=True, slots=True)
class Solution:
    """A local minimum found: the point, its value, iterations and evaluations used, and
    whether a convergence test (rather than the iteration cap) stopped the search."""

    x: FloatArray
    fun: float
    nit: int
    nfev: int
    converged: bool
    hess: FloatArray | None = None  # the final Hessian model, where the solver has one


def slsqp_box(fun_and_grad: FunAndGrad, x0: FloatArray, lower: FloatArray, upper: FloatArray,
              *, max_iter: int, ftol: float = 1e-9) -> Solution:
    """scipy's SLSQP with bounds only, the analytic gradient."""
    res = minimize(fun_and_grad, x0, jac=True, method="SLSQP",
                   bounds=list(zip(lower.tolist(), upper.tolist(), strict=True)),
                   options={"maxiter": max_iter, "ftol": ftol})
    return Solution(np.asarray(res.x, dtype=float), float(res.fun), int(res.nit),
                    int(res.nfev), bool(res.success))


def box_qp(hess: FloatArray, g: FloatArray, lower: FloatArray, upper: FloatArray
           ) -> FloatArray:
    """The minimiser of ``g.d + d.B.d / 2`` over ``lower <= d <= upper`` (``B`` positive
    definite, ``lower <= 0 <= upper``), by the primal active-set method (Nocedal and
    Wright, Algorithm 16.3) from ``d = 0``: the working set starts as the bounds that
    hold at 0; each sweep solves for the free variables with the held ones fixed,
    steps as far towards that as the box allows (holding the bound that blocks), and,
    once a full step fits, frees the held bound whose multiplier has the wrong sign.
    Each sweep lowers the QP's value, so no working set repeats: it terminates."""
    n = g.size
    d = np.zeros(n)
    side = np.where(lower >= 0.0, -1, np.where(upper <= 0.0, 1, 0))  # -1 lower, +1 upper
    tol = 1e-12 * (1.0 + float(np.max(np.abs(g))))
    for _ in range(4 * n + 10):
        free = side == 0
        nfree = int(np.count_nonzero(free))
        if nfree == n:  # nothing held: the Newton step of the model
            step = _solve(hess, -(hess @ d + g)) if d.any() else _solve(hess, -g)
        else:
            step = np.zeros(n)
            if nfree:
                sub = hess[free]
                step[free] = _solve(sub[:, free], -(sub @ d + g[free]))
        if float(np.max(np.abs(step))) > 1e-15:
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(step < 0.0, (lower - d) / step,
                                np.where(step > 0.0, (upper - d) / step, np.inf))
            k = int(np.argmin(room))
            if room[k] < 1.0:  # a bound blocks: go to it and hold it
                d += max(float(room[k]), 0.0) * step
                side[k] = -1 if step[k] < 0.0 else 1
                d[k] = lower[k] if side[k] < 0 else upper[k]
                continue
            d += step
        if nfree == n:
            return d
        lam = -(hess @ d + g)  # > 0 pushes up, < 0 down
        wrong = np.where(side < 0, lam, np.where(side > 0, -lam, 0.0))
        k = int(np.argmax(wrong))
        if wrong[k] <= tol:
            return d
        side[k] = 0
    return d


def _solve(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a^-1 b`` for a small symmetric positive definite ``a`` (LAPACK's dposv directly:
    numpy's solve costs several times more on a 10 x 10 system); LU if Cholesky fails."""
    _, x, info = _dposv(a, b)
    if info != 0:
        return np.asarray(np.linalg.lstsq(a, b, rcond=None)[0], dtype=float)
    return np.asarray(x, dtype=float)


def box_sqp(fun_and_grad: FunAndGrad, x0: FloatArray, lower: FloatArray,
            upper: FloatArray, *, max_iter: int, ftol: float = 1e-9) -> Solution:
    """Minimise a smooth function over the box ``lower <= x <= upper``.

    Sequential quadratic programming with a BFGS Hessian, as SLSQP does (Kraft, 1988)
    but for bounds only, which makes each sub-problem a box QP (:func:`box_qp`) and
    the line search a plain Armijo search on the objective (the step keeps the box).
    The Hessian starts as the identity (SLSQP's choice on these [-1, 1]-scaled
    controls) and takes Powell's damped BFGS update (Nocedal and Wright, Procedure
    18.2), so it stays positive definite.

    Stops when a step lowers the value by less than ``ftol`` (SLSQP's test), when the
    QP step vanishes (a KKT point), or after ``max_iter`` iterations. An ``x0``
    outside the box is first projected into it.
    """
    n = x0.size
    x = np.clip(np.asarray(x0, dtype=float), lower, upper)
    f, g = fun_and_grad(x)
    nfev = 1
    if not np.isfinite(f):
        return Solution(x, float(f), 0, nfev, False)
    hess = np.eye(n)
    for it in range(1, max_iter + 1):
        d = box_qp(hess, g, lower - x, upper - x)
        slope = float(g @ d)
        if slope >= 0.0 or float(np.max(np.abs(d))) <= 1e-12:
            return Solution(x, f, it - 1, nfev, True, hess)  # no descent left in the box
        step = 1.0
        while True:
            xn = np.clip(x + step * d, lower, upper)
            fn, gn = fun_and_grad(xn)
            nfev += 1
            if np.isfinite(fn) and fn <= f + 1e-4 * step * slope:
                break
            if step < 1e-6:
                return Solution(x, f, it, nfev, True, hess)  # a local minimum along d
            # Quadratic interpolation of f along d, kept within [0.1, 0.5] of the step.
            curv = (fn - f - step * slope) if np.isfinite(fn) else math.inf
            trial = -slope * step * step / (2.0 * curv) if curv > 0.0 else 0.1 * step
            step = min(max(trial, 0.1 * step), 0.5 * step)
        s = xn - x
        y = gn - g
        bs = hess @ s
        sbs = float(s @ bs)
        sy = float(s @ y)
        if sbs > 0.0:
            if sy < 0.2 * sbs:  # Powell's damping keeps B positive definite
                theta = 0.8 * sbs / (sbs - sy)
                y = theta * y + (1.0 - theta) * bs
                sy = float(s @ y)
            hess += (y[:, None] / sy) * y - (bs[:, None] / sbs) * bs
        done = abs(f - fn) < ftol
        x, f, g = xn, fn, gn
        if done:
            return Solution(x, f, it, nfev, True, hess)
    return Solution(x, f, max_iter, nfev, False, hess)



#: The box-bounded solvers by ``guidance.solver`` name.
BOX_SOLVERS: dict[str, Callable[..., Solution]] = {
    "compiled": slsqp_box,  # where the compiled search cannot serve
    "slsqp": slsqp_box,
    "box-sqp": box_sqp,
}
