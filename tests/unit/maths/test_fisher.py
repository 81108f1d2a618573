"""Fisher information (9)-(12) against the measurement likelihood it comes from.

The reference is the Fisher information of z ~ N(h(x), C(x)) with
h = (range, bearing) of (target - UAV) and C = diag((sigma_r r)^2, (sigma_phi r)^2),
computed numerically from the likelihood (finite differences and Monte Carlo), not
from the paper's closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.maths.fisher import (
    accumulated_information,
    det_components,
    fim_increment,
    fim_increment_grad,
    log_tracking_objective_and_grad,
    tracking_objective,
)
from companion.testing.numeric import numerical_fisher

SIG_R = 0.01
SIG_P = 1e-4


def _h(x: np.ndarray) -> np.ndarray:
    """(range, bearing) of the relative position x = (north, east); bearing = atan2(e, n)."""
    return np.array([math.sqrt(x[0] ** 2 + x[1] ** 2), math.atan2(x[1], x[0])])


def _cov(x: np.ndarray, sr: float, sp: float) -> np.ndarray:
    r2 = x[0] ** 2 + x[1] ** 2
    return np.diag([sr * sr * r2, sp * sp * r2])


def numerical_fim(x: np.ndarray, sr: float, sp: float, step: float = 1e-4) -> np.ndarray:
    """Gaussian Fisher information H^T C^-1 H + 1/2 tr(C^-1 dC_i C^-1 dC_j), with H and
    dC_i by central finite differences."""
    x = np.asarray(x, dtype=float)
    return numerical_fisher(_h, lambda y: _cov(y, sr, sp), x, step * math.hypot(*x))


def _as_matrix(c: np.ndarray) -> np.ndarray:
    return np.array([[c[0], c[1]], [c[1], c[2]]])


REL_POINTS = [
    (300.0, 400.0),
    (-250.0, 80.0),
    (10.0, -7.0),
    (-1000.0, -1500.0),
    (0.0, 200.0),
    (150.0, 0.0),
]


@pytest.mark.parametrize("rel", REL_POINTS)
@pytest.mark.parametrize(("sr", "sp"), [(SIG_R, SIG_P), (0.05, 0.002), (0.2, 0.01)])
def test_fim_increment_equals_gaussian_fisher_information(rel, sr, sp):
    got = _as_matrix(fim_increment(np.array([rel]), sr, sp)[0])
    ref = numerical_fim(np.array(rel), sr, sp)
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())


def test_fim_includes_covariance_term_four_over_r2():
    """Without the 1/2 tr(...) term (covariance depending on range) the information
    along the line of sight would be 1/(s sigma_r^2) only; (9) adds exactly 4/s."""
    rel = np.array([[300.0, 0.0]])  # line of sight = north
    g = fim_increment(rel, SIG_R, SIG_P)[0]
    s = 300.0**2
    assert g[0] == pytest.approx(4.0 / s + 1.0 / (s * SIG_R**2), rel=1e-12)
    assert g[1] == pytest.approx(0.0, abs=1e-18)
    assert g[2] == pytest.approx(1.0 / (s * s * SIG_P**2), rel=1e-12)


def test_fim_monte_carlo_score_outer_product():
    """E[score score^T] with the score of the log-likelihood by finite differences."""
    rng = np.random.default_rng(1234)
    sr, sp = 0.05, 0.002
    x = np.array([120.0, -90.0])
    n = 40000
    mean = _h(x)
    std = np.sqrt(np.diag(_cov(x, sr, sp)))
    z = mean + rng.standard_normal((n, 2)) * std

    def loglik(xx: np.ndarray) -> np.ndarray:
        m = _h(xx)
        c = np.diag(_cov(xx, sr, sp))
        res = z - m
        return -0.5 * np.sum(res * res / c, axis=1) - 0.5 * np.sum(np.log(2 * np.pi * c))

    step = 1e-4
    score = np.zeros((n, 2))
    for k in range(2):
        e = np.zeros(2)
        e[k] = step
        score[:, k] = (loglik(x + e) - loglik(x - e)) / (2 * step)
    mc = score.T @ score / n
    got = _as_matrix(fim_increment(x[None, :], sr, sp)[0])
    # Monte Carlo error ~ sqrt(2/n) ~ 0.7 %: 5 % of the largest entry is > 5 sigma.
    np.testing.assert_allclose(mc, got, atol=0.05 * np.abs(got).max())
    # the mean score is zero (regularity) - a check of the harness itself
    assert np.all(np.abs(score.mean(axis=0)) < 5 * np.sqrt(np.diag(got) / n))


def test_fim_vectorised_shape_and_rows_independent():
    rel = np.array(REL_POINTS)
    out = fim_increment(rel, SIG_R, SIG_P)
    assert out.shape == (len(REL_POINTS), 3)
    for i, p in enumerate(REL_POINTS):
        np.testing.assert_allclose(out[i], fim_increment(np.array([p]), SIG_R, SIG_P)[0])


def test_fim_is_positive_definite():
    for p in REL_POINTS:
        m = _as_matrix(fim_increment(np.array([p]), SIG_R, SIG_P)[0])
        assert np.all(np.linalg.eigvalsh(m) > 0)


def test_r_floor_regularises_and_vanishes_far_away():
    g0 = fim_increment(np.zeros((1, 2)), SIG_R, SIG_P, r_floor=5.0)
    assert np.all(np.isfinite(g0))
    far = np.array([[3000.0, -4000.0]])
    a = fim_increment(far, SIG_R, SIG_P, r_floor=5.0)
    b = fim_increment(far, SIG_R, SIG_P, r_floor=0.0)
    # relative effect ~ 3 r_floor^2 / r^2 = 3e-6
    np.testing.assert_allclose(a, b, rtol=1e-5)
    assert not np.allclose(a, b, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("r_floor", [0.0, 3.0])
def test_fim_increment_grad_vs_finite_differences(r_floor):
    rel = np.array([[300.0, 400.0], [-25.0, 60.0], [-800.0, -10.0], [5.0, 1.0]])
    got = fim_increment_grad(rel, SIG_R, SIG_P, r_floor)
    assert got.shape == (4, 3, 2)
    for n in range(rel.shape[0]):
        h = 1e-6 * float(np.hypot(*rel[n]))
        for d in range(2):
            e = np.zeros(2)
            e[d] = h
            fp = fim_increment((rel[n] + e)[None, :], SIG_R, SIG_P, r_floor)[0]
            fm = fim_increment((rel[n] - e)[None, :], SIG_R, SIG_P, r_floor)[0]
            num = (fp - fm) / (2 * h)
            np.testing.assert_allclose(
                got[n, :, d], num, rtol=1e-5, atol=1e-7 * np.abs(num).max()
            )


def _paper_increment(x: float, y: float, sr: float, sp: float) -> np.ndarray:
    """(9)-(11) written out as matrices, exactly as printed in the paper."""
    r2 = x * x + y * y
    dgr = np.array([[x * x, x * y], [x * y, y * y]]) / r2
    dgp = np.array([[y * y, -x * y], [-x * y, x * x]]) / (r2 * r2)
    return (4.0 / r2 + 1.0 / (r2 * sr * sr)) * dgr + 1.0 / (r2 * sp * sp) * dgp


def _objective_by_loop(rel: np.ndarray, sr: float, sp: float) -> float:
    g = np.zeros((2, 2))
    total = 0.0
    for x, y in rel:
        g = g + _paper_increment(float(x), float(y), sr, sp)
        total += float(np.linalg.det(g))
    return total


TRAJ = np.array([[400.0, -300.0], [380.0, -280.0], [350.0, -250.0], [300.0, -240.0],
                 [260.0, -200.0]])


@pytest.mark.parametrize(("sr", "sp"), [(SIG_R, SIG_P), (0.05, 0.003)])
def test_tracking_objective_equals_sum_of_cumulative_dets(sr, sp):
    assert tracking_objective(TRAJ, sr, sp) == pytest.approx(_objective_by_loop(TRAJ, sr, sp),
                                                             rel=1e-9)
    # single waypoint: just the determinant of the increment
    one = TRAJ[:1]
    assert tracking_objective(one, sr, sp) == pytest.approx(
        float(np.linalg.det(_paper_increment(400.0, -300.0, sr, sp))), rel=1e-9)


def test_accumulated_information_and_det_components():
    inc = fim_increment(TRAJ, SIG_R, SIG_P)
    g0 = np.array([1.0, 0.5, 2.0])
    acc = accumulated_information(inc, g0)
    run = g0.copy()
    for i in range(len(TRAJ)):
        run = run + inc[i]
        np.testing.assert_allclose(acc[i], run)
    assert float(det_components(np.array([3.0, 1.0, 2.0]))) == pytest.approx(5.0)


def test_log_objective_value_is_log_of_objective():
    val, _ = log_tracking_objective_and_grad(TRAJ, SIG_R, SIG_P)
    assert val == pytest.approx(math.log(_objective_by_loop(TRAJ, SIG_R, SIG_P)), rel=1e-10)


@pytest.mark.parametrize("r_floor", [0.0, 5.0])
def test_log_objective_gradient_vs_finite_differences(r_floor):
    rng = np.random.default_rng(7)
    rel = TRAJ + rng.normal(0.0, 30.0, TRAJ.shape)
    rel[2] = [40.0, -15.0]  # one close waypoint dominates, as near the target
    _, grad = log_tracking_objective_and_grad(rel, SIG_R, SIG_P, r_floor)
    assert grad.shape == rel.shape
    num = np.zeros_like(rel)
    for i in range(rel.shape[0]):
        for d in range(2):
            h = 1e-6 * float(np.hypot(*rel[i]))
            rp = rel.copy()
            rm = rel.copy()
            rp[i, d] += h
            rm[i, d] -= h
            fp = math.log(_objective_by_loop(rp, SIG_R, SIG_P)) if r_floor == 0 else \
                log_tracking_objective_and_grad(rp, SIG_R, SIG_P, r_floor)[0]
            fm = math.log(_objective_by_loop(rm, SIG_R, SIG_P)) if r_floor == 0 else \
                log_tracking_objective_and_grad(rm, SIG_R, SIG_P, r_floor)[0]
            num[i, d] = (fp - fm) / (2 * h)
    np.testing.assert_allclose(grad, num, rtol=1e-5, atol=1e-6 * np.abs(num).max())


def test_objective_grows_about_r_minus_6_as_range_halves():
    """Sanity of the criterion: information grows as the range shrinks (about r^-6)."""
    near = tracking_objective(TRAJ * 0.5, SIG_R, SIG_P)
    far = tracking_objective(TRAJ, SIG_R, SIG_P)
    assert near / far == pytest.approx(2.0**6, rel=0.05)
