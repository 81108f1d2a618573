"""The QPs inside the compiled searches on random problems: the box QP and its
Cholesky solve (:mod:`companion.maths.kernels.box_sqp`, the twin of
companion/guidance/solvers.py) and the Goldfarb-Idnani inequality QP
(:mod:`companion.maths.kernels.constrained_sqp`)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.maths import kernels
from companion.testing.numeric import assert_box_qp_kkt, random_box_qps

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


def test_ineq_qp_kkt_on_random_problems() -> None:
    """The Goldfarb-Idnani QP: primal feasibility, dual feasibility, stationarity and
    complementarity on random strictly convex QPs with a feasible point."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        n, m = int(rng.integers(1, 12)), int(rng.integers(1, 60))
        a = rng.normal(size=(n, n))
        hess = a @ a.T + 0.1 * np.eye(n)
        g = rng.normal(size=n) * 3.0
        normals = rng.normal(size=(m, n))
        rhs = normals @ rng.normal(size=n) - rng.uniform(0.0, 2.0, m)
        d, lam, ok = kernels.constrained_sqp.ineq_qp(hess, g, normals, rhs)
        assert ok
        slack = normals @ d - rhs
        assert slack.min() > -1e-8 and lam.min() >= 0.0
        np.testing.assert_allclose(hess @ d + g, normals.T @ lam, atol=1e-7)
        assert np.abs(lam * slack).max() < 1e-7


def test_ineq_qp_reports_contradicting_constraints() -> None:
    d, _, ok = kernels.constrained_sqp.ineq_qp(np.eye(2), np.zeros(2),
                                               np.array([[1.0, 0.0], [-1.0, 0.0]]),
                                               np.array([1.0, 0.0]))  # d0 >= 1 and d0 <= 0
    assert not ok and np.all(np.isfinite(d))


def test_box_qp_kkt_on_random_problems() -> None:
    """kernels.box_sqp.box_qp's step satisfies the box QP's KKT conditions and reports ok."""
    for hess, g, lower, upper in random_box_qps(seed=3):
        d, ok = kernels.box_sqp.box_qp(hess, g, lower, upper)
        assert ok
        assert_box_qp_kkt(hess, g, lower, upper, d)


def test_box_qp_refuses_an_indefinite_hessian() -> None:
    """An indefinite model is reported (ok False, a finite step), not divided by."""
    hess = np.array([[1.0, 0.0, 0.0], [0.0, -2.0, 0.5], [0.0, 0.5, 1.0]])
    d, ok = kernels.box_sqp.box_qp(hess, np.array([0.3, -0.2, 0.1]), -np.ones(3), np.ones(3))
    assert not ok
    assert np.all(np.isfinite(d))


def test_cholesky_solve_on_free_sets_shifts_and_indefinite_matrices() -> None:
    """_cholesky_solve solves the free block (zeros elsewhere), survives a singular
    positive semi-definite block by its shift, and refuses an indefinite one."""
    rng = np.random.default_rng(8)
    m = rng.normal(size=(6, 6))
    a = m @ m.T + np.eye(6)
    b = rng.normal(size=6)
    free = np.array([True, False, True, True, False, True])
    x, ok = kernels.box_sqp._cholesky_solve(a, b, free)
    assert ok
    assert np.all(x[~free] == 0.0)
    np.testing.assert_allclose(x[free], np.linalg.solve(a[np.ix_(free, free)], b[free]),
                               rtol=1e-12)
    x, ok = kernels.box_sqp._cholesky_solve(a, b, np.zeros(6, dtype=np.bool_))
    assert ok and np.all(x == 0.0)
    singular = np.ones((2, 2))  # rank one: the second pivot is 0 by rounding
    x, ok = kernels.box_sqp._cholesky_solve(singular, np.array([1.0, 1.0]), np.ones(2, np.bool_))
    assert ok and np.all(np.isfinite(x))
    np.testing.assert_allclose(singular @ x, [1.0, 1.0], atol=1e-6)
    indefinite = np.array([[1.0, 2.0], [2.0, 1.0]])
    x, ok = kernels.box_sqp._cholesky_solve(indefinite, np.array([1.0, 1.0]), np.ones(2, np.bool_))
    assert not ok and np.all(np.isfinite(x))
