"""Compiled kernels of the decision: one fused pass for the tracking objective (12),
the penalty (15)-(16) and their gradient, and the searches that maximise it.

Each module is the twin of the Python original it compiles, the same arithmetic
written once more in a form numba compiles; tests hold every kernel to its original
to rounding:

- :mod:`~companion.maths.kernels.objective`: :mod:`companion.maths.adjoint` (rollout,
  log f_tracking from (9)-(11), reverse pass) and the penalty policy's penalty;
- :mod:`~companion.maths.kernels.arcs`: the exact model's step
  (:mod:`companion.maths.arcs`; the scalar step itself is shared,
  :mod:`companion.maths.exact_step`);
- :mod:`~companion.maths.kernels.box_sqp`: :mod:`companion.guidance.solvers` and the
  policies' multi-start search;
- :mod:`~companion.maths.kernels.constraints`: the constrained policy's constraints;
- :mod:`~companion.maths.kernels.constrained_sqp`: its SQP (SLSQP's method).

:mod:`~companion.maths.kernels.layout` says how a problem reaches them (the ``state``
indices and the short array names); :mod:`companion.maths.jit` holds the decorators
and the cache. Without numba (:data:`AVAILABLE` False) the decorators leave plain
Python, which computes the same numbers far more slowly: the policies then take the
scipy path.
"""

from __future__ import annotations

import time

import numpy as np

from companion.maths.jit import AVAILABLE
from companion.maths.kernels import (
    arcs,
    box_sqp,
    constrained_sqp,
    constraints,
    layout,
    objective,
)

#: The modules holding compiled kernels (what :func:`warm_up` builds from).
MODULES = (arcs, objective, box_sqp, constraints, constrained_sqp)

__all__ = ["AVAILABLE", "MODULES", "layout", "warm_up"]


def warm_up() -> float:
    """Compile (first start on a machine: tens of seconds) or load from numba's cache
    (about a second) every kernel the policies call, with the argument types they pass,
    so no decision waits for the compiler. Returns the seconds it took (0 without
    numba)."""
    if not AVAILABLE:
        return 0.0
    t0 = time.perf_counter()
    h, n = 2, 4
    ix = layout
    st = np.zeros(ix.STATE_SIZE)
    st[[ix.V0, ix.DT, ix.LO, ix.HI, ix.SR, ix.SP, ix.RF, ix.SCALE, ix.EXACT]] = (
        20.0, 1.0, 12.0, 30.0, 0.01, 0.01, 1.0, 100.0, 1.0)
    targets = np.zeros((h + 2, 2))
    targets[:, 0] = 200.0
    centres, maps = ix.empty_zones(h)
    grad = np.empty(n)
    objective.objective(np.zeros(n), st, targets, centres, maps, grad, True)
    scale = np.ones(n)
    box_sqp.maximise(np.zeros((2, n)), True, 2, 2.0, scale, st, targets, centres, maps, 2,
                     1e-9, 1e-6)
    c0 = np.array([[500.0, 0.0]])
    one = np.array([[0.01, 0.0, 0.0, 0.01, 0.0, 0.0]])
    npts = h + (h + 1) * 2
    constraints.exact_constraints(np.zeros(n), st, c0, one, 2, np.empty(npts),
                                  np.empty((npts, n)))
    constraints.start_clearances(np.zeros((2, n)), st, c0, one, 2)
    constrained_sqp.constrained_sqp(np.zeros(n), scale, st, targets, c0, one, 2, 2, 1e-6,
                                    1e-4)
    return time.perf_counter() - t0
